"""The one controller interface every policy implements (built-in, learned, the guardian)."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from gyf.sim.command import PDCommand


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
