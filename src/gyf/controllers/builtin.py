"""Controllers that need no training: the paper's Damping baseline and a PD pose hold."""

from __future__ import annotations

import numpy as np

from gyf.robot import go1_constants as c
from gyf.sim.command import PDCommand
from gyf.tasks.modes import NOMINAL, Mode
from gyf.tasks.observations import HISTORY, JOINT_POS, OBS_DIM

# [CODE] The official code's damping mode: Kp 0, Kd 40 (sheet 8.3), against the paper text's Kd 0.5.
CODE_DAMPING_KD = 40.0


class DampingController:
    """Kp = 0 and Kd = ``kd`` on every motor: the paper's Damping baseline (Kd 0.5, after Ma et al.
    2023), or with ``kd=CODE_DAMPING_KD`` the official code's (Kd 40)."""

    history_steps = HISTORY

    def __init__(self, num_envs: int, kd: float = c.KD_DEFAULT):
        self.n = num_envs
        self.name = "damping" if kd == c.KD_DEFAULT else f"damping[kd {kd:g}]"
        self._kd_scale = None if kd == c.KD_DEFAULT else np.full(num_envs, kd / c.KD_DEFAULT)

    def reset(self, ids: np.ndarray) -> None:
        pass

    def act(self, obs_history: np.ndarray) -> PDCommand:
        q_now = obs_history[:, -OBS_DIM:][:, JOINT_POS]
        return PDCommand(q_target=q_now, kp_scale=np.zeros(self.n), kd_scale=self._kd_scale)


class HoldController:
    """PD (Kp 20, Kd 0.5) to a fixed nominal pose of one stable mode."""

    history_steps = HISTORY

    def __init__(self, num_envs: int, mode: Mode = Mode.STANDING):
        self.n = num_envs
        self.name = f"hold[{mode.name.lower()}]"
        self.q = np.tile(NOMINAL[mode].q, (num_envs, 1))
        self._ones = np.ones(num_envs)

    def reset(self, ids: np.ndarray) -> None:
        pass

    def act(self, obs_history: np.ndarray) -> PDCommand:
        return PDCommand(q_target=self.q, kp_scale=self._ones)
