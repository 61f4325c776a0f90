"""gyf robustness: the axes set what they say, and the sweep runs end to end, resumes and takes a model file."""

import json
import re
from dataclasses import replace

import numpy as np
import pytest

from gyf.evaluation.robustness import AXES, RobustnessCfg, plan, robustness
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


def test_the_sweep_writes_its_report_and_resumes(tmp_path):
    cfg = RobustnessCfg(rollouts=2, out=tmp_path, axes=("slope_deg",), envs=2, threads=1)
    assert len(plan(cfg)) == 4 * 1 * 3  # values x scenarios (drop only) x methods
    out = robustness(cfg, show_progress=False)
    text = out.read_text()
    assert re.search(r"^\| slope under the drop \[°\] \| drop \|( (none|[0-9.]+) \|){3}$", text, re.M)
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
