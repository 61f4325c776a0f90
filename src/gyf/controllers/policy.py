"""Learned policies behind the Controller interface.

A policy file holds the actor of an rsl-rl checkpoint (observation normalizer +
MLP), its architecture and the config and command that trained it. Shipped
policies live in ``gyf/policies/<name>.pt``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from gyf.errors import PolicyLoadError
from gyf.policy_store import read_torch_file, recorded_task
from gyf.sim.command import PDCommand
from gyf.tasks.actions import NUM_ACTIONS, joint_target_map
from gyf.tasks.observations import HISTORY, MAX_HISTORY, OBS_DIM, history_tail

NORMALIZER_EPS = 1e-2  # rsl-rl EmpiricalNormalization: (x - mean) / (std + eps)


class ActorNet(nn.Module):
    """obs (n, 138) -> normalized action u (n, 12): normalizer then an ELU MLP."""

    def __init__(self, obs_dim: int, hidden_dims: list[int], num_actions: int = NUM_ACTIONS):
        super().__init__()
        self.register_buffer("obs_mean", torch.zeros(1, obs_dim))
        self.register_buffer("obs_std", torch.ones(1, obs_dim))
        layers: list[nn.Module] = []
        dims = [obs_dim, *hidden_dims]
        for a, b in zip(dims[:-1], dims[1:]):
            layers += [nn.Linear(a, b), nn.ELU()]
        layers.append(nn.Linear(dims[-1], num_actions))
        self.mlp = nn.Sequential(*layers)

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        """obs (n, D) as the MLP reads it."""
        return (obs - self.obs_mean) / (self.obs_std + NORMALIZER_EPS)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.normalize(obs))


def policy_file_from_checkpoint(checkpoint: dict, command: str) -> dict:
    """The shippable part of an rsl-rl training checkpoint (actor only, ~1 MB)."""
    sd = checkpoint["actor_state_dict"]
    n_linear = sum(1 for k in sd if k.startswith("mlp.") and k.endswith(".weight"))
    hidden = [int(sd[f"mlp.{2 * i}.weight"].shape[0]) for i in range(n_linear - 1)]
    actor = {k: v for k, v in sd.items() if k.startswith("mlp.")}
    obs_dim = checkpoint["obs_dim"]
    if "obs_normalizer._mean" in sd:
        actor["obs_mean"], actor["obs_std"] = sd["obs_normalizer._mean"], sd["obs_normalizer._std"]
    else:  # trained without a normalizer: (x - 0) / ((1 - eps) + eps) is the identity
        actor["obs_mean"], actor["obs_std"] = torch.zeros(1, obs_dim), torch.full((1, obs_dim), 1.0 - NORMALIZER_EPS)
    return {
        "actor": actor,
        "obs_dim": int(checkpoint["obs_dim"]),
        "num_actions": NUM_ACTIONS,
        "hidden_dims": hidden,
        "train_cfg": checkpoint["train_cfg"],
        "iterations": checkpoint["iter"],
        "env_steps": checkpoint["env_steps"],
        "wall_s": checkpoint["wall_s"],
        "command": command,
    }


def load_actor(path: Path) -> tuple[ActorNet, dict]:
    """Load a policy file or a training checkpoint; checks it fits the task: 46 h -> 12, h steps of
    history (the paper's 3: 138 inputs)."""
    data = read_torch_file(path, "policy")
    if isinstance(data, dict) and "actor_state_dict" in data:
        data = policy_file_from_checkpoint(data, command="(training checkpoint)")
    return actor_from_policy_file(data, path), data


def actor_from_policy_file(data: dict, path: Path) -> ActorNet:
    """The actor of a policy file's contents (``path``: where they came from, for the error lines)."""
    if not isinstance(data, dict) or "actor" not in data:
        raise PolicyLoadError(f"{str(path)!r} is not a gyf policy or rsl-rl checkpoint")
    if recorded_task(data).get("actor_sees_physics"):
        raise PolicyLoadError(
            f"policy {str(path)!r} reads the drawn physics (--task.actor-sees-physics): a teacher for "
            "gyf train distill, not a policy a robot can run"
        )
    steps, rest = divmod(data["obs_dim"], OBS_DIM)
    if rest or not HISTORY <= steps <= MAX_HISTORY or data["num_actions"] != NUM_ACTIONS:
        raise PolicyLoadError(
            f"policy {str(path)!r} does not match the task: it maps {data['obs_dim']} -> {data['num_actions']}, "
            f"the task needs {OBS_DIM} x h -> {NUM_ACTIONS} with h from {HISTORY} to {MAX_HISTORY} steps"
        )
    net = ActorNet(data["obs_dim"], data["hidden_dims"], data["num_actions"])
    try:
        net.load_state_dict(data["actor"], strict=True)
    except RuntimeError as e:
        raise PolicyLoadError(f"policy {str(path)!r} does not match its network: {str(e).splitlines()[0]}") from None
    net.eval()
    return net


def policy_action_space(info: dict) -> str:
    """The action space a policy was trained in (``tasks/actions.py``); older files are ``half_range``."""
    return recorded_task(info).get("action_space", "half_range")


class PolicyController:
    """A trained actor driving PD targets; deterministic (the Gaussian's mean).

    Its actions become joint targets in the action space the file records."""

    def __init__(self, name: str, num_envs: int, path: Path):
        self.name = name
        self.n = num_envs
        self.net, self.info = load_actor(path)
        self.history_steps = self.info["obs_dim"] // OBS_DIM
        self.to_joint_targets = joint_target_map(policy_action_space(self.info))
        self._ones = np.ones(num_envs)

    def reset(self, ids: np.ndarray) -> None:
        pass

    def act(self, obs_history: np.ndarray) -> PDCommand:
        x = history_tail(obs_history, self.info["obs_dim"])
        with torch.inference_mode():
            u = self.net(torch.from_numpy(x.astype(np.float32))).numpy()
        return PDCommand(q_target=self.to_joint_targets(u.astype(np.float64)), kp_scale=self._ones)
