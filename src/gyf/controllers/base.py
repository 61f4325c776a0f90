"""The one controller interface every policy implements (built-in, learned, the guardian)."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from gyf.sim.command import PDCommand


class Controller(Protocol):
    """A 50 Hz policy over the observation history (the paper's 3 steps)."""

    name: str
    history_steps: int
    """Observation steps it reads, the newest last: 3 (the paper's), more for a policy trained on a
    longer history. The environment keeps as many as its longest reader needs."""

    def reset(self, ids: np.ndarray) -> None:
        """Forget any internal state of environments ``ids`` (new episode)."""

    def act(self, obs_history: np.ndarray) -> PDCommand:
        """obs_history: (n, 46 h) = [..., o_{k-1}, o_k], h >= history_steps -> the command for step k."""


@runtime_checkable
class FallAware(Protocol):
    """A controller that can tell when a fall it handled is over (the Guardian, from its planner)."""

    def fall_over(self) -> np.ndarray:
        """(n,) bool after ``act``: the fall is over (the evaluation's "when falling" peaks stop)."""
