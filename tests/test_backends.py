"""The MJX backends (MuJoCo Warp, MJX-JAX) against the CPU one, on the CPU device.

Each backend's drop rollouts are computed once per session (``drop_rollouts``): MuJoCo Warp
compiles its kernels on first use (then they come from Warp's kernel cache on disk) and MJX-JAX
jit-compiles its step (cached on disk under ~/.cache/gyf/jax), once in float32 and once in float64.
"""

import contextlib
import dataclasses
import importlib.util
import json

import mujoco
import numpy as np
import pytest

from gyf.errors import ConfigError, UserError
from gyf.evaluation.runner import EvalResult, run_rollouts
from gyf.robot.go1_model import SceneCfg, build_model
from gyf.sim import mjx_sim
from gyf.sim.batch_sim import SimCfg, make_sim
from gyf.tasks.fall_env import EnvCfg
from gyf.tasks.modes import REGULAR
from gyf.tasks.scenarios import get_scenario
from gyf_cli import run_gyf
from model_file_support import bare_robot, body, scale_masses, write

WORLDS, SEED = 4, 3
# 100 control steps of a drop: the fall, the impact and the settling, with domain randomization on
# (every simulation has its own friction, restitution, gains, trunk mass and CoM).
DROP_100 = dataclasses.replace(get_scenario("drop"), horizon_s=2.0)
# The final state within these of the CPU backend's, and every peak metric within 1 %.
TRUNK_POS_M, JOINT_RAD, METRIC_REL = 1e-4, 1e-3, 0.01


@pytest.fixture(scope="session")
def drop_rollouts():
    cache: dict[tuple[str, bool], EvalResult] = {}

    def get(backend: str, x64: bool = False) -> EvalResult:
        """The backend's rollouts; ``x64``: MJX-JAX in float64 (JAX_ENABLE_X64 for this run alone)."""
        if (backend, x64) not in cache:
            import jax

            env = EnvCfg(sim=SimCfg(num_envs=WORLDS, backend=backend))
            with jax.enable_x64(True) if x64 else contextlib.nullcontext():
                cache[backend, x64] = run_rollouts(
                    "hold-regular", DROP_100, WORLDS, SEED, env, show_progress=False, record_states=True
                )
        return cache[backend, x64]

    return get


def errors(got: EvalResult, ref: EvalResult) -> dict[str, float]:
    """Largest deviations from the CPU backend: final state, whole trajectory, peak metrics (relative)."""
    q, q0 = got.states.qpos, ref.states.qpos  # (N, 101, 19)
    # The physics protocol's peaks read the sensors; the paper's read the bodies' contact forces (cfrc_ext).
    rel = {k: np.max(np.abs(got.peaks[k] / ref.peaks[k] - 1)) for k in ref.peaks}
    paper = {k: np.max(np.abs(got.paper_peaks[k] / ref.paper_peaks[k] - 1)) for k in ref.peaks}
    return {
        "final_trunk_m": np.abs(q[:, -1, :3] - q0[:, -1, :3]).max(),
        "final_joint_rad": np.abs(q[:, -1, 7:] - q0[:, -1, 7:]).max(),
        "path_trunk_m": np.abs(q[..., :3] - q0[..., :3]).max(),
        "path_joint_rad": np.abs(q[..., 7:] - q0[..., 7:]).max(),
        "metric_rel": max(rel.values()),
        "paper_metric_rel": max(paper.values()),
        "trunk_metric_rel": max(v for k, v in rel.items() if k != "peak_contact_force_n"),
    }


@pytest.mark.slow
def test_mujoco_warp_drop_matches_the_cpu_backend(drop_rollouts):
    ref, got = drop_rollouts("mujoco"), drop_rollouts("mjx-warp")
    e = errors(got, ref)
    assert not got.unstable.any()
    assert e["final_trunk_m"] < TRUNK_POS_M and e["final_joint_rad"] < JOINT_RAD, e
    assert e["metric_rel"] < METRIC_REL and e["paper_metric_rel"] < METRIC_REL, e
    # Along the way float32 lets a contact begin a substep apart now and then: measured 1.2e-4 m, 2.3e-3 rad.
    assert e["path_trunk_m"] < 1e-3 and e["path_joint_rad"] < 1e-2, e
    np.testing.assert_array_equal(got.final_mode, ref.final_mode)


@pytest.mark.slow
def test_mjx_jax_drop_matches_the_cpu_backend(drop_rollouts):
    """In float64, where rounding does not hide a difference of physics: measured final trunk 2.9e-6 m,
    joints 1.2e-5 rad, peaks 1.5e-5 (the Newton solver stopping an iteration apart, as on MuJoCo Warp)."""
    ref, got = drop_rollouts("mujoco"), drop_rollouts("mjx-jax", x64=True)
    e = errors(got, ref)
    assert not got.unstable.any()
    assert e["final_trunk_m"] < TRUNK_POS_M and e["final_joint_rad"] < JOINT_RAD, e
    assert e["metric_rel"] < METRIC_REL and e["paper_metric_rel"] < METRIC_REL, e
    np.testing.assert_array_equal(got.final_mode, ref.final_mode)


@pytest.mark.slow
def test_mjx_jax_drop_stays_within_its_measured_distance_of_the_cpu_backend(drop_rollouts):
    """In float32, as it runs by default, rounding grows through the impacts (at an impact a float32
    step of MJX-JAX lands 3 to 9 times as far from MuJoCo's as MuJoCo Warp's does): measured final
    trunk 4.1e-4 m, joints 9.0e-4 rad; along the way 1.4e-3 m, 3.1e-2 rad; peak contact force 2.4e-4
    (the paper protocol's peaks 2.8e-4), the trunk's acceleration, jerk and net force 4.4e-5. Bounds
    about twice that."""
    ref, got = drop_rollouts("mujoco"), drop_rollouts("mjx-jax")
    e = errors(got, ref)
    assert not got.unstable.any()
    assert e["final_trunk_m"] < 1e-3 and e["final_joint_rad"] < 2e-3, e
    assert e["path_trunk_m"] < 3e-3 and e["path_joint_rad"] < 6e-2, e
    assert e["metric_rel"] < 5e-4 and e["paper_metric_rel"] < 6e-4, e
    assert e["trunk_metric_rel"] < 1e-4, e
    np.testing.assert_array_equal(got.final_mode, ref.final_mode)


def _contacts(model: mujoco.MjModel, qpos: np.ndarray, geom_of: np.ndarray) -> np.ndarray:
    """(ncon, 19) MuJoCo's contacts at qpos, by the geoms ``geom_of`` maps them to, sorted: geoms, depth,
    position, normal, friction, solref, solimp."""
    d = mujoco.MjData(model)
    d.qpos[:] = qpos
    mujoco.mj_forward(model, d)
    c = d.contact
    rows = np.column_stack([np.sort(geom_of[c.geom], axis=1), c.dist, c.pos, c.frame[:, :3],
                            c.friction[:, :3], c.solref, c.solimp])  # fmt: skip
    return rows[np.lexsort(rows[:, ::-1].T)]


@pytest.mark.parametrize("scene", ["floor", "stage on a slope", "model file"])
def test_the_mjx_jax_model_has_the_cpu_contacts(scene, tmp_path):
    """MJX-JAX's model (``mjx_sim._jax_model``) stepped by MuJoCo itself: every contact of the CPU model,
    its boxes' corners on the floor as spheres, in poses that press the trunk (or, on the stage, a leg
    or the trunk) into the floor and stage; the inertials are the CPU model's."""
    if scene == "model file":
        robot = bare_robot()  # a turned trunk box and a box thigh
        body(robot, "trunk").find("geom").set("euler", "0.1 0.2 0.3")
        thigh = body(robot, "FR_thigh").find("geom")
        del thigh.attrib["fromto"]
        thigh.attrib.update(type="box", size="0.02 0.02 0.08", pos="0 0 -0.1")
        cfg = SceneCfg(model_file=write(tmp_path, robot))
    else:
        cfg = SceneCfg(stage=True, floor_slope_deg=10.0) if scene == "stage on a slope" else SceneCfg()
    cpu = build_model(cfg)
    jax_model, geom_of = mjx_sim._jax_model(cpu, cfg)
    assert jax_model.ngeom > cpu.ngeom
    for f in ("body_mass", "body_inertia", "body_ipos", "body_iquat"):
        np.testing.assert_array_equal(getattr(jax_model, f), getattr(cpu, f))
    boxes = np.flatnonzero((cpu.geom_type == mujoco.mjtGeom.mjGEOM_BOX) & (cpu.geom_bodyid > 0))
    trunk_box = boxes[cpu.geom_bodyid[boxes] == mujoco.mj_name2id(cpu, mujoco.mjtObj.mjOBJ_BODY, "trunk")][0]
    d = mujoco.MjData(cpu)
    rng = np.random.default_rng(0)
    on_edge = poses = 0
    for _ in range(200):
        qpos = cpu.qpos0.copy()
        x = rng.uniform(-0.3, 0.3) if cfg.stage else 0.0
        floor = 0.4 if x < 0 else -x * np.tan(np.radians(cfg.floor_slope_deg))
        qpos[:3] = x, 0.0, floor + rng.uniform(0.02, 0.15)
        quat = rng.normal(size=4)
        qpos[3:7] = quat / np.linalg.norm(quat)
        qpos[7:] = rng.uniform(cpu.jnt_range[1:, 0], cpu.jnt_range[1:, 1])
        d.qpos[:] = qpos
        mujoco.mj_kinematics(cpu, d)
        if (d.geom_xpos[boxes, 2] < floor).any():
            continue  # a box sunk past its centre, where MuJoCo leaves its upper corners out
        poses += 1
        ref = _contacts(cpu, qpos, np.arange(cpu.ngeom))
        got = _contacts(jax_model, qpos, geom_of)
        assert got.shape == ref.shape
        np.testing.assert_array_equal(got[:, :2], ref[:, :2])
        np.testing.assert_allclose(got[:, 2:], ref[:, 2:], atol=1e-8)  # the corner spheres' radius: 1e-9 m
        on_edge += np.sum((ref[:, 0] == 0) & (ref[:, 1] == trunk_box)) > 1  # the floor is geom 0
    # Poses with several trunk corners in the floor, where plane_convex keeps fewer.
    assert poses > 100 and on_edge > 10, (poses, on_edge)


def test_backend_and_device_are_checked():
    with pytest.raises(ConfigError, match="backend must be one of mujoco, mjx-warp, mjx-jax"):
        SimCfg(backend="bullet")
    with pytest.raises(ConfigError, match="device must be cpu, cuda or cuda:N"):
        SimCfg(backend="mjx-warp", device="tpu")
    with pytest.raises(ConfigError, match="device must be cpu for the mujoco backend"):
        SimCfg(device="cuda")


def test_a_missing_gpu_package_names_the_extra(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "mujoco_warp" else real(name, *a))
    with pytest.raises(UserError, match=r"backend mjx-warp needs mujoco_warp: install the extra .*\[gpu\]"):
        make_sim(SimCfg(num_envs=1, backend="mjx-warp"))


@pytest.mark.slow
def test_mjx_jax_steps_the_robot_of_a_model_file(tmp_path):
    """gyf's robot with every mass 10 % heavier, in the air, legs pulled back by PD for 5 steps: MJX-JAX
    follows the CPU backend on the file's robot (1.4e-7 rad measured), far closer than gyf's own robot
    does (3.6e-3 rad), so the contact-sensor-free model it steps is the file's."""
    scene = SceneCfg(model_file=write(tmp_path, scale_masses(bare_robot(), 1.1)))

    def joints_after_steps(backend: str, scene: SceneCfg) -> np.ndarray:
        sim = make_sim(SimCfg(num_envs=2, nthread=1, backend=backend), scene)
        qpos = np.tile(sim.model.qpos0, (2, 1))
        qpos[:, 2], qpos[:, 7:19] = 1.0, REGULAR.q
        qpos[1, 7:19] += 0.3
        sim.set_state(np.arange(2), qpos, np.zeros((2, sim.model.nv)), np.tile(REGULAR.q, (2, 1)))
        for _ in range(5):
            sim.step(np.tile(REGULAR.q, (2, 1)))
        return sim.qpos[:, 7:19].copy()

    got, ref = joints_after_steps("mjx-jax", scene), joints_after_steps("mujoco", scene)
    assert np.abs(got - ref).max() < 1e-5
    assert np.abs(joints_after_steps("mujoco", SceneCfg()) - ref).max() > 1e-3


@pytest.mark.parametrize(
    "args,needle",
    [
        (["eval", "--backend", "bullet"], "invalid choice 'bullet' for argument '--env.sim.backend'"),
        (["eval", "--device", "cuda"], "--env.sim.device must be cpu for the mujoco backend"),
        (["train", "transition", "--backend", "mjx-jax", "--device", "gpu0"], "--task.env.sim.device must be"),
    ],
)
def test_bad_backend_flags_are_one_line(args, needle):
    p = run_gyf(*args, timeout=120)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and needle in lines[0], lines


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["mjx-warp", "mjx-jax"])
def test_one_ppo_iteration_on_each_mjx_backend(backend, tmp_path):
    p = run_gyf(
        "train", "transition", "--backend", backend, "--device", "cpu", "--task.env.sim.num-envs", WORLDS,
        "--task.episode-s", 0.2, "--num-steps-per-env", 4, "--max-iterations", 1, "--log-dir", tmp_path,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    assert f"1 iterations, {4 * WORLDS} env steps" in p.stdout
    assert (tmp_path / "model_latest.pt").is_file()
    sim = json.loads((tmp_path / "config.json").read_text())["task"]["env"]["sim"]
    assert sim["backend"] == backend
    assert sim["resident"] is True  # the MJX backends train with their state on the device


@pytest.mark.slow
def test_bench_compares_a_backend_with_the_cpu_one():
    p = run_gyf("bench", "--backend", "mjx-warp", "--envs", WORLDS, "--iterations", 1)
    assert p.returncode == 0, p.stderr[-2000:]
    lines = p.stdout.strip().splitlines()
    assert lines[0] == f"envs {WORLDS}: mjx-warp on cpu against mujoco on 2 CPU threads"
    assert lines[1].startswith("physics:  ") and "substeps/s" in lines[1] and "ratio" in lines[1]
    assert lines[2].startswith("training: ") and "samples/s end to end" in lines[2] and "ratio" in lines[2]


@pytest.mark.slow
def test_mujoco_warp_flags_a_simulation_whose_contacts_do_not_fit(monkeypatch):
    monkeypatch.setattr(mjx_sim, "NCONMAX", 1)  # room for one contact per simulation
    sim = make_sim(SimCfg(num_envs=2, backend="mjx-warp"))
    qpos = np.tile(sim.model.qpos0, (2, 1))
    qpos[:, 2], qpos[:, 3:7], qpos[:, 7:19] = REGULAR.height_m, REGULAR.quat_wxyz, REGULAR.q
    sim.set_state(np.arange(2), qpos, np.zeros((2, sim.model.nv)), np.tile(REGULAR.q, (2, 1)))
    assert sim.step(np.tile(REGULAR.q, (2, 1))).unstable.any()  # four feet on the floor


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["mjx-warp", "mjx-jax"])
def test_contact_records_match_the_cpu_backend_vector_for_vector(backend):
    """On its back, legs up, after 1 s: each body's ground contact (its force on the ground, as MuJoCo's
    contact sensor reports it) and contact force (cfrc_ext) at every substep."""
    ids, zero = np.arange(WORLDS), np.zeros((WORLDS, 12))
    recs = {}
    for b in ("mujoco", backend):
        sim = make_sim(SimCfg(num_envs=WORLDS, backend=b))
        qpos = np.tile(sim.model.qpos0, (WORLDS, 1))
        qpos[:, 2], qpos[:, 3:7], qpos[:, 7:19] = 0.15, (0.0, 1.0, 0.0, 0.0), 0.0
        sim.set_state(ids, qpos, np.zeros((WORLDS, sim.model.nv)), zero)
        for _ in range(50):
            recs[b] = sim.step(zero)
    ref, got = recs["mujoco"], recs[backend]
    assert (ref.ground_contact_w[:, :, 0, 2] < -100).all()  # the trunk presses on the floor
    np.testing.assert_allclose(got.ground_contact_w, ref.ground_contact_w, atol=0.5)
    np.testing.assert_allclose(got.contact_w, ref.contact_w, atol=0.5)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["mjx-warp", "mjx-jax"])
def test_a_device_resident_task_computes_what_the_host_one_does(backend):
    """The recipe task with the backend's state on the device (torch, as training runs it) against the
    same engine with host numpy state: 20 steps of the same actions from the same starts (noise off, so
    that both draw one host random stream), the same observations and rewards to float32 precision."""
    import torch

    from gyf.tasks.observations import NoiseCfg
    from gyf.tasks.transition_code import CodeTransitionTask, CodeTransitionTaskCfg

    def task(resident: bool) -> CodeTransitionTask:
        sim = SimCfg(num_envs=WORLDS, backend=backend, resident=resident, jacobian="sparse", impratio=10.0)
        cfg = CodeTransitionTaskCfg(env=EnvCfg(sim=sim, noise=NoiseCfg(enabled=False)))
        return CodeTransitionTask(cfg, seed=SEED)

    host, dev = task(False), task(True)
    obs_h, _ = host.reset()
    obs_d, priv_d = dev.reset()
    assert isinstance(obs_d, torch.Tensor) and obs_d.dtype == torch.float32 and isinstance(priv_d, torch.Tensor)
    np.testing.assert_allclose(obs_d.numpy(), obs_h, atol=1e-5)
    u = np.random.default_rng(0).normal(0.0, 0.3, size=(20, WORLDS, 12))
    rewards_h, rewards_d = [], []
    for k in range(20):
        out_h = host.step(u[k])
        out_d = dev.step(torch.from_numpy(u[k]).float())
        assert isinstance(out_d.reward, torch.Tensor) and isinstance(out_d.done, torch.Tensor)
        rewards_h.append(out_h.reward)
        rewards_d.append(out_d.reward.numpy())
        # The joint targets differ in their last float32 bit (clipped in float32 here, in float64 on the
        # host path), and contacts grow that: over the first 10 steps MJX-JAX stays within 1e-4, but a
        # touchdown at step 20 took one joint velocity 1.2 rad/s apart on one CPU (AMD EPYC, JAX 0.10.2):
        # the observations are compared before contacts can amplify the last bit, the rewards throughout.
        if k < 10:
            np.testing.assert_allclose(out_d.obs.numpy(), out_h.obs, rtol=1e-3, atol=1e-3)
    tol = 1e-3 if backend == "mjx-warp" else 2e-2
    if backend == "mjx-warp":  # MuJoCo Warp stays within 1e-3 through the touchdown
        np.testing.assert_allclose(out_d.obs.numpy(), out_h.obs, rtol=tol, atol=tol)
    np.testing.assert_allclose(np.array(rewards_d), np.array(rewards_h), rtol=tol, atol=1e-5)
    assert np.abs(np.array(rewards_h)).max() > 0.01  # rewards that say something
    # On to the ball strike of the crouched starts at 1 s (step 50), on the device alone.
    launched = False
    for _ in range(40):
        out_d = dev.step(torch.zeros(WORLDS, 12))
        launched |= bool((~dev.env.ball_gone).any())
    assert launched and torch.isfinite(out_d.obs).all() and torch.isfinite(out_d.reward).all()
