"""``gyf deploy bench``: the whole guardian's loop on one core, in real time, against an in-process robot.

The robot stands in for the link: each read returns a fresh state (the regular pose with
sensor-sized noise, so the networks see changing inputs). The loop is ``runtime.run``
unchanged, with its log; the numbers come from the log: loop period (start to start) and
inference (planner + controller, the fresh passes included).
"""

from __future__ import annotations

import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gyf.runtime.manifest import load_manifest
from gyf.runtime.policy_runtime import RobotState
from gyf.runtime.runlog import read_log
from gyf.runtime.runtime import RuntimeCfg, run


class _NoisyStandingRobot:
    def __init__(self, q: np.ndarray, seed: int = 0):
        self.q = q
        self.rng = np.random.default_rng(seed)
        self.tick = 0

    def latest_state(self) -> RobotState:
        r = self.rng
        self.tick += 20
        quat = np.r_[1.0, r.uniform(-0.02, 0.02, 3)]
        return RobotState(
            quat / np.linalg.norm(quat),
            r.uniform(-0.2, 0.2, 3),
            self.q + r.uniform(-0.01, 0.01, 12),
            r.uniform(-1.5, 1.5, 12),
            np.full(4, 30.0),
            self.tick,
            0,
            time.monotonic(),
        )

    def send(self, cmd) -> None:
        pass

    def link_faults(self) -> tuple[int, int, int]:
        return (0, 0, 0)

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class BenchResult:
    steps: int
    core: int
    period_ms: np.ndarray  # (3,) p50, p99, max
    jitter_ms: np.ndarray  # (3,) |period - 20 ms|
    inference_ms: np.ndarray  # (3,)

    def table(self) -> str:
        rows = [f"guardian loop on core {self.core}, {self.steps} steps at 50 Hz: p50 / p99 / max (ms)"]
        for name, v in (
            ("loop period", self.period_ms),
            ("period jitter", self.jitter_ms),
            ("inference", self.inference_ms),
        ):
            rows.append(f"{name:14s} {v[0]:7.3f} {v[1]:7.3f} {v[2]:7.3f}")
        return "\n".join(rows)


def _stats(x: np.ndarray) -> np.ndarray:
    return np.array([np.percentile(x, 50), np.percentile(x, 99), x.max()]) * 1e3


def bench_guardian(guardian_dir: Path, steps: int = 10_000, core: int = 0) -> BenchResult:
    m = load_manifest(guardian_dir)
    old = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {core})
    try:
        with tempfile.TemporaryDirectory() as tmp:
            log = Path(tmp) / "bench.gyflog"
            # The deadline is what the bench measures, not a fault here.
            cfg = RuntimeCfg(duration_s=(steps - 1.5) * m.control_dt_s, inference_deadline_s=1.0)
            run(_NoisyStandingRobot(m.nominal_q_rad["regular"]), m, cfg, log)
            steps_log = read_log(log).steps
    finally:
        os.sched_setaffinity(0, old)
    period = steps_log["loop_period_s"][1:].astype(np.float64)
    return BenchResult(
        len(steps_log),
        core,
        _stats(period),
        _stats(np.abs(period - m.control_dt_s)),
        _stats(steps_log["inference_s"].astype(np.float64)),
    )
