"""gyf reproduce: the analysis functions by hand, the Guardian variants, the release starts, and the whole command."""

import csv
import re

import numpy as np
import pytest
import torch

from gyf.controllers.builtin import DampingController
from gyf.controllers.planner import PlannerNet, planner_record
from gyf.controllers.policy import ActorNet, load_actor
from gyf.controllers.registry import make_controller, policies_used
from gyf.evaluation.report.cells import SECTIONS, ReproduceCfg, plan_cells
from gyf.evaluation.report.curves import trained_on
from gyf.evaluation.report.paper import METHODS, PAPER_TABLE_I
from gyf.evaluation.report.stats import (
    align_from,
    ball_gone_substep,
    clearly_lower,
    gap_closed,
    mean_std,
    mean_trajectory,
    phase_coordinates,
    phase_regions,
    reduction_pct,
    region_visits,
)
from gyf.robot.go1_model import SceneCfg
from gyf.sim.batch_sim import SUBSTEPS
from gyf.tasks.kinematics import Kinematics
from gyf.tasks.modes import STANDING
from gyf.tasks.observations import OBS_HISTORY_DIM, projected_gravity
from gyf.tasks.scenarios import get_scenario
from gyf.tasks.starts import PHASE_STARTS, RELEASE_PITCHES_DEG
from gyf_cli import run_gyf

ROLLOUTS = 50


def test_clearly_lower_needs_more_than_1_96_standard_errors():
    b = {"mean": 100.0, "std": 10.0, "n": 100}
    # SE of the difference: sqrt(10²/100 + 10²/100) = 1.414, so the bar is 2.77 below 100.
    assert clearly_lower({"mean": 97.0, "std": 10.0, "n": 100}, b)
    assert not clearly_lower({"mean": 97.5, "std": 10.0, "n": 100}, b)
    assert not clearly_lower({"mean": 110.0, "std": 10.0, "n": 100}, b)  # higher is never lower


def test_reduction_is_the_change_in_percent_of_the_baseline():
    assert reduction_pct(250.0, 1000.0) == -75.0
    assert reduction_pct(1100.0, 1000.0) == pytest.approx(10.0)
    # The paper's stage GYF vs Standing contact force: (927.53 - 1826.52) / 1826.52 = -49.22 %.
    gyf, standing = PAPER_TABLE_I[("stage", "gyf")][0][0], PAPER_TABLE_I[("stage", "standing")][0][0]
    assert reduction_pct(gyf, standing) == pytest.approx(-49.218, abs=1e-3)


def _qpos(quat, thighs):
    q = np.zeros(19)
    q[3:7] = quat
    q[7:19] = 0.3
    q[[8, 11, 14, 17]] = thighs
    return q


def test_gap_closed_is_the_share_of_the_way_to_the_paper_reduction():
    assert gap_closed(-15.0, -40.0, -65.0) == pytest.approx(50.0)
    assert gap_closed(-15.0, -15.0, -65.0) == pytest.approx(0.0)
    assert gap_closed(-15.0, -5.0, -65.0) == pytest.approx(-20.0)  # the gap widens
    assert gap_closed(None, -5.0, -65.0) is None and gap_closed(-65.0, -5.0, -65.0) is None


def test_phase_coordinates_and_their_average_over_stable_rollouts():
    upright, upside_down = (1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0)
    qpos = np.stack(
        [
            [_qpos(upright, [0.9] * 4), _qpos(STANDING.quat_wxyz, [1.0, 1.0, 2.0, 2.0])],
            [_qpos(upside_down, [1.0, 2.0, 3.0, 4.0]), _qpos(upside_down, [4.0] * 4)],
            [_qpos(upright, [9.0] * 4), _qpos(upright, [9.0] * 4)],  # unstable: left out
        ]
    )  # (3 rollouts, 2 steps, 19)
    gz, thigh = phase_coordinates(qpos)
    np.testing.assert_allclose(gz, [[-1.0, 0.0], [1.0, 1.0], [-1.0, -1.0]], atol=1e-12)
    np.testing.assert_allclose(thigh, [[0.9, 1.5], [2.5, 4.0], [9.0, 9.0]])
    curve = mean_trajectory(gz, thigh, ok=np.array([True, True, False]))
    # (thigh, g_z) per step: ((0.9 + 2.5) / 2, (-1 + 1) / 2), ((1.5 + 4) / 2, (0 + 1) / 2)
    np.testing.assert_allclose(curve, [[1.7, 0.0], [2.75, 0.5]], atol=1e-12)
    assert np.isnan(mean_trajectory(gz, thigh, ok=np.zeros(3, dtype=bool))).all()


def test_region_visits_count_a_rollout_once_it_has_a_sample_inside_a_region():
    regions = phase_regions()
    # A: g_z -1..-0.8, the regular pose's mean thigh (0.9) +- 0.5; C: g_z 0.8..1, the reversed pose's (pi + 0.9) +- 0.5.
    assert regions[0][1] == (-1.0, -0.8) and regions[2][1] == (0.8, 1.0)
    assert regions[0][2] == pytest.approx((0.4, 1.4)) and regions[2][2] == pytest.approx(
        (np.pi + 0.9 - 0.5, np.pi + 0.9 + 0.5)
    )
    gz = np.array([[-0.9, 0.0, 0.9], [-0.9, -0.6, -0.9], [0.9, 0.9, 0.9], [-0.79, 0.0, 0.79]])
    thigh = np.array([[0.9, 2.0, 4.0], [0.9, 2.0, 3.0], [1.0, 2.0, 3.0], [0.9, 2.0, 4.0]])
    visits = region_visits(gz, thigh, regions)
    # 0: A, then B (g_z 0, thighs 2.0 inside the standing pose's 1.76 +- 0.5), then C; 1: A only (g_z -0.6
    # is in no band, g_z -0.9 with the thighs at 3 in no region); 2: g_z in C's band, the thighs never in C's
    # range; 3: just outside A's and C's bands, B in the middle.
    np.testing.assert_array_equal(
        visits, [[True, True, True], [True, False, False], [False, False, False], [False, True, False]]
    )


def test_mean_and_std_ignore_the_padding_and_unstable_rows():
    series = np.array([[1.0, 2.0, np.nan], [3.0, np.nan, np.nan], [100.0, 100.0, 100.0]])
    mean, std = mean_std(series, ok=np.array([True, True, False]))
    np.testing.assert_allclose(mean[:2], [2.0, 2.0])
    np.testing.assert_allclose(std[:2], [1.0, 0.0])
    assert np.isnan(mean[2]) and np.isnan(std[2])


def test_curves_after_the_ball_start_at_the_substep_after_it_left():
    present = np.array([[False, True, True, False, False], [False, False, False, False, False]])
    start = ball_gone_substep(present)  # left during step 3: substeps from 3 * SUBSTEPS on
    np.testing.assert_array_equal(start, [3 * SUBSTEPS, -1])
    series = np.arange(2 * 20, dtype=float).reshape(2, 20)
    out = align_from(series, start, 10)
    np.testing.assert_array_equal(out[0, :8], series[0, 12:20])
    assert np.isnan(out[0, 8:]).all() and np.isnan(out[1]).all()


def test_release_starts_are_the_standing_pose_pitched_nose_up_on_the_ground():
    kin = Kinematics(SceneCfg())
    for a in RELEASE_PITCHES_DEG:
        st = get_scenario(f"release{a}").sample(kin, np.random.default_rng(0), 2)
        g = projected_gravity(st.qpos[:, 3:7])
        t = np.deg2rad(a)
        np.testing.assert_allclose(g, [[-np.sin(t), 0.0, -np.cos(t)]] * 2, atol=1e-12)
        np.testing.assert_allclose(st.qpos[:, 7:19], [STANDING.q] * 2)
        np.testing.assert_allclose(st.q_target, [STANDING.q] * 2)  # the lock until the first command
        assert abs(kin.lowest_point(st.qpos[0]) - 0.001) < 1e-9 and not st.qvel.any()


@pytest.mark.parametrize(
    "label,gz,gxy",
    [
        ("standing", 0.0, (1.0, 0.0)),
        ("nose down 60°", -0.5, (0.866, 0.0)),
        ("on its side (roll 90°)", 0.0, (0.0, 1.0)),
        ("tail down 120°", 0.5, (0.866, 0.0)),
        ("roll 135°", 0.707, (0.0, 0.707)),
        ("upside down", 1.0, (0.0, 0.0)),
    ],
)
def test_phase_plane_starts_are_registered_scenarios_at_their_orientation(label, gz, gxy):
    """Each start's gravity in the trunk frame (regular: g_z = -1) matches its label; rerunnable with gyf eval."""
    name, _ = PHASE_STARTS[label]
    st = get_scenario(name).sample(Kinematics(SceneCfg()), np.random.default_rng(0), 1)
    g = projected_gravity(st.qpos[:, 3:7])[0]
    np.testing.assert_allclose([g[2], abs(g[0]), abs(g[1])], [gz, *gxy], atol=1e-3)


# --- dev policies: random weights in the shipped file formats, so the command runs before training ends ----


def _actor_file(path, seed):
    torch.manual_seed(seed)
    net = ActorNet(OBS_HISTORY_DIM, [32, 32])
    torch.save(
        {
            "actor": net.state_dict(),
            "obs_dim": OBS_HISTORY_DIM,
            "num_actions": 12,
            "hidden_dims": [32, 32],
            "train_cfg": {},
            "iterations": 0,
            "env_steps": 0,
            "wall_s": 0.0,
            "command": "test: random weights",
        },
        path,
    )
    load_actor(path)
    return path


@pytest.fixture(scope="module")
def dev_policies(tmp_path_factory):
    d = tmp_path_factory.mktemp("policies")
    torch.manual_seed(0)
    planner = d / "planner.pt"
    torch.save(planner_record(PlannerNet((32, 32)), command="test: untrained"), planner)
    return {
        "standing": _actor_file(d / "standing.pt", 1),
        "recovery": _actor_file(d / "recovery.pt", 2),
        "transition_noball": _actor_file(d / "transition_noball.pt", 3),
        "planner": planner,
    }


def test_guardian_variants_put_damping_or_the_ablation_policy_in_the_transition_slot(dev_policies):
    g = make_controller("gyf-damping", 2, policies=dev_policies)
    assert isinstance(g.controllers[1], DampingController) and isinstance(g.controllers[2], DampingController)
    noball = make_controller("gyf-noball", 2, policies=dev_policies)
    assert noball.controllers[1].name == "transition_noball"
    assert set(policies_used("gyf-noball")) == {"planner", "standing", "transition_noball", "recovery"}
    assert set(policies_used("gyf-damping")) == {"planner", "standing"}


def _gyf(*args):
    return run_gyf(*args, timeout=600)


def test_missing_policy_is_one_line_naming_the_file_and_its_command(tmp_path, dev_policies):
    out = tmp_path / "rep"
    r = _gyf(
        "reproduce",
        "--rollouts",
        "2",
        "--out",
        str(out),
        "--policies.standing",
        str(tmp_path / "nope.pt"),
        "--policies.recovery",
        str(dev_policies["recovery"]),
        "--policies.planner",
        str(dev_policies["planner"]),
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "nope.pt" in lines[0] and "gyf train standing" in lines[0]
    assert not out.exists()


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


STAT = r"\d+ ± \d+"
PCT = r"[+-]\d+ %"


def test_reproduce_end_to_end_then_resumes_with_only_the_new_cell(tmp_path, dev_policies):
    out = tmp_path / "rep"
    common = ["reproduce", "--rollouts", str(ROLLOUTS), "--out", str(out), "--threads", "1"]
    policies = [f"--policies.{k.replace('_', '-')}={v}" for k, v in dev_policies.items() if k != "transition_noball"]
    # The ablation's policy is not given and not shipped: its section says so, everything else runs.
    r = _gyf(*common, *policies, "--policies.transition-noball", str(tmp_path / "absent.pt"))
    assert r.returncode == 0, r.stderr
    assert "ablation not run" in r.stderr and "absent.pt" in r.stderr
    report = (out / "report.md").read_text()
    assert "**Not run**: policy file" in report and "absent.pt" in report and "train_code_noball" in report
    for f in (
        "phase_plane.png",
        "contact_torque_ball3.png",
        "table_i.csv",
        "table_i_reductions.csv",
        "table_ii.csv",
        "phase_plane.csv",
        "contact_torque_ball3.csv",
    ):
        assert (out / f).stat().st_size > 100, f
    assert not (out / "ablation_ball3.png").exists()

    methods = [("gyf", "GYF"), ("standing", "Standing"), ("gyf-damping", "Damping"), ("damping", METHODS["damping"][0])]
    kd40 = ("gyf-damping-kd40", re.escape(METHODS["gyf-damping-kd40"][0]))
    for sc in ("stage", "ball", "drop", "drop_code"):
        for c, label in (*methods, kd40):
            # ours and the paper's, three times, then the final modes and the unstable count; once per protocol
            row = rf"^\| {sc} \| {label} \| `{c}` \| {ROLLOUTS} \|( ({STAT}|-) \| {STAT} \|){{3}} .*% \| \d+ \|$"
            assert len(re.findall(row, report, re.M)) == 2, (sc, c)
        for label in ("Standing", "Damping"):
            # "-": a zero baseline (the random test planner may choose recovery before the handover)
            red = rf"^\| {sc} \| {label} \|( ({PCT}( \(n\.s\.\))?|-) \|){{6}}$"
            assert len(re.findall(red, report, re.M)) == 2, (sc, label)
    assert "### Physics protocol" in report and "### Paper protocol" in report and "gap closed" in report
    for a in RELEASE_PITCHES_DEG:
        for c, label in methods:
            assert re.search(
                rf"^\| {a}° \| {label} \| `{c}` \| ({STAT}|-) \| [\d.]+ \| ({STAT}|-) \| [\d.]+ \|", report, re.M
            ), (a, c)
    table_i = _rows(out / "table_i.csv")
    assert len(table_i) == 2 * 4 * 5 and float(table_i[0]["paper_peak_contact_force_n_mean"]) == 927.53
    assert {r["protocol"] for r in table_i} == {"physics", "paper"}
    drop_code = [r for r in table_i if r["scenario"] == "drop_code" and r["controller"] == "gyf"]
    assert float(drop_code[0]["paper_peak_contact_force_n_mean"]) == 32.96  # compared with the paper's drop row
    assert len(_rows(out / "table_ii.csv")) == 16
    assert len(_rows(out / "phase_plane.csv")) == 2 * len(PHASE_STARTS) * 151  # 3 s at 50 Hz, with the start
    assert re.search(r"\| GYF \| standing \| [+-]\d\.\d\d, \d\.\d\d \|", report)
    assert f"rollouts per cell: **{ROLLOUTS}**" in report and "gyf reproduce --rollouts 50" in report

    # Same N and seed with the ablation's policy: only its cell runs, the rest is read back.
    cell = out / "cells" / "drop" / "gyf" / "cell.json"
    stamp = cell.stat().st_mtime_ns
    r = _gyf(*common, *policies, "--policies.transition-noball", str(dev_policies["transition_noball"]))
    assert r.returncode == 0, r.stderr
    report = (out / "report.md").read_text()
    assert "(1 cells run, 52 read from `cells/`)" in report and cell.stat().st_mtime_ns == stamp
    assert "Not run" not in report and (out / "ablation_ball3.png").stat().st_size > 100
    assert "(its policy file records no training scenario)" in report  # the test file's train_cfg is empty
    assert re.search(rf"^\| GYF w/o transition \| {ROLLOUTS} \| {STAT} \| \d+ \|$", report, re.M)

    # The ablation alone: its two cells are read back, and the report holds that section only.
    r = _gyf(
        *common,
        *policies,
        "--policies.transition-noball",
        str(dev_policies["transition_noball"]),
        "--sections",
        "ablation",
    )
    assert r.returncode == 0, r.stderr
    only = (out / "report.md").read_text()
    assert "(0 cells run, 2 read from `cells/`)" in only and "* sections: ablation (of 5)" in only
    assert "## Ablation" in only and "## Table" not in only and "## Phase plane" not in only
    assert "* nowhere in the ablation" in only or "* ablation: GYF's peak contact force" in only
    assert re.search(rf"^\| GYF w/o transition \| {ROLLOUTS} \| {STAT} \| \d+ \|$", only, re.M)


def test_the_ablation_section_names_the_scenario_its_policy_file_records(tmp_path):
    path = tmp_path / "noball.pt"
    torch.save({"train_cfg": {"task": {"scenario": "train_code_drops_noball"}}}, path)
    assert trained_on(path) == "its policy file's last training run: `--task.scenario train_code_drops_noball`"
    torch.save({"train_cfg": {}}, path)
    assert trained_on(path) == "its policy file records no training scenario"


def test_sections_plan_only_their_cells_and_unknown_ones_are_refused(tmp_path):
    def planned(*sections):
        cells = plan_cells(ReproduceCfg(sections=sections), ablation=True)
        return [(c.controller, c.scenario.name) for c in cells]

    assert len(planned(*SECTIONS)) == 53
    assert planned("ablation") == [("gyf", "ball3"), ("gyf-noball", "ball3")]
    both = planned("contact_torque", "ablation")  # the ball-3 GYF cell serves both, once
    assert both == [
        ("gyf", "ball3"),
        ("standing", "ball3"),
        ("gyf-damping", "ball3"),
        ("damping", "ball3"),
        ("gyf-noball", "ball3"),
    ]
    assert len(planned("table_ii")) == 4 * len(RELEASE_PITCHES_DEG)
    r = _gyf("reproduce", "--sections", "table_iii", "--out", str(tmp_path / "rep"))
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        "gyf reproduce: error: --sections: unknown section 'table_iii' (choose from table_i, phase_plane, "
        "contact_torque, ablation, table_ii)"
    ]
