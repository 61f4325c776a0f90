"""Evaluation end to end: determinism, outputs, unstable handling."""

import json

import numpy as np

from gyf.controllers.base import PDCommand
from gyf.evaluation.runner import METRIC_KEYS, run_rollouts, write_results
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.modes import REGULAR
from gyf.tasks.scenarios import get_scenario

SMALL = EnvCfg(num_envs=8)


def test_same_seed_same_numbers_other_seed_other_numbers():
    a = run_rollouts("damping", "drop", 8, seed=3, env_cfg=SMALL, show_progress=False)
    b = run_rollouts("damping", "drop", 8, seed=3, env_cfg=SMALL, show_progress=False)
    c = run_rollouts("damping", "drop", 8, seed=4, env_cfg=SMALL, show_progress=False)
    for k in METRIC_KEYS:
        np.testing.assert_array_equal(a.peaks[k], b.peaks[k])
        assert not np.array_equal(a.peaks[k], c.peaks[k])


def test_damping_drop_numbers_are_physical():
    r = run_rollouts("damping", "drop", 16, seed=0, env_cfg=EnvCfg(num_envs=16), show_progress=False)
    s = r.summary
    # A 12.7 kg robot dropped 0.1 m: impacts of hundreds of newtons, accelerations of several g.
    assert 200 < s["peak_contact_force_n"]["mean"] < 5000
    assert 20 < s["peak_base_acc_m_s2"]["mean"] < 500
    np.testing.assert_allclose(
        r.peaks["peak_base_net_force_n"] / r.peaks["peak_base_acc_m_s2"], 5.204, atol=1.0
    )  # trunk mass, +-1 kg randomized
    assert s["final_mode_fraction"]["none"] == 1.0  # limp robots end in no stable mode


def test_eval_writes_csv_summary_and_series(tmp_path):
    r = run_rollouts("hold", "ball", 4, seed=0, env_cfg=EnvCfg(num_envs=4), show_progress=False)
    write_results(r, tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in (*METRIC_KEYS, "final_mode_fraction", "unstable_resets", "rollouts", "seed", "controller", "scenario"):
        assert key in summary
    assert set(summary["final_mode_fraction"]) == {"regular", "reversed", "standing", "none"}
    rows = (tmp_path / "rollouts.csv").read_text().strip().splitlines()
    assert len(rows) == 5
    series = np.load(tmp_path / "series.npz")
    assert series["contact_force_n"].shape == (4, 600)
    # The ball hits the standing robot: contact force is non-zero at some point.
    assert series["contact_force_n"].max() > 10.0


def test_ball_hands_over_at_contact_and_is_removed():
    env = FallEnv(get_scenario("ball"), EnvCfg(num_envs=4), seed=0)
    env.reset()
    assert not env.active.any()
    hold = PDCommand(np.tile(env.initial_q_target[0], (4, 1)), np.ones(4))
    for _ in range(50):
        env.step(hold)
    assert env.ball_touched.all() and env.active.all() and env.ball_gone.all()
    assert (env.sim.qpos[:, env.sim.ball_qpos_adr + 2] > 5.0).all()  # parked


def test_unstable_env_is_reset_and_counted():
    env = FallEnv(get_scenario("drop"), EnvCfg(num_envs=3), seed=0)
    env.reset()
    env.sim.qvel[2, 6] = np.inf
    out = env.step(PDCommand(np.tile(REGULAR.q, (3, 1)), np.ones(3)))
    assert out.unstable.tolist() == [False, False, True]
    assert env.unstable_resets == 1
    assert env.step_count[2] == 0 and np.isfinite(env.sim.qvel).all()
