"""The runtime's per-step log: one fixed-size binary record per 50 Hz step, flushed as it goes.

File layout: one JSON line (format, the record dtype, the run's metadata), then the records
back to back (numpy ``STEP_DTYPE``, little-endian). A run cut short leaves every record
written up to the cut; ``read_log`` drops a trailing partial one.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

LOG_FORMAT = "gyf-runlog-1"
# Why a step was not driven by the guardian (0: it was). Latched faults hold damping until a restart.
FAULTS = {
    0: "none",
    1: "stale_state",
    2: "bad_state",
    3: "bad_output",
    4: "late_inference",
    5: "stop_signal",
    6: "no_state",
}
FAULT_CODE = {v: k for k, v in FAULTS.items()}

STEP_DTYPE = np.dtype(
    [
        ("t_s", "<f8"),  # since the loop started (monotonic)
        ("step", "<i8"),
        ("episode", "<i4"),
        ("tick", "<u4"),
        ("state_age_s", "<f4"),
        ("quat_wxyz", "<f4", 4),
        ("gyro_rad_s", "<f4", 3),
        ("q_rad", "<f4", 12),
        ("dq_rad_s", "<f4", 12),
        ("foot_force", "<f4", 4),
        ("obs", "<f4", 46),
        ("choice", "i1"),  # -1: damping by the safety layer
        ("cmd", "i1"),
        ("height_m", "<f4"),
        ("logits", "<f4", 3),
        ("q_target_rad", "<f4", 12),
        ("kp", "<f4"),
        ("kd", "<f4"),
        ("fault", "i1"),  # FAULTS
        ("loop_period_s", "<f4"),  # since the previous step started
        ("inference_s", "<f4"),
        ("step_compute_s", "<f4"),  # state read to command sent
        # Cumulative counts of packets the robot link rejected, never turned into commands.
        ("bad_packets", "<u4"),
        ("bad_checksums", "<u4"),
        ("out_of_order", "<u4"),
    ]
)


class RunLog:
    """Appends STEP_DTYPE records to ``path``; ``meta`` goes into the header."""

    def __init__(self, path: Path, meta: dict):
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._f = open(path, "wb")
        header = {"format": LOG_FORMAT, "dtype": STEP_DTYPE.descr, "meta": meta}
        self._f.write((json.dumps(header) + "\n").encode())
        self.rec = np.zeros((), dtype=STEP_DTYPE)  # filled field by field each step, then written
        self._zero = np.zeros((), dtype=STEP_DTYPE)
        self.steps = 0

    def clear(self) -> np.ndarray:
        """The record of a new step, all zeros (a step without state leaves its state fields 0)."""
        self.rec[()] = self._zero
        return self.rec

    def write(self) -> None:
        self._f.write(self.rec.tobytes())
        self._f.flush()
        self.steps += 1

    def close(self) -> None:
        self._f.close()


@dataclass(frozen=True)
class Log:
    meta: dict
    steps: np.ndarray  # (T,) STEP_DTYPE


def read_log(path: Path) -> Log:
    data = path.read_bytes()
    nl = data.index(b"\n")
    header = json.loads(data[:nl])
    if header.get("format") != LOG_FORMAT:
        raise ValueError(f"{str(path)!r} is not a gyf run log")
    body = data[nl + 1 :]
    n = len(body) // STEP_DTYPE.itemsize
    return Log(header["meta"], np.frombuffer(body[: n * STEP_DTYPE.itemsize], dtype=STEP_DTYPE))
