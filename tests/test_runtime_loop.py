"""The 50 Hz loop and its safety layer against an in-process robot: every fault ends in damping, never in targets."""

import os
import signal
import threading

import numpy as np
import pytest

from gyf.runtime.manifest import load_manifest
from gyf.runtime.policy_runtime import GuardianPolicy
from gyf.runtime.runlog import FAULT_CODE, read_log
from gyf.runtime.runtime import RuntimeCfg, run
from runtime_support import ScriptedRobot, exported, standing_state

# Under a loaded CI machine an inference can take a few ms; these tests are not about speed.
CFG = RuntimeCfg(inference_deadline_s=0.5, fault_hold_s=0.1)


@pytest.fixture(scope="module")
def m():
    return load_manifest(exported()[0])


def is_damping(cmd) -> bool:
    return (cmd.kp == 0.0).all() and (cmd.kd == 0.5).all()


def test_the_loop_sends_guardian_targets_at_50_hz_and_logs_every_step(m, tmp_path):
    robot = ScriptedRobot(lambda i: standing_state(m, tick=20 * i))
    r = run(robot, m, RuntimeCfg(duration_s=0.4, inference_deadline_s=0.5), tmp_path / "run.gyflog")
    assert r.ok and r.fault == "none" and r.steps == 21
    log = read_log(tmp_path / "run.gyflog")
    assert len(log.steps) == r.steps == len(robot.sent)
    assert all((c.kp == 20.0).all() and (c.kd == 0.5).all() for _, c in robot.sent)
    assert set(log.steps["choice"]) <= {0, 1, 2} and (log.steps["fault"] == 0).all()  # never the safety layer's -1
    np.testing.assert_allclose(log.steps["q_target_rad"][-1], robot.sent[-1][1].q, atol=1e-6)
    periods = log.steps["loop_period_s"][1:]
    assert np.median(periods) == pytest.approx(0.02, abs=0.003)
    assert (log.steps["tick"] == 20 * np.arange(r.steps)).all()


@pytest.mark.parametrize(
    "field, value, why",
    [
        ("gyro_rad_s", np.nan, "non-finite"),
        ("q_rad", 7.0, "joint position"),
        ("dq_rad_s", 500.0, "joint speed"),
        ("quat_wxyz", 3.0, "quaternion"),
    ],
)
def test_a_bad_state_latches_damping_on_that_step(m, tmp_path, field, value, why):
    def state(i):
        s = standing_state(m, tick=20 * i)
        if i == 5:
            getattr(s, field)[0] = value
        return s

    robot = ScriptedRobot(state)
    r = run(robot, m, CFG, tmp_path / "run.gyflog")
    assert r.fault == "bad_state" and why in r.message and not r.ok
    kinds = [is_damping(c) for _, c in robot.sent]
    assert kinds[:5] == [False] * 5 and all(kinds[5:])  # damping from the bad step on, good states or not
    assert len(kinds) >= 5 + 5  # held ~0.1 s
    faults = read_log(tmp_path / "run.gyflog").steps["fault"]
    assert (faults[5:] == FAULT_CODE["bad_state"]).all() and (faults[:5] == 0).all()
    assert all(np.isfinite(c.q).all() for _, c in robot.sent)


class BrokenPolicy(GuardianPolicy):
    """The real guardian, whose outputs go bad (or slow) from step ``at`` on."""

    def __init__(self, m, at, q=None, height=None, sleep_s=0.0):
        super().__init__(m)
        self.at, self.q, self.height, self.sleep_s, self.calls = at, q, height, sleep_s, 0

    def act(self, h):
        d = super().act(h)
        self.calls += 1
        if self.calls > self.at:
            if self.q is not None:
                d.q_target = d.q_target + self.q
            if self.height is not None:
                d.height_m = self.height
            if self.sleep_s:
                threading.Event().wait(self.sleep_s)
        return d


@pytest.mark.parametrize(
    "kw, fault",
    [
        ({"q": np.nan}, "bad_output"),
        ({"height": float("inf")}, "bad_output"),
        ({"q": 10.0}, "bad_output"),
        ({"sleep_s": 0.03}, "late_inference"),
    ],
)
def test_bad_or_late_outputs_never_reach_the_motors(m, kw, fault):
    robot = ScriptedRobot(lambda i: standing_state(m, tick=20 * i))
    cfg = RuntimeCfg(inference_deadline_s=0.02 if "sleep_s" in kw else 0.5, fault_hold_s=0.1)
    r = run(robot, m, cfg, policy=BrokenPolicy(m, at=3, **kw))
    assert r.fault == fault and not r.ok
    kinds = [is_damping(c) for _, c in robot.sent]
    assert kinds[:3] == [False] * 3 and all(kinds[3:])
    assert all(np.isfinite(c.q).all() and (c.q <= m.limits.target_upper_rad).all() for _, c in robot.sent)


class Overshoot(GuardianPolicy):
    def act(self, h):
        d = super().act(h)
        d.q_target = self.m.limits.target_upper_rad + 5e-4  # float32 rounding past a clipped target
        return d


def test_targets_a_hair_past_the_range_are_clamped_not_faulted(m):
    robot = ScriptedRobot(lambda i: standing_state(m, tick=20 * i))
    r = run(robot, m, RuntimeCfg(duration_s=0.1, inference_deadline_s=0.5), policy=Overshoot(m))
    assert r.ok
    np.testing.assert_array_equal(robot.sent[-1][1].q, m.limits.target_upper_rad)


def test_stale_state_switches_to_damping_within_one_step_and_fails_the_run(m, tmp_path):
    robot = ScriptedRobot(lambda i: standing_state(m, tick=20 * i) if i < 10 else None)
    r = run(robot, m, CFG, tmp_path / "run.gyflog")
    assert r.fault == "stale_state" and "stale" in r.message and not r.ok
    last_state_s = robot.last.received_s
    first_damping_s = next(t for t, c in robot.sent if is_damping(c))
    # Stale after 2 periods (40 ms); the next step (<= 20 ms later) is damping. 25 ms of slack for a loaded machine.
    assert 0.040 <= first_damping_s - last_state_s <= 0.060 + 0.025
    assert all(is_damping(c) for t, c in robot.sent if t >= first_damping_s)
    steps = read_log(tmp_path / "run.gyflog").steps
    assert steps["state_age_s"][steps["fault"] == FAULT_CODE["stale_state"]][0] > 0.040


def test_no_state_at_all_is_a_fault_after_the_wait(m):
    robot = ScriptedRobot(lambda i: None)
    r = run(robot, m, RuntimeCfg(wait_first_state_s=0.1, fault_hold_s=0.05))
    assert r.fault == "no_state" and all(is_damping(c) for _, c in robot.sent)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_stop_signal_puts_the_robot_in_damping_then_exits_cleanly(m, tmp_path, sig):
    robot = ScriptedRobot(lambda i: standing_state(m, tick=20 * i))
    timer = threading.Timer(0.2, os.kill, (os.getpid(), sig))
    timer.start()
    r = run(robot, m, RuntimeCfg(inference_deadline_s=0.5, stop_hold_s=0.1), tmp_path / "run.gyflog")
    timer.join()
    assert r.ok and r.fault == "stop_signal" and signal.Signals(sig).name in r.message
    kinds = [is_damping(c) for _, c in robot.sent]
    first = kinds.index(True)
    assert 5 <= first and all(kinds[first:]) and len(kinds) - first >= 5
    assert signal.getsignal(sig) is not None  # the handler is put back
    assert read_log(tmp_path / "run.gyflog").steps["fault"][-1] == FAULT_CODE["stop_signal"]
