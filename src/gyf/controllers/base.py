"""The one controller interface every policy implements (built-in, learned, the guardian)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass
class PDCommand:
    """What a controller sends each 50 Hz step.

    q_target: (n, 12) joint targets (rad).
    kp_scale: (n,) multiplier of each environment's Kp (1 = normal PD, 0 = damping).
    kd_scale: (n,) multiplier of each environment's Kd, or None for 1 everywhere.
    """

    q_target: np.ndarray
    kp_scale: np.ndarray
    kd_scale: np.ndarray | None = None


class Controller(Protocol):
    """A 50 Hz policy over the 3-step observation history."""

    name: str

    def reset(self, ids: np.ndarray) -> None:
        """Forget any internal state of environments ``ids`` (new episode)."""

    def act(self, obs_history: np.ndarray) -> PDCommand:
        """obs_history: (n, 138) = [o_{k-2}, o_{k-1}, o_k] -> the command for step k."""


@runtime_checkable
class FallAware(Protocol):
    """A controller that can tell when a fall it handled is over (the Guardian, from its planner)."""

    def fall_over(self) -> np.ndarray:
        """(n,) bool after ``act``: the fall is over (the evaluation's "when falling" peaks stop)."""


def mix_commands(use_first: np.ndarray, first: PDCommand, second: PDCommand) -> PDCommand:
    """Per environment, ``first`` where use_first (n,) is True, else ``second``."""
    return PDCommand(
        q_target=np.where(use_first[:, None], first.q_target, second.q_target),
        kp_scale=np.where(use_first, first.kp_scale, second.kp_scale),
        kd_scale=None
        if first.kd_scale is None and second.kd_scale is None
        else np.where(use_first, _ones_if_none(first.kd_scale, use_first), _ones_if_none(second.kd_scale, use_first)),
    )


def _ones_if_none(scale: np.ndarray | None, like: np.ndarray) -> np.ndarray:
    return np.ones(len(like)) if scale is None else scale
