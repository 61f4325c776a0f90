"""rsl-rl's ``VecEnv`` over a gyf task (numpy inside, torch at the boundary).

Observations are a TensorDict with the groups ``policy`` (n, 138) and
``privileged`` (n, P). Every step returns newly allocated tensors: rsl-rl's PPO
keeps references to the observations between ``act()`` and ``env.step()``.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict


class Task(Protocol):
    n: int
    num_obs: int
    num_privileged: int
    num_actions: int
    max_episode_length: int

    def reset(self) -> tuple[np.ndarray, np.ndarray]: ...

    def step(self, u: np.ndarray): ...


class GyfVecEnv(VecEnv):
    def __init__(self, task: Task, cfg: dict):
        self.task = task
        self.num_envs = task.n
        self.num_actions = task.num_actions
        self.max_episode_length = task.max_episode_length
        self.device = "cpu"
        self.cfg = cfg
        obs, priv = task.reset()
        self._obs = self._pack(obs, priv)
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long)

    def _pack(self, obs: np.ndarray, priv: np.ndarray) -> TensorDict:
        return TensorDict(
            {
                "policy": torch.from_numpy(obs.astype(np.float32)),
                "privileged": torch.from_numpy(priv.astype(np.float32)),
            },
            batch_size=[self.num_envs],
        )

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        out = self.task.step(actions.detach().to(torch.float64).cpu().numpy())
        self._obs = self._pack(out.obs, out.privileged)
        self.episode_length_buf += 1
        self.episode_length_buf[torch.from_numpy(out.done)] = 0
        extras = {"time_outs": torch.from_numpy(out.time_out.astype(np.float32)), "log": out.log}
        reward = torch.from_numpy(out.reward.astype(np.float32))
        done = torch.from_numpy(out.done.astype(np.float32))
        return self._obs, reward, done, extras
