"""What a controller sends the simulation every 50 Hz step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class PDCommand:
    """Joint PD targets and gain scales for one control step.

    q_target: (n, 12) joint targets (rad).
    kp_scale: (n,) multiplier of each environment's Kp (1 = normal PD, 0 = damping).
    kd_scale: (n,) multiplier of each environment's Kd, or None for 1 everywhere.
    """

    q_target: np.ndarray
    kp_scale: np.ndarray
    kd_scale: np.ndarray | None = None


def mix_commands(use_first: np.ndarray, first: PDCommand, second: PDCommand) -> PDCommand:
    """Per environment, ``first`` where use_first (n,) is True, else ``second``."""
    if first.kd_scale is None and second.kd_scale is None:
        kd = None
    else:
        ones = np.ones(len(use_first))
        kd = np.where(
            use_first,
            ones if first.kd_scale is None else first.kd_scale,
            ones if second.kd_scale is None else second.kd_scale,
        )
    return PDCommand(
        q_target=np.where(use_first[:, None], first.q_target, second.q_target),
        kp_scale=np.where(use_first, first.kp_scale, second.kp_scale),
        kd_scale=kd,
    )
