"""Evaluation end to end: determinism, outputs, unstable handling."""

import csv
import json

import numpy as np
import pytest

from gyf.evaluation.runner import METRIC_KEYS, _condition_shares, run_rollouts, write_results
from gyf.sim.batch_sim import SimCfg
from gyf.sim.command import PDCommand
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.modes import REGULAR
from gyf.tasks.safety import SafetyPeaks
from gyf.tasks.scenarios import get_scenario

SMALL = EnvCfg(SimCfg(num_envs=8))


def test_same_seed_same_numbers_other_seed_other_numbers():
    a = run_rollouts("damping", "drop", 8, seed=3, env_cfg=SMALL, show_progress=False)
    b = run_rollouts("damping", "drop", 8, seed=3, env_cfg=SMALL, show_progress=False)
    c = run_rollouts("damping", "drop", 8, seed=4, env_cfg=SMALL, show_progress=False)
    for k in METRIC_KEYS:
        np.testing.assert_array_equal(a.peaks[k], b.peaks[k])
        assert not np.array_equal(a.peaks[k], c.peaks[k])


def test_damping_drop_numbers_are_physical():
    r = run_rollouts("damping", "drop", 16, seed=0, env_cfg=EnvCfg(SimCfg(num_envs=16)), show_progress=False)
    s = r.summary
    # A 12.7 kg robot dropped 0.1 m: impacts of hundreds of newtons, accelerations of several g.
    assert 200 < s["peak_contact_force_n"]["mean"] < 5000
    assert 20 < s["peak_base_acc_m_s2"]["mean"] < 500
    np.testing.assert_allclose(
        r.peaks["peak_base_net_force_n"] / r.peaks["peak_base_acc_m_s2"], 5.204, atol=1.0
    )  # trunk mass, +-1 kg randomized
    assert s["final_mode_fraction"]["none"] == 1.0  # limp robots end in no stable mode


def test_eval_writes_csv_summary_and_series(tmp_path):
    r = run_rollouts("hold", "ball", 4, seed=0, env_cfg=EnvCfg(SimCfg(num_envs=4)), show_progress=False, working="hold")
    write_results(r, tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in (*METRIC_KEYS, "final_mode_fraction", "unstable_resets", "rollouts", "seed", "controller", "scenario"):
        assert key in summary
    assert set(summary["final_mode_fraction"]) == {"regular", "reversed", "standing", "none"}
    rows = (tmp_path / "rollouts.csv").read_text().strip().splitlines()
    assert len(rows) == 5
    series = np.load(tmp_path / "series.npz")
    assert series["contact_force_n"].shape == (4, 800)  # 1 s standing + 3 s, 4 substeps per 20 ms
    # The ball hits the standing robot: contact force is non-zero at some point.
    assert series["contact_force_n"].max() > 10.0


def test_ball_hands_over_at_contact_and_is_removed():
    env = FallEnv(get_scenario("ball"), EnvCfg(SimCfg(num_envs=4)), seed=0)
    env.reset()
    assert not env.active.any()
    hold = PDCommand(np.tile(env.initial_q_target[0], (4, 1)), np.ones(4))
    for _ in range(env.disturbance_step + 50):
        env.step(hold)
    # PD alone does not balance the standing pose: a robot already tipping may dodge the ball,
    # which then hands over at its 1 s time-out.
    assert env.ball_touched.sum() >= 3 and env.active.all() and env.ball_gone.all()
    assert (env.sim.qpos[:, env.sim.ball_qpos_adr + 2] > 5.0).all()  # parked


def test_unstable_env_is_reset_and_counted():
    env = FallEnv(get_scenario("drop"), EnvCfg(SimCfg(num_envs=3)), seed=0)
    env.reset()
    env.sim.qvel[2, 6] = np.inf
    out = env.step(PDCommand(np.tile(REGULAR.q, (3, 1)), np.ones(3)))
    assert out.unstable.tolist() == [False, False, True]
    assert env.unstable_resets == 1
    assert env.step_count[2] == 0 and np.isfinite(env.sim.qvel).all()


def test_peaks_count_only_from_the_handover():
    acc = SafetyPeaks(2)
    still = np.zeros((2, 2, 3))
    big = np.array([500.0, 500.0])[:, None] * np.ones((2, 2))
    # Step 1: both bodies pressed with 500 N, only env 1 handed over; step 2: 100 N, both.
    acc.update(still, big, active=np.array([False, True]))
    acc.update(still, big / 5, active=np.array([True, True]))
    np.testing.assert_allclose(acc.result(np.full(2, 5.0))["peak_contact_force_n"], [100.0, 500.0])


def test_series_keep_every_step_before_the_handover():
    r = run_rollouts(
        "damping", "ball", 2, seed=0, env_cfg=EnvCfg(SimCfg(num_envs=2)), show_progress=False, working="hold"
    )
    # 4 s at 200 Hz. PD-holding the standing pose topples within the 1 s before the ball: the series
    # records those impacts, the peaks (from the ball's first contact on) do not count them.
    assert r.contact_series_n.shape == (2, 200 * 4)
    assert (r.contact_series_n[:, :200].max(axis=1) > 100.0).all()


def test_ball_scenario_records_the_working_policy():
    r = run_rollouts(
        "damping", "ball", 2, seed=0, env_cfg=EnvCfg(SimCfg(num_envs=2)), show_progress=False, working="hold"
    )
    assert r.summary["working_policy"] == "hold"
    assert (r.peaks["peak_contact_force_n"] > 10.0).all()


def test_standup_reports_standing_success():
    r = run_rollouts("hold-regular", "standup", 2, seed=0, env_cfg=EnvCfg(SimCfg(num_envs=2)), show_progress=False)
    assert r.summary["standing_success_fraction"] == 0.0  # holding the regular pose never stands up
    assert r.summary["upright_on_hind_feet_fraction"] == 0.0
    assert r.summary["standing_in_last_window_fraction"] == 0.0
    assert r.summary["standing_time_fraction"] == 0.0
    assert r.summary["fall_rule_spike_fraction"] == 0.0  # at rest on four feet the trunk never jolts
    assert r.summary["final_mode_fraction"]["regular"] == 1.0
    # On four feet, nose level: both hind feet are down, the front ones are not up, the nose is not up.
    end = r.summary["standing_conditions_at_end"]
    assert end["both_hind_feet_down"] == {"met": 1.0, "only_miss": 0.0}
    assert end["front_feet_up"]["met"] == end["nose_up"]["met"] == 0.0
    assert r.contact_series_n.shape == (2, 12 * 50 * 4)
    assert r.summary["stance_non_foot_contact_n"] < 1.0  # on its four feet, nothing else touches
    assert r.summary["stance_under_5n_fraction"] == 1.0
    # No rollout stands, so there is no standing stance to average.
    assert r.summary["stance_of_standing_rollouts"] == {
        "rollouts": 0,
        "non_foot_contact_n": None,
        "under_5n_fraction": None,
    }


def test_condition_shares_count_the_rollouts_missing_the_mode_on_one_condition_alone():
    met = {
        "settled": np.array([True, False, False, True]),
        "both_hind_feet_down": np.array([True, True, False, False]),
    }
    ok = np.array([True, True, True, False])  # the last rollout went unstable
    shares = _condition_shares(met, ok)
    # Of the three stable rollouts: one meets both, one misses only settled, one misses both.
    assert shares["settled"] == {"met": pytest.approx(1 / 3), "only_miss": pytest.approx(1 / 3)}
    assert shares["both_hind_feet_down"] == {"met": pytest.approx(2 / 3), "only_miss": 0.0}
    assert _condition_shares(met, np.zeros(4, dtype=bool)) == {}


def test_standup_reports_the_non_foot_contact_a_robot_leans_on():
    """Holding the reversed pose from a regular start swings the legs up: the trunk ends on the floor."""
    r = run_rollouts("hold-reversed", "standup", 2, seed=0, env_cfg=EnvCfg(SimCfg(num_envs=2)), show_progress=False)
    assert r.summary["stance_non_foot_contact_n"] > 50.0  # a good part of the robot's 12.7 kg
    assert r.summary["stance_under_5n_fraction"] == 0.0


def test_the_standing_rollouts_stance_is_averaged_over_the_rollouts_that_stand():
    r = run_rollouts("standing", "standup", 2, seed=0, env_cfg=EnvCfg(SimCfg(num_envs=2)), show_progress=False)
    up = r.summary["stance_of_standing_rollouts"]
    assert up["rollouts"] == round(2 * r.summary["standing_success_fraction"]) == 2  # the shipped policy rises
    assert r.summary["standing_in_last_window_fraction"] == 1.0  # the last step is in the window
    assert 0.9 < r.summary["standing_time_fraction"] <= 1.0  # kneeling is still: it stays in the mode
    # ... onto its shins (docs/results.md): more than its feet on the ground, so not on its hind legs alone
    assert r.summary["stance_non_foot_contact_n"] > 5.0
    assert r.summary["upright_on_hind_feet_fraction"] == 0.0
    assert up["non_foot_contact_n"] == pytest.approx(r.summary["stance_non_foot_contact_n"])
    assert up["under_5n_fraction"] == r.summary["stance_under_5n_fraction"]


def test_disturbance_scenarios_report_whether_the_working_phase_held():
    """On flat ground the working policy is still on its hind feet after 1 s; damping it collapses."""
    held = run_rollouts("damping", "ball", 8, seed=0, env_cfg=SMALL, show_progress=False, working="standing")
    assert held.summary["standing_at_disturbance_fraction"] >= 0.75
    slumped = run_rollouts("damping", "ball", 8, seed=0, env_cfg=SMALL, show_progress=False, working="damping")
    assert slumped.summary["standing_at_disturbance_fraction"] == 0.0
    drop = run_rollouts("damping", "drop", 2, seed=0, env_cfg=EnvCfg(SimCfg(num_envs=2)), show_progress=False)
    assert "standing_at_disturbance_fraction" not in drop.summary  # no disturbance, nothing to hold until


def test_summary_and_csv_name_the_body_that_bore_each_peak(tmp_path):
    r = run_rollouts("damping", "drop", 8, seed=0, env_cfg=SMALL, show_progress=False)
    shares = r.summary["peak_contact_body_fraction"]
    assert abs(sum(shares.values()) - 1.0) < 1e-9 and list(shares.values()) == sorted(shares.values(), reverse=True)
    assert (r.peak_contact_body >= 0).all()  # a limp robot dropped from 0.1 m always lands on more than its feet
    write_results(r, tmp_path)
    rows = (tmp_path / "rollouts.csv").read_text().splitlines()
    assert rows[0].split(",")[9] == "peak_contact_body"
    from gyf.robot.go1_model import SENSED_BODIES

    assert all(row.split(",")[9] in SENSED_BODIES for row in rows[1:])


def test_every_evaluation_writes_both_protocols(tmp_path):
    r = run_rollouts("damping", "drop", 8, seed=0, env_cfg=SMALL, show_progress=False)
    write_results(r, tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["paper_protocol"]) == set(METRIC_KEYS)
    with open(tmp_path / "rollouts.csv") as f:
        rows = list(csv.DictReader(f))
    for k in METRIC_KEYS:
        paper = np.array([float(row[f"paper_{k}"]) for row in rows])
        np.testing.assert_allclose(summary["paper_protocol"][k]["mean"], paper.mean(), rtol=1e-6)
    # Sampled once per 20 ms and vertical only, the paper's peaks lie below ours on a limp drop.
    ours = np.array([float(row["peak_contact_force_n"]) for row in rows])
    assert (np.array([float(row["paper_peak_contact_force_n"]) for row in rows]) <= ours * 1.5).all()
    assert summary["paper_protocol"]["peak_base_jerk_m_s3"]["mean"] < summary["peak_base_jerk_m_s3"]["mean"] / 2


def test_an_imu_dropout_holds_gyro_and_gravity_from_the_falls_start():
    """Fixed PD targets, so both runs move the same; noise off. The dropout's readings stay at the start's for
    10 steps (0.2 s: the drop lands within them), then follow the robot again; the joints are never held."""
    from gyf.tasks.observations import ANG_VEL, GRAVITY, JOINT_POS, NoiseCfg

    def run(dropout_s):
        env = FallEnv(
            get_scenario("drop"), EnvCfg(SimCfg(num_envs=2), NoiseCfg(enabled=False, imu_dropout_s=dropout_s)), seed=4
        )
        obs = [env.reset()[:, -46:]]
        for _ in range(15):
            obs.append(env.step(PDCommand(np.tile(REGULAR.q, (2, 1)), np.ones(2))).obs_history[:, -46:])
        return np.stack(obs)  # (16, 2, 46)

    live, held = run(0.0), run(0.2)
    imu = np.r_[np.arange(46)[ANG_VEL], np.arange(46)[GRAVITY]]
    np.testing.assert_array_equal(held[1:11][..., imu], np.broadcast_to(live[0][..., imu], (10, 2, 6)))
    assert np.abs(live[1:11][..., imu] - live[0][..., imu]).max() > 0.1  # the live IMU did move
    np.testing.assert_array_equal(held[11:][..., imu], live[11:][..., imu])
    np.testing.assert_array_equal(held[..., JOINT_POS], live[..., JOINT_POS])
