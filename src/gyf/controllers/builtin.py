"""Controllers that need no training: the paper's Damping baseline and a PD pose hold."""

from __future__ import annotations

import numpy as np

from gyf.controllers.base import PDCommand
from gyf.tasks.modes import NOMINAL, Mode
from gyf.tasks.observations import JOINT_POS, OBS_DIM


class DampingController:
    """Kp = 0, Kd = 0.5 on every motor (paper's Damping baseline, after Ma et al. 2023)."""

    name = "damping"

    def __init__(self, num_envs: int):
        self.n = num_envs

    def reset(self, ids: np.ndarray) -> None:
        pass

    def act(self, obs_history: np.ndarray) -> PDCommand:
        q_now = obs_history[:, -OBS_DIM:][:, JOINT_POS]
        return PDCommand(q_target=q_now, kp_scale=np.zeros(self.n))


class HoldController:
    """PD (Kp 20, Kd 0.5) to a fixed nominal pose of one stable mode."""

    def __init__(self, num_envs: int, mode: Mode = Mode.STANDING):
        self.n = num_envs
        self.name = f"hold[{mode.name.lower()}]"
        self.q = np.tile(NOMINAL[mode].q, (num_envs, 1))
        self._ones = np.ones(num_envs)

    def reset(self, ids: np.ndarray) -> None:
        pass

    def act(self, obs_history: np.ndarray) -> PDCommand:
        return PDCommand(q_target=self.q, kp_scale=self._ones)
