"""gyf robustness: the axes set what they say, and the sweep runs end to end, resumes and takes a model file."""

import json
import re
from dataclasses import replace

import numpy as np
import pytest
import torch

from gyf.evaluation.robustness import (
    AXES,
    METRICS,
    RobustnessCfg,
    in_range_misses,
    plan,
    points_inside,
    robustness,
    trained_world,
)
from gyf.files import sha256_file
from gyf.tasks.fall_env import EnvCfg
from gyf.tasks.scenarios import get_scenario
from gyf_cli import run_gyf
from model_file_support import bare_robot, write


def test_every_axis_has_four_points_or_more_and_its_nominal_among_them_or_between():
    assert len(AXES) == 11
    for a in AXES:
        assert len(a.values) >= 4 and min(a.values) <= a.nominal <= max(a.values), a.name


@pytest.mark.parametrize(
    "axis,value,check",
    [
        ("delay_ms", 40, lambda sc, env: env.sim.action_delay_s == pytest.approx(0.04)),
        ("ball_mass_kg", 20, lambda sc, env: sc.scene.ball_mass_kg == 20),
        ("ball_speed_m_s", 8, lambda sc, env: sc.ball_speed_m_s == (8, 8)),
        ("stage_height_m", 1.0, lambda sc, env: sc.scene.stage_height_m == 1.0),
        ("friction", 0.2, lambda sc, env: env.randomization.friction == (0.2, 0.2)),
        ("effort_pct", 60, lambda sc, env: env.sim.effort_scale == pytest.approx(0.6)),
        ("gains_pct", 140, lambda sc, env: env.randomization.kp_scale == env.randomization.kd_scale == (1.4, 1.4)),
        ("trunk_mass_kg", -2, lambda sc, env: env.randomization.trunk_mass_delta_kg == (-2, -2)),
        ("noise_x", 4, lambda sc, env: env.noise.ang_vel_rad_s == pytest.approx(4 * EnvCfg().noise.ang_vel_rad_s)),
        ("imu_dropout_ms", 100, lambda sc, env: env.noise.imu_dropout_s == pytest.approx(0.1)),
        ("slope_deg", 20, lambda sc, env: sc.scene.floor_slope_deg == 20),
    ],
)
def test_each_axis_sets_its_condition(axis, value, check):
    a = next(a for a in AXES if a.name == axis)
    sc, env = a.apply(get_scenario(a.scenarios[0]), EnvCfg(), float(value))
    assert check(sc, env)


def _ranges(tmp_path, train_cfg: dict) -> dict:
    path = tmp_path / "transition.pt"
    torch.save({"train_cfg": train_cfg}, path)
    world = trained_world(path)
    return {a.name: a.trained(world) for a in AXES}


def test_the_trained_ranges_are_read_from_the_policy_file_in_each_axis_units(tmp_path):
    noise = {"ang_vel_rad_s": 0.4, "joint_pos_rad": 0.02, "joint_vel_rad_s": 2.25, "gravity": 0.1}  # x2, x1.5
    env = {
        "sim": {"action_delay_s": 0.02, "effort_scale": 0.9},
        "noise": {"enabled": True, **noise},
        "randomization": {"friction": [0.4, 1.0], "kp_scale": [0.9, 1.1], "kd_scale": [0.8, 1.2],
                          "trunk_mass_delta_kg": [-1.5, 0.5]},
    }  # fmt: skip
    assert _ranges(tmp_path, {"task": {"env": env, "scenario": "train"}}) == {
        "delay_ms": (20, 20),
        "ball_mass_kg": (10, 10),  # the training scene's ball
        "ball_speed_m_s": None,
        "stage_height_m": None,
        "friction": (0.4, 1.0),
        "effort_pct": (90, 90),
        "gains_pct": (90, 110),  # where both Kp's and Kd's ranges hold the one scale
        "trunk_mass_kg": (-1.5, 0.5),
        "noise_x": (0, 1.5),  # up to the smallest ratio to the nominal half-widths
        "imu_dropout_ms": (0, 0),  # not recorded: the field's default
        "slope_deg": (0, 0),
    }


def test_an_older_flat_training_config_falls_back_to_the_defaults_it_trained_with(tmp_path):
    old = {"task": {"action_delay_s": 0.04, "noise": False, "randomize": False, "scenario": "train"}}
    r = _ranges(tmp_path, old)
    assert r["delay_ms"] == (40, 40) and r["effort_pct"] == (100, 100) and r["noise_x"] == (0, 0)
    assert r["friction"] == (1, 1) and r["gains_pct"] == (100, 100) and r["trunk_mass_kg"] == (0, 0)
    on = _ranges(tmp_path, {"task": {"randomize": True, "scenario": "train"}})
    assert on["friction"] == (0.4, 1.0) and on["noise_x"] == (0, 1) and on["delay_ms"] == (20, 20)
    assert _ranges(tmp_path, {"task": {"scenario": "gone"}})["slope_deg"] is None


def _point(means: tuple[float, float, float], std: float = 1.0, rollouts: int = 100, unstable: int = 0) -> dict:
    """A hand-built point summary: each metric's mean, one std, ``rollouts`` of which ``unstable`` were reset."""
    stable = rollouts > unstable
    return {
        **{key: {"mean": m if stable else None, "std": std if stable else None} for (key, _), m in zip(METRICS, means)},
        "rollouts": rollouts,
        "unstable_resets": unstable,
    }


def test_the_in_range_verdicts_name_each_point_and_metric_where_gyf_is_not_clearly_below_damping():
    values = (0, 20, 40, 60)
    damp = [_point((100, 100, 100))] * 4
    gyf = [
        _point((50, 50, 50)),  # clearly below on all three
        _point((50, 99.9, 50)),  # jerk: 0.1 apart, within 1.96 * sqrt(2 / 100) = 0.28
        _point((200, 200, 200)),  # above, but outside the range
        _point((50, 50, 50), unstable=100),  # every rollout reset: nothing to be below with
    ]
    assert points_inside(values, (0, 20)) == [0, 20]
    assert in_range_misses(values, gyf, damp, (0, 20)) == [(20, ["peak jerk"])]
    assert in_range_misses(values, gyf, damp, (0, 0)) == []
    assert in_range_misses(values, gyf, damp, (40, 60)) == [
        (40, ["peak contact force", "peak jerk", "peak net force"]),
        (60, ["peak contact force", "peak jerk", "peak net force"]),
    ]


def test_the_sweep_writes_its_report_and_resumes(tmp_path):
    cfg = RobustnessCfg(rollouts=2, out=tmp_path, axes=("slope_deg",), envs=2, threads=1)
    assert len(plan(cfg)) == 4 * 1 * 3  # values x scenarios (drop only) x methods
    out = robustness(cfg, show_progress=False)
    text = out.read_text()
    assert re.search(
        r"^12 cells \(controller, scenario, condition\); their own run times add up to \d+ min\.$", text, re.M
    )
    assert re.search(r"^\| transition \| `[^`]*transition\.pt` \| `[0-9a-f]{12}` \|$", text, re.M)
    assert re.search(r"^\| slope under the drop \[°\] \| drop \|( (none|[0-9.]+) \|){3}$", text, re.M)
    # The shipped transition policy trained on a flat floor: the 0° point is the one inside.
    assert "## Inside the training's ranges" in text and re.search(r"GYF is below Damping at [01] of 1 in-range", text)
    assert re.search(r"^\| slope under the drop \[°\] \| drop \| 0 \| 0 \| (none|0 \(peak [a-z ,]+\)) \|$", text, re.M)
    assert (tmp_path / "robustness_slope_deg.png").stat().st_size > 1000
    rows = (tmp_path / "robustness.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 4 * 3 and all(np.isfinite(float(x)) for x in rows[1].split(",")[4:7])
    cell = tmp_path / "cells" / "slope_deg=20" / "drop" / "gyf" / "cell.json"
    stamp = cell.stat().st_mtime_ns
    robustness(cfg, show_progress=False)
    assert cell.stat().st_mtime_ns == stamp
    # gyf's own robot from a file: every cell reruns under the file's key, to the same numbers.
    csv = (tmp_path / "robustness.csv").read_bytes()
    path = write(tmp_path, bare_robot())
    text = robustness(replace(cfg, model=path), show_progress=False).read_text()
    assert cell.stat().st_mtime_ns != stamp and json.loads(cell.read_text())["model"] == sha256_file(path)
    assert (tmp_path / "robustness.csv").read_bytes() == csv
    assert f"Robot model: `{path}` (sha256 `{sha256_file(path)[:12]}`), not gyf's." in text


def test_an_unknown_axis_is_one_line(tmp_path):
    r = run_gyf("robustness", "--axes", "gravity", "--out", tmp_path, timeout=120)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "unknown axis 'gravity'" in lines[0]
