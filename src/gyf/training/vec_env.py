"""rsl-rl's ``VecEnv`` over a gyf task (numpy or torch inside, torch at the boundary).

Observations are a TensorDict with the groups ``policy`` (n, 138) and
``privileged`` (n, P), and ``physics`` (n, 8) where the task's actor reads the drawn physics.
Every step returns newly allocated tensors: rsl-rl's PPO keeps references to the observations
between ``act()`` and ``env.step()``.

On the CPU backend the task computes in numpy and the tensors wrap its arrays. On a
device-resident MJX backend (``SimCfg.resident``) it computes in torch on the device, and
actions, observations and rewards are handed over as they are, with no copy through the host.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

HOST_DTYPES = {torch.float32: np.float32, torch.bool: np.bool_}


class Task(Protocol):
    n: int
    ref: object  # an empty array of the task's namespace and device
    num_obs: int
    num_privileged: int
    num_actor_physics: int
    num_actions: int
    max_episode_length: int

    def reset(self) -> tuple[np.ndarray, np.ndarray]: ...

    def step(self, u: np.ndarray): ...

    def actor_physics(self) -> np.ndarray: ...


class GyfVecEnv(VecEnv):
    def __init__(self, task: Task, cfg: dict):
        self.task = task
        self.num_envs = task.n
        self.num_actions = task.num_actions
        self.max_episode_length = task.max_episode_length
        self.resident = isinstance(task.ref, torch.Tensor)
        self.device = str(task.ref.device) if self.resident else "cpu"
        self.cfg = cfg
        obs, priv = task.reset()
        self._obs = self._pack(obs, priv)
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)

    def _tensor(self, x, dtype=torch.float32) -> torch.Tensor:
        """A task array as a torch tensor on the env's device (the task's own tensor where it is one)."""
        return x.to(dtype) if self.resident else torch.from_numpy(x.astype(HOST_DTYPES[dtype]))

    def _pack(self, obs, priv) -> TensorDict:
        groups = {"policy": self._tensor(obs), "privileged": self._tensor(priv)}
        if self.task.num_actor_physics:  # a privileged teacher's extra inputs
            groups["physics"] = self._tensor(self.task.actor_physics())
        return TensorDict(groups, batch_size=[self.num_envs], device=self.device)

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        u = actions.detach()
        out = self.task.step(u if self.resident else u.to(torch.float64).cpu().numpy())
        self._obs = self._pack(out.obs, out.privileged)
        self.episode_length_buf += 1
        self.episode_length_buf[self._tensor(out.done, torch.bool)] = 0
        extras = {"time_outs": self._tensor(out.time_out), "log": out.log}
        return self._obs, self._tensor(out.reward), self._tensor(out.done), extras
