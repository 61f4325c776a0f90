"""Shared by the runtime tests: one guardian export per test session, and a scripted in-process robot."""

from __future__ import annotations

import functools
import tempfile
import time
from pathlib import Path

import numpy as np

from gyf.runtime.policy_runtime import RobotState

# 4 drop rollouts of 75 steps (1.5 s): three land in the regular mode (working -> transition,
# cmd 1), two of them turn over to recovery (cmd 2); one is kept upright by the working policy.
RECORD_ENVS, RECORD_STEPS = 4, 75


@functools.lru_cache(maxsize=1)
def exported():
    """(deployment folder, recording, checks) of the shipped gyf guardian, made once."""
    from gyf.runtime.guardian_export import export_guardian, record_guardian

    # Seed 2's four drops take the planner through all three skills and all three commands.
    rec = record_guardian("gyf", "drop", RECORD_ENVS, RECORD_STEPS, seed=2)
    out = Path(tempfile.mkdtemp(prefix="gyf-runtime-test-"))
    _, checks = export_guardian(out, "gyf", recording=rec)
    return out, rec, checks


def standing_state(m, tick: int = 0) -> RobotState:
    """A robot resting in the regular pose, four feet loaded, stamped now."""
    return RobotState(
        quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
        gyro_rad_s=np.zeros(3),
        q_rad=m.nominal_q_rad["regular"].copy(),
        dq_rad_s=np.zeros(12),
        foot_force=np.full(4, 30.0),
        tick=tick,
        received_s=time.monotonic(),
    )


class ScriptedRobot:
    """An in-process Robot: ``state_fn(i)`` gives the i-th state read (None: nothing new arrived); records commands."""

    def __init__(self, state_fn):
        self.state_fn = state_fn
        self.reads = 0
        self.last: RobotState | None = None
        self.sent = []  # (monotonic time, MotorCommand)

    def latest_state(self):
        s = self.state_fn(self.reads)
        self.reads += 1
        if s is not None:
            self.last = s
        return self.last

    def send(self, cmd) -> None:
        self.sent.append((time.monotonic(), cmd))

    def link_faults(self):
        return (0, 0, 0)

    def close(self) -> None:
        pass
