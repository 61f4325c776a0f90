"""--model FILE: another Go1's MJCF simulated in gyf's scene, built from transformed copies of gyf's own robot."""

import json
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from gyf.cli.parsing import expand_aliases
from gyf.evaluation.bench import _drop_starts, bench_sim, bench_train_cfg
from gyf.evaluation.report.cells import ReproduceCfg, cell_key, plan_cells
from gyf.evaluation.robustness import RobustnessCfg, plan
from gyf.files import sha256_file
from gyf.robot import go1_constants as c
from gyf.robot.go1_model import SceneCfg, build_model, go1_xml
from gyf.robot.model_file import ModelFileError, load_mjcf
from gyf.runtime.sim_robot import SimGo1, SimRobotCfg
from gyf.sim.arrays import to_numpy
from gyf.sim.batch_sim import BatchSim, SimCfg
from gyf.sim.command import PDCommand
from gyf.sim.randomization import RandomizationCfg, apply_randomization
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.modes import REGULAR
from gyf.tasks.scenarios import get_scenario
from gyf.training.planner_data import collect
from gyf.training.planner_train import PlannerTrainCfg
from gyf_cli import run_gyf
from model_file_support import bare_robot, body, scale_masses, write


def same_layout(a: mujoco.MjModel, b: mujoco.MjModel) -> list[str]:
    """The model arrays and sizes that differ between a and b."""
    out = []
    for f in dir(a):
        if f.startswith("_"):
            continue
        x = getattr(a, f)
        if isinstance(x, np.ndarray):
            y = getattr(b, f)
            if x.shape != y.shape or not np.array_equal(x, y, equal_nan=True):
                out.append(f)
        elif isinstance(x, int) and x != getattr(b, f):
            out.append(f)
    return out


@pytest.mark.parametrize(
    "scene", [SceneCfg(), SceneCfg(ball=True), SceneCfg(stage=True)], ids=["plain", "ball", "stage"]
)
def test_gyfs_own_robot_from_a_file_compiles_to_gyfs_model_exactly(tmp_path, scene):
    path = write(tmp_path, bare_robot())
    ours = build_model(scene)
    theirs = build_model(SceneCfg(stage=scene.stage, ball=scene.ball, model_file=path))
    assert (theirs.nbody, theirs.ngeom, theirs.nsensor, theirs.nu) == (ours.nbody, ours.ngeom, ours.nsensor, ours.nu)
    for f in ("body_mass", "body_inertia", "geom_size", "geom_contype", "actuator_gainprm", "actuator_biasprm"):
        np.testing.assert_array_equal(getattr(theirs, f), getattr(ours, f), err_msg=f)
    assert same_layout(ours, theirs) == []


def test_a_full_scene_file_has_its_own_scene_replaced(tmp_path):
    # Its actuators, sensors, floor, light and ball are gyf's, so they are replaced by the same again.
    path = tmp_path / "scene.xml"
    path.write_text(go1_xml(SceneCfg(ball=True)))
    assert same_layout(build_model(SceneCfg(ball=True)), build_model(SceneCfg(ball=True, model_file=path))) == []


def test_legs_in_another_order_are_mapped_by_name(tmp_path):
    root = bare_robot()
    trunk = body(root, "trunk")
    legs = {leg: body(root, f"{leg}_hip") for leg in c.LEG_NAMES}
    for hip in legs.values():
        trunk.remove(hip)
    for leg in ("FL", "FR", "RL", "RR"):
        trunk.append(legs[leg])
    path = write(tmp_path, root)
    assert load_mjcf(path).joint(1).name == "FL_hip_joint"  # the file's own order
    model = build_model(SceneCfg(model_file=path))
    assert [model.joint(j).name for j in range(1, 13)] == list(c.JOINT_NAMES)
    assert same_layout(build_model(), model) == []

    def joints_after_steps(scene: SceneCfg) -> np.ndarray:
        sim = BatchSim(SimCfg(num_envs=2, nthread=1), scene)
        qpos = np.tile(sim.model.qpos0, (2, 1))
        qpos[:, 2] = 0.5
        qpos[:, 7:19] = REGULAR.q
        qpos[1, 7:19] += 0.3  # one leg pose the PD has to pull back
        sim.set_state(np.arange(2), qpos, np.zeros((2, sim.model.nv)), np.tile(REGULAR.q, (2, 1)))
        for _ in range(20):
            sim.step(np.tile(REGULAR.q, (2, 1)) + 0.2 * np.sin(np.arange(12)))
        return sim.qpos[:, 7:19].copy()

    np.testing.assert_allclose(joints_after_steps(SceneCfg(model_file=path)), joints_after_steps(SceneCfg()), atol=1e-9)


def _merge_feet(root: ET.Element) -> None:
    """Each foot sphere made a geom of its calf, the calf's inertial the calf and foot together."""
    m_c, m_f = c.CALF_MASS, c.FOOT_MASS
    z_c, z_f = c.CALF_COM[2], -c.CALF_LENGTH
    total = m_c + m_f
    z = (m_c * z_c + m_f * z_f) / total
    i_foot = c.FOOT_INERTIA[0]
    ixx = c.CALF_INERTIA[0] + m_c * (z_c - z) ** 2 + i_foot + m_f * (z_f - z) ** 2
    izz = c.CALF_INERTIA[2] + i_foot
    for leg in c.LEG_NAMES:
        calf = body(root, f"{leg}_calf")
        foot = body(root, f"{leg}_foot")
        calf.remove(foot)
        geom = foot.find("geom")
        geom.set("pos", f"0 0 {z_f!r}")
        calf.append(geom)
        inertial = calf.find("inertial")
        inertial.set("mass", repr(total))
        inertial.set("pos", f"0 0 {z!r}")
        inertial.set("diaginertia", f"{ixx!r} {ixx!r} {izz!r}")


def test_feet_merged_into_the_calves_become_foot_bodies_again(tmp_path):
    root = bare_robot()
    _merge_feet(root)
    path = write(tmp_path, root)
    file_mass = load_mjcf(path).body_subtreemass[1]
    model = build_model(SceneCfg(model_file=path))
    ours = build_model()
    assert model.nbody == ours.nbody and model.ngeom == ours.ngeom
    for leg in c.LEG_NAMES:
        foot, calf = model.body(f"{leg}_foot"), model.body(f"{leg}_calf")
        assert foot.parentid[0] == calf.id and model.geom(f"{leg}_foot").bodyid[0] == foot.id
        np.testing.assert_allclose(foot.pos, [0, 0, -c.CALF_LENGTH], atol=1e-12)
        # The foot takes gyf's FOOT_MASS from the calf: here that gives back gyf's own calf and foot.
        assert foot.mass[0] == pytest.approx(c.FOOT_MASS, abs=1e-12)
        assert calf.mass[0] == pytest.approx(c.CALF_MASS, abs=1e-12)
        np.testing.assert_allclose(calf.ipos, c.CALF_COM, atol=1e-12)
        np.testing.assert_allclose(np.sort(calf.inertia), np.sort(c.CALF_INERTIA), rtol=1e-9)
    assert model.body_subtreemass[1] == pytest.approx(file_mass, abs=1e-12)  # the file's total mass


def test_a_capsule_trunk_is_simulated(tmp_path):
    root = bare_robot()
    geom = body(root, "trunk").find("geom[@name='trunk_geom']")
    geom.set("type", "capsule")
    geom.set("size", "0.05 0.14")
    geom.set("zaxis", "1 0 0")
    scene = SceneCfg(model_file=write(tmp_path, root))
    assert build_model(scene).geom("trunk_geom").type[0] == mujoco.mjtGeom.mjGEOM_CAPSULE
    sc = get_scenario("drop", scene.model_file)
    env = FallEnv(sc, EnvCfg(sim=SimCfg(num_envs=2, nthread=1)), seed=0)
    env.reset()
    assert abs(env.kin.lowest_point(env.sim.qpos[0]) - 0.1) < 1e-9  # drop starts rest on the capsule too
    for _ in range(10):
        step = env.step(PDCommand(np.tile(REGULAR.q, (2, 1)), np.ones(2)))
    assert np.isfinite(env.sim.qpos).all() and not step.unstable.any()


def test_masses_scaled_by_10_percent_are_the_simulated_masses(tmp_path):
    scene = SceneCfg(model_file=write(tmp_path, scale_masses(bare_robot(), 1.1)))
    sim = BatchSim(SimCfg(num_envs=2, nthread=1), scene)
    ours = build_model()
    robot = slice(1, ours.nbody)
    np.testing.assert_array_equal(sim.model.body_mass[robot], 1.1 * ours.body_mass[robot])
    assert sim.model.body_subtreemass[1] == pytest.approx(1.1 * c.TOTAL_MASS, rel=1e-12)
    # Randomization varies the file's trunk mass, not gyf's.
    apply_randomization(sim, np.arange(2), RandomizationCfg(enabled=False), np.random.default_rng(0))
    np.testing.assert_array_equal(sim.body_mass[:, sim.trunk_id], 1.1 * c.TRUNK_MASS)


def test_effort_limits_come_from_the_file_else_gyfs(tmp_path):
    root = bare_robot()
    body(root, "FR_hip").find("joint").set("actuatorfrcrange", "-10 10")
    model = build_model(SceneCfg(model_file=write(tmp_path, root)))
    assert model.actuator("FR_hip").forcerange.tolist() == [-10.0, 10.0]
    assert model.actuator("FL_calf").forcerange.tolist() == [-c.TORQUE_LIMITS_NM[5], c.TORQUE_LIMITS_NM[5]]


def test_a_motors_effort_limit_is_its_control_range_times_its_gear(tmp_path):
    root = bare_robot()
    ET.SubElement(ET.SubElement(root, "actuator"), "motor", joint="RL_calf_joint", gear="2", ctrlrange="-10 10")
    model = build_model(SceneCfg(model_file=write(tmp_path, root)))
    assert model.nu == 12 and model.actuator("RL_calf").forcerange.tolist() == [-20.0, 20.0]


CUBE_OBJ = "".join(f"v {x} {y} {z}\n" for x in (-0.15, 0.15) for y in (-0.05, 0.05) for z in (-0.05, 0.05)) + (
    "f 1 2 4\nf 1 4 3\nf 5 7 8\nf 5 8 6\nf 1 5 6\nf 1 6 2\nf 3 4 8\nf 3 8 7\nf 1 3 7\nf 1 7 5\nf 2 6 8\nf 2 8 4\n"
)


def test_a_collision_mesh_is_read_from_the_files_mesh_folder(tmp_path, monkeypatch):
    (tmp_path / "assets").mkdir()
    (tmp_path / "assets" / "trunk.obj").write_text(CUBE_OBJ)
    root = bare_robot()
    root.find("compiler").set("meshdir", "assets")
    ET.SubElement(root.find("asset"), "mesh", name="trunk_mesh", file="trunk.obj")
    geom = body(root, "trunk").find("geom[@name='trunk_geom']")
    geom.attrib.pop("size")
    geom.set("type", "mesh")
    geom.set("mesh", "trunk_mesh")
    path = write(tmp_path, root)
    (tmp_path / "run").mkdir()
    monkeypatch.chdir(tmp_path / "run")  # the mesh folder is the file's, not the working directory's
    model = build_model(SceneCfg(model_file=path))
    assert model.geom("trunk_geom").type[0] == mujoco.mjtGeom.mjGEOM_MESH and model.nmesh == 1
    env = FallEnv(get_scenario("drop", path), EnvCfg(sim=SimCfg(num_envs=2, nthread=1)), seed=0)
    env.reset()
    assert abs(env.kin.lowest_point(env.sim.qpos[0]) - 0.1) < 1e-9  # the mesh's bounding box counts


def test_an_extra_joint_is_welded_and_an_unnamed_foot_body_is_named(tmp_path):
    root = bare_robot()
    foot = body(root, "FR_foot")
    foot.set("name", "FR_toe")
    foot.find("geom").set("name", "toe")
    ET.SubElement(foot, "joint", name="FR_toe_joint", axis="0 1 0")
    model = build_model(SceneCfg(model_file=write(tmp_path, root)))
    assert model.njnt == build_model().njnt and model.geom("FR_foot").bodyid[0] == model.body("FR_foot").id


def test_looks_only_meshes_need_no_files_but_collision_meshes_do(tmp_path):
    root = bare_robot()
    ET.SubElement(root.find("asset"), "mesh", name="shell", file="no/such/shell.stl")
    trunk = body(root, "trunk")
    ET.SubElement(trunk, "geom", type="mesh", mesh="shell", contype="0", conaffinity="0", group="2")
    assert same_layout(build_model(), build_model(SceneCfg(model_file=write(tmp_path, root)))) == []
    trunk.find("geom[@mesh='shell']").attrib.pop("contype")  # now it collides: its file is needed
    with pytest.raises(ModelFileError, match=r"cannot read model file .*shell\.stl"):
        build_model(SceneCfg(model_file=write(tmp_path, root, "mesh.xml")))


def test_a_missing_joint_is_one_line_naming_it(tmp_path):
    root = bare_robot()
    calf = body(root, "RL_calf")
    calf.remove(calf.find("joint"))
    path = write(tmp_path, root)
    with pytest.raises(ModelFileError, match="has no joint 'RL_calf_joint'"):
        build_model(SceneCfg(model_file=path))
    r = run_gyf("eval", "--model", path, "--rollouts", "1", "--out", tmp_path / "eval", timeout=120)
    lines = r.stderr.strip().splitlines()
    assert r.returncode != 0 and len(lines) == 1 and "RL_calf_joint" in lines[0] and "Traceback" not in r.stderr
    assert not (tmp_path / "eval").exists()  # refused before anything is written


@pytest.mark.parametrize(
    "command",
    [
        ("render", "--out", "clip.mp4"),
        ("bench",),
        ("reproduce", "--out", "rep"),
        ("suite", "--out", "suite"),
        ("robustness", "--out", "rob"),
        ("train", "transition", "--log-dir", "train"),
        ("deploy", "--out", "deploy"),
    ],
)
def test_every_command_refuses_a_bad_model_file_in_one_line(tmp_path, command):
    root = bare_robot()
    root.find("worldbody").remove(body(root, "trunk"))
    r = run_gyf(*command, "--model", write(tmp_path, root), timeout=120)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "has no trunk body" in lines[0], lines


def test_bench_steps_the_files_robot(tmp_path):
    root = bare_robot()
    body(root, "trunk").find("inertial").set("mass", "6.0")
    kin, starts = _drop_starts(2, 0, write(tmp_path, root))
    assert kin.model.body("trunk").mass[0] == 6.0 and starts.qpos.shape == (2, kin.model.nq)


@pytest.mark.slow
def test_bench_on_an_mjx_backend_steps_the_files_robot(tmp_path):
    root = bare_robot()
    body(root, "trunk").find("inertial").set("mass", "6.0")
    path = write(tmp_path, root)
    sim = bench_sim(SimCfg(num_envs=2, backend="mjx-warp", resident=True), 0, path)
    trunk = sim.model.body("trunk").id
    assert sim.model.body_mass[trunk] == 6.0 and np.all(to_numpy(sim.body_mass)[..., trunk] == 6.0)
    task = bench_train_cfg(sim.cfg, 0, 1, tmp_path / "train", path).task
    assert task.model_file == path  # the timed PPO run trains on the same robot


def test_a_leg_hung_from_the_wrong_body_is_one_line(tmp_path):
    root = bare_robot()
    trunk, thigh = body(root, "trunk"), body(root, "FR_thigh")
    hip = body(root, "FR_hip")
    hip.remove(thigh)
    trunk.append(thigh)
    with pytest.raises(ModelFileError, match="joint 'FR_thigh_joint' must move a child body of the 'FR_hip_joint'"):
        build_model(SceneCfg(model_file=write(tmp_path, root)))


def _rename_trunk(root):
    body(root, "trunk").set("name", "body0")


def _nest_trunk(root):
    world = root.find("worldbody")
    trunk = body(root, "trunk")
    world.remove(trunk)
    ET.SubElement(world, "body", name="holder").append(trunk)


def _slide_hip(root):
    body(root, "FR_hip").find("joint").set("type", "slide")


def _add_head(root):
    ET.SubElement(body(root, "trunk"), "body", name="head", pos="0.2 0 0").append(ET.Element("geom", size="0.03"))


def _drop_foot_sphere(root):
    foot = body(root, "FR_foot")
    foot.remove(foot.find("geom"))


@pytest.mark.parametrize(
    "transform,needle",
    [
        (_rename_trunk, "has no trunk body (named trunk or base)"),
        (_nest_trunk, "the trunk body must be a child of the world body"),
        (_slide_hip, "joint 'FR_hip_joint' is not a hinge"),
        (_add_head, "body 'head' is not a Go1 part"),
        (_drop_foot_sphere, "FR has no foot"),
    ],
)
def test_a_file_that_is_no_go1_is_one_line_naming_the_problem(tmp_path, transform, needle):
    root = bare_robot()
    transform(root)
    with pytest.raises(ModelFileError, match=re.escape(needle)) as e:
        build_model(SceneCfg(model_file=write(tmp_path, root)))
    assert "\n" not in str(e.value)


def test_gyf_eval_with_its_own_robot_as_model_file_gives_the_same_numbers(tmp_path):
    path = write(tmp_path, bare_robot())
    common = ("eval", "--rollouts", "4", "--env.sim.num-envs", "4", "--env.sim.nthread", "1")
    for name, extra in (("own", ()), ("file", ("--model", path))):
        r = run_gyf(*common, "--out", tmp_path / name, *extra, timeout=300)
        assert r.returncode == 0, r.stderr
    own, file = (json.loads((tmp_path / n / "summary.json").read_text()) for n in ("own", "file"))
    own.pop("wall_s"), file.pop("wall_s")
    assert own == file
    assert (tmp_path / "own/rollouts.csv").read_bytes() == (tmp_path / "file/rollouts.csv").read_bytes()


def test_gyf_suite_with_its_own_robot_as_model_file_gives_the_same_tables(tmp_path):
    path = write(tmp_path, bare_robot())
    common = ("suite", "--controllers", "damping", "hold-regular", "--scenarios", "drop", "--rollouts", "2",
              "--envs", "2", "--threads", "1")  # fmt: skip
    for name, extra in (("own", ()), ("file", ("--model", path))):
        r = run_gyf(*common, "--out", tmp_path / name, *extra, timeout=300)
        assert r.returncode == 0, r.stderr
    own, file = ((tmp_path / n / "results.md").read_bytes() for n in ("own", "file"))
    assert own == file and b"| drop | hold-regular | 2 |" in own
    key = json.loads((tmp_path / "file/cells/drop/damping/cell.json").read_text())
    assert key["model"] == sha256_file(path)


def test_robustness_cells_of_a_model_file_are_keyed_as_reproduces(tmp_path):
    path = write(tmp_path, bare_robot())
    cfg = RobustnessCfg(axes=("slope_deg",), model=path)
    planned = plan(cfg)
    assert len(planned) == 12 and all(c.scenario.scene.model_file == path for _, c in planned)
    # The sweep's slope is set on the file's scene, not on a fresh one.
    assert {c.scenario.scene.floor_slope_deg for _, c in planned} == {0, 5, 10, 20}
    cell = planned[-1][1]
    hashes = {n: "h" for n in cell.policies}
    key = cell_key(cell, ReproduceCfg(model=path), hashes)
    assert key["model"] == sha256_file(path) and key["condition"] == ["slope_deg", 20.0]
    own = plan(RobustnessCfg(axes=("slope_deg",)))[-1][1]
    assert {k: v for k, v in key.items() if k != "model"} == cell_key(own, ReproduceCfg(), hashes)


def test_the_deployed_simulated_robot_steps_the_files_robot(tmp_path):
    """gyf deploy's simulated Go1 on gyf's own robot from a file runs exactly as on gyf's model; on a robot
    with heavier masses it runs the file's."""

    def run(model_file):
        robot = SimGo1(SimRobotCfg(seed=3, model_file=model_file))
        robot.reset()
        robot.command(robot.tick, REGULAR.q, np.full(12, c.KP_DEFAULT), np.full(12, c.KD_DEFAULT))
        for _ in range(200):  # 1 s: the fall and the landing
            robot.step()
        return robot.sim.qpos[0].copy(), robot.result(), robot.sim.model.body_mass.copy()

    own, same = run(None), run(write(tmp_path, bare_robot()))
    np.testing.assert_array_equal(same[0], own[0])
    assert same[1] == own[1]
    heavy = run(write(tmp_path, scale_masses(bare_robot(), 1.1), "heavy.xml"))
    np.testing.assert_array_equal(heavy[2][1:], 1.1 * own[2][1:])
    assert not np.array_equal(heavy[0], own[0])


def test_reproduce_cells_of_a_model_file_have_their_own_key(tmp_path):
    path = write(tmp_path, bare_robot())
    ours, theirs = ReproduceCfg(), ReproduceCfg(model=path)
    cell = plan_cells(theirs, ablation=False)[0]
    assert cell.scenario.scene.model_file == path
    hashes = {n: "h" for n in cell.policies}
    key = cell_key(cell, theirs, hashes)
    assert len(key["model"]) == 64 and "model" not in cell_key(plan_cells(ours, ablation=False)[0], ours, hashes)


def test_planner_data_collected_on_a_model_file(tmp_path):
    """gyf's own robot from a file labels exactly the same planner data; 10 %-heavier masses do not."""
    from test_planner import TINY

    small = replace(TINY, rollouts=2)
    own = collect(small, show_progress=False)
    path = write(tmp_path, bare_robot())
    same = collect(replace(small, model_file=path), show_progress=False)
    for k in ("obs_history", "cmd", "sigma", "height_m"):
        np.testing.assert_array_equal(getattr(same, k), getattr(own, k))
    assert same.config["model_sha256"] == sha256_file(path) and "model_sha256" not in own.config
    heavy = collect(replace(small, model_file=write(tmp_path, scale_masses(bare_robot(), 1.1), "h.xml")), False)
    assert not np.array_equal(heavy.height_m[:50], own.height_m[:50])


def test_gyf_train_planner_takes_model(tmp_path):
    """``--model`` reaches the planner's data collection (``--collect.model-file``); a bad file is refused
    before anything is collected."""
    root = bare_robot()
    root.find("worldbody").remove(body(root, "trunk"))
    r = run_gyf("train", "planner", "--model", write(tmp_path, root), "--log-dir", tmp_path / "p", timeout=120)
    assert r.returncode == 2 and "has no trunk body" in r.stderr and not (tmp_path / "p").exists()
    assert expand_aliases(PlannerTrainCfg, ["--model", "x.xml"]) == ["--collect.model-file", "x.xml"]
    # The alias names the planner's config without importing it: the CLI starts without torch.
    r = subprocess.run([sys.executable, "-c", "import sys, gyf.cli; print('torch' in sys.modules)"],
                       capture_output=True, text=True, check=True)  # fmt: skip
    assert r.stdout.strip() == "False"
