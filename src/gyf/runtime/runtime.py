"""The 50 Hz deployment loop: robot state -> observation history -> guardian -> safety layer -> motor command.

Every period the loop reads the robot's newest state, builds o_k and the 3-step history,
runs the guardian (``GuardianPolicy``) and sends position-mode targets with Kp/Kd, after
the safety layer:

* targets are clamped to the range the robot accepts (the manifest's limits);
* a NaN or out-of-range value in the state, the observation or an output, a state older
  than ``stale_periods`` control periods, and an inference past its deadline each latch
  **damping** (Kp 0, Kd 0.5 about the measured pose) on that very step; the runtime then
  holds damping for ``fault_hold_s`` and exits with the fault (a restart clears it);
* SIGINT or SIGTERM puts the robot in damping for ``stop_hold_s``, then the loop ends cleanly.

Every step is a record in the run log (``runlog.py``). The robot is anything with the
``Robot`` interface: ``sim_robot.UdpRobot`` (the simulated Go1 behind UDP) or
``go1_robot.Go1Robot`` (Unitree's SDK).
"""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from gyf.runtime.manifest import Manifest
from gyf.runtime.policy_runtime import Decision, GuardianPolicy, RobotState, observation
from gyf.runtime.runlog import FAULT_CODE, RunLog
from gyf.stop_signals import StopSignals

DAMPING_CHOICE = -1
TARGET_SLACK_RAD = 1e-3  # float32 rounding of a clipped target; within it the clamp applies, past it damping


@dataclass
class MotorCommand:
    """Position-mode command per motor (LowCmd), (12,) each: q, dq targets, Kp, Kd, feed-forward torque.

    fall_over: the guardian judged the fall over (the simulated robot's metrics stop there; the Go1 ignores it).
    state_tick: tick of the state the command was computed from (the simulated robot's delay is counted from it).
    """

    q: np.ndarray
    dq: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau: np.ndarray
    fall_over: bool = False
    state_tick: int = 0


class Robot(Protocol):
    """The low-level robot link, shaped like the Go1 SDK's LowCmd / LowState exchange."""

    def latest_state(self) -> RobotState | None:
        """The newest valid state received (None before the first)."""

    def send(self, cmd: MotorCommand) -> None:
        """Send a command; the robot keeps applying it until the next."""

    def link_faults(self) -> tuple[int, int, int]:
        """Cumulative (malformed or truncated packets, wrong checksums, out-of-order sequence numbers)."""

    def close(self) -> None:
        """Release the link."""


@dataclass(frozen=True)
class RuntimeCfg:
    stale_periods: float = 2.0
    """A state older than this many control periods is stale: damping."""
    inference_deadline_s: float = 0.010
    """An inference slower than this is late: damping (half the 20 ms period leaves the rest for I/O)."""
    fault_hold_s: float = 0.5
    """After a fault, damping is streamed this long before the runtime exits with the fault."""
    stop_hold_s: float = 0.2
    """After SIGINT/SIGTERM, damping is streamed this long before a clean exit."""
    wait_first_state_s: float = 2.0
    """No state at all within this long after the start is a fault."""
    duration_s: float | None = None
    """Stop (cleanly) after this long; None: until a signal or the simulated robot's last rollout."""
    contact_threshold: float | None = None
    """Foot-force threshold for contact (None: the manifest's, in N; the Go1's raw sensor needs its own)."""


@dataclass(frozen=True)
class RunResult:
    steps: int
    fault: str  # FAULTS value; "none" or "stop_signal" are clean
    message: str
    log: Path | None

    @property
    def ok(self) -> bool:
        return self.fault in ("none", "stop_signal")


def damping_command(m: Manifest, q_now: np.ndarray, state_tick: int = 0) -> MotorCommand:
    """Kp 0, Kd 0.5 on every motor, the target the measured pose (the project's DampingController)."""
    z = np.zeros(12)
    return MotorCommand(
        q_now.copy(), z, np.full(12, m.damping_kp), np.full(12, m.damping_kd), z.copy(), state_tick=state_tick
    )


def state_fault(s: RobotState, m: Manifest) -> str | None:
    """Why a state must not reach the policy (NaN, unnormalizable quaternion, joint or rate out of range), or None."""
    lim = m.limits
    parts = (s.quat_wxyz, s.gyro_rad_s, s.q_rad, s.dq_rad_s, s.foot_force)
    if not all(np.isfinite(p).all() for p in parts):
        return "non-finite value in the robot state"
    if abs(np.linalg.norm(s.quat_wxyz) - 1.0) > lim.quat_norm_tolerance:
        return f"IMU quaternion norm {np.linalg.norm(s.quat_wxyz):.3f} is not 1"
    margin = lim.obs_joint_margin_rad
    if ((s.q_rad < lim.joint_lower_rad - margin) | (s.q_rad > lim.joint_upper_rad + margin)).any():
        return "joint position outside the joint range"
    if np.abs(s.gyro_rad_s).max() > lim.obs_max_ang_vel_rad_s or np.abs(s.dq_rad_s).max() > lim.obs_max_joint_vel_rad_s:
        return "body rate or joint speed out of range"
    return None


def decision_fault(d: Decision, m: Manifest) -> str | None:
    """Why the guardian's outputs must not reach the motors (NaN, absurd height, target out of range), or None."""
    lo, hi = m.limits.height_range_m
    if not (np.isfinite(d.q_target).all() and np.isfinite(d.logits).all() and math.isfinite(d.height_m)):
        return "non-finite network output"
    if not lo <= d.height_m <= hi:
        return f"planner height estimate {d.height_m:.2f} m out of range"
    # The graphs clip to this range themselves: a target past it is a broken file, not a pose.
    lim = m.limits
    if (
        (d.q_target < lim.target_lower_rad - TARGET_SLACK_RAD) | (d.q_target > lim.target_upper_rad + TARGET_SLACK_RAD)
    ).any():
        return "joint target outside the range the robot accepts"
    return None


def _sleep_until(t: float) -> None:
    dt = t - time.monotonic()
    if dt > 0:
        time.sleep(dt)


def run(
    robot: Robot,
    m: Manifest,
    cfg: RuntimeCfg = RuntimeCfg(),
    log_path: Path | None = None,
    policy: GuardianPolicy | None = None,
    on_episode: Callable[[int], None] | None = None,
) -> RunResult:
    """The loop until a stop signal, ``cfg.duration_s``, the robot's last rollout, or a fault (see the module doc).

    ``on_episode(k)`` is called when the robot's k-th rollout begins (a progress display), off the
    hot path: once a rollout."""
    policy = policy or GuardianPolicy(m)
    period = m.control_dt_s
    lay = m.obs
    threshold = lay.foot_contact_threshold_n if cfg.contact_threshold is None else cfg.contact_threshold
    log = (
        RunLog(log_path, {"manifest": str(m.root), "guardian": m.guardian, "control_dt_s": period})
        if log_path
        else None
    )
    history = np.zeros((lay.history, lay.obs_dim))
    last_action = np.zeros(12)
    episode: int | None = None
    fault, message, fault_t = "none", "", 0.0
    stop_t: float | None = None
    q_hold = np.zeros(12)
    step = 0
    t_start = time.monotonic()
    t_next = t_start
    t_prev = t_start
    with StopSignals() as stop:
        try:
            while True:
                _sleep_until(t_next)
                t0 = time.monotonic()
                s = robot.latest_state()
                rec = log.clear() if log else None
                inference = 0.0
                d: Decision | None = None
                if stop.requested and stop_t is None:
                    stop_t = t0
                    if fault == "none":
                        fault, message = "stop_signal", f"stopped by {signal.Signals(stop.signum).name}: damping"
                if s is not None and s.done and fault == "none":
                    message = "the simulated robot finished its rollouts"
                    break
                if fault == "none":
                    if s is None:
                        if t0 - t_start > cfg.wait_first_state_s:
                            fault, message = "no_state", f"no robot state within {cfg.wait_first_state_s:.1f} s"
                    elif t0 - s.received_s > cfg.stale_periods * period:
                        fault, message = (
                            "stale_state",
                            (
                                f"robot state stale for {1e3 * (t0 - s.received_s):.0f} ms at step {step} "
                                f"(limit {1e3 * cfg.stale_periods * period:.0f} ms)"
                            ),
                        )
                    elif (why := state_fault(s, m)) is not None:
                        fault, message = "bad_state", f"{why} at step {step}"
                    if fault == "none" and s is not None:
                        if s.episode != episode:  # a new rollout of the simulated robot, or the first state
                            episode = s.episode
                            if on_episode is not None:
                                on_episode(episode)
                            policy.reset()
                            last_action = s.q_rad.copy()
                            history[:] = observation(s, last_action, m, threshold)
                        else:
                            history[:-1] = history[1:]
                            history[-1] = observation(s, last_action, m, threshold)
                        ti = time.perf_counter()
                        d = policy.act(history.reshape(-1))
                        inference = time.perf_counter() - ti
                        if (why := decision_fault(d, m)) is not None:
                            fault, message = "bad_output", f"{why} at step {step}"
                        elif inference > cfg.inference_deadline_s:
                            fault, message = (
                                "late_inference",
                                (
                                    f"inference took {1e3 * inference:.1f} ms at step {step} "
                                    f"(deadline {1e3 * cfg.inference_deadline_s:.1f} ms)"
                                ),
                            )
                    if fault != "none":
                        fault_t = t0
                if s is not None:
                    q_hold = s.q_rad if np.isfinite(s.q_rad).all() else q_hold
                tick = s.tick if s is not None else 0
                if fault == "none" and d is not None:
                    q = np.clip(d.q_target, m.limits.target_lower_rad, m.limits.target_upper_rad)
                    cmd = MotorCommand(
                        q, np.zeros(12), np.full(12, d.kp), np.full(12, d.kd), np.zeros(12), d.fall_over, tick
                    )
                    last_action = q
                else:  # with Kp 0 the target does not matter: damping is safe even before the first state
                    cmd = damping_command(m, q_hold, tick)
                robot.send(cmd)
                t1 = time.monotonic()
                if rec is not None:
                    _record(
                        rec,
                        t0 - t_start,
                        step,
                        s,
                        t0,
                        history[-1],
                        d,
                        cmd,
                        fault,
                        t0 - t_prev,
                        inference,
                        t1 - t0,
                        robot.link_faults(),
                    )
                    log.write()
                step += 1
                t_prev = t0
                if cfg.duration_s is not None and t0 - t_start >= cfg.duration_s and fault == "none":
                    break
                if stop_t is not None and t0 - stop_t >= cfg.stop_hold_s:
                    break
                if fault not in ("none", "stop_signal") and t0 - fault_t >= cfg.fault_hold_s:
                    break
                t_next += period
                if t_next < time.monotonic():  # overrun: skip the missed periods rather than bursting
                    t_next = time.monotonic()
        finally:
            if log:
                log.close()
    return RunResult(step, fault, message, log_path)


def _record(rec, t_s, step, s, now, obs, d, cmd, fault, period, inference, compute, link) -> None:
    rec["t_s"], rec["step"], rec["fault"] = t_s, step, FAULT_CODE[fault]
    if s is not None:
        rec["episode"], rec["tick"], rec["state_age_s"] = s.episode, s.tick, now - s.received_s
        rec["quat_wxyz"], rec["gyro_rad_s"], rec["q_rad"] = s.quat_wxyz, s.gyro_rad_s, s.q_rad
        rec["dq_rad_s"], rec["foot_force"] = s.dq_rad_s, s.foot_force
    rec["obs"] = obs
    if d is not None and fault == "none":
        rec["choice"], rec["cmd"], rec["height_m"], rec["logits"] = d.choice, d.cmd, d.height_m, d.logits
    else:
        rec["choice"] = DAMPING_CHOICE
    rec["q_target_rad"], rec["kp"], rec["kd"] = cmd.q, cmd.kp[0], cmd.kd[0]
    rec["loop_period_s"], rec["inference_s"], rec["step_compute_s"] = period, inference, compute
    rec["bad_packets"], rec["bad_checksums"], rec["out_of_order"] = link
