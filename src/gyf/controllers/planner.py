"""The high-level planner network (paper, "High-level Planner").

[sigma_k, h_est_k] = pi_planner(o_{k-2}, o_{k-1}, o_k, cmd_k, h_est_{k-1}, sigma_{k-1}): an ELU
MLP [512, 256, 128] over the 138-dim observation history, cmd one-hot (3), the previous
height estimate (1) and the previous skill one-hot (3), 145 inputs in all; out come 3 skill
logits (softmax = the paper's probability q_k) and the CoM height estimate (m).

The continuous inputs are normalized with the training data's mean and std, the height
output is the training heights' mean plus std times the raw output; both live in buffers,
so a saved state dict is the whole model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from gyf.controllers.planner_rules import NUM_SKILLS
from gyf.errors import PolicyLoadError
from gyf.policy_store import read_torch_file
from gyf.tasks.observations import OBS_HISTORY_DIM, history_tail

PLANNER_INPUT_DIM = OBS_HISTORY_DIM + NUM_SKILLS + 1 + NUM_SKILLS  # 145
CMD = slice(OBS_HISTORY_DIM, OBS_HISTORY_DIM + NUM_SKILLS)
PREV_HEIGHT = OBS_HISTORY_DIM + NUM_SKILLS
PREV_SIGMA = slice(PREV_HEIGHT + 1, PLANNER_INPUT_DIM)
# Inputs that get normalized: the observation history and the previous height; the one-hots stay 0/1.
CONTINUOUS = np.r_[np.arange(OBS_HISTORY_DIM), PREV_HEIGHT]
MIN_STD = 1e-2  # a (nearly) constant input is centred, not blown up


def planner_input(
    obs_history: np.ndarray, cmd: np.ndarray, prev_height_m: np.ndarray, prev_sigma: np.ndarray
) -> np.ndarray:
    """(n, 145) float32 from obs_history (n, 46 h >= 138; the newest 3 steps are read), cmd (n,) int, prev_height_m (n,), prev_sigma (n,) int."""
    n = obs_history.shape[0]
    x = np.zeros((n, PLANNER_INPUT_DIM), dtype=np.float32)
    x[:, :OBS_HISTORY_DIM] = history_tail(obs_history, OBS_HISTORY_DIM)
    rows = np.arange(n)
    x[rows, CMD.start + cmd] = 1.0
    x[:, PREV_HEIGHT] = prev_height_m
    x[rows, PREV_SIGMA.start + prev_sigma] = 1.0
    return x


class PlannerNet(nn.Module):
    """x (n, 145) -> skill logits (n, 3), CoM height estimate (n,) m."""

    def __init__(self, hidden_dims: tuple[int, ...] = (512, 256, 128)):
        super().__init__()
        self.hidden_dims = tuple(hidden_dims)
        self.register_buffer("input_mean", torch.zeros(PLANNER_INPUT_DIM))
        self.register_buffer("input_std", torch.ones(PLANNER_INPUT_DIM))
        self.register_buffer("height_mean_m", torch.zeros(()))
        self.register_buffer("height_std_m", torch.ones(()))
        layers: list[nn.Module] = []
        dims = [PLANNER_INPUT_DIM, *hidden_dims]
        for a, b in zip(dims[:-1], dims[1:]):
            layers += [nn.Linear(a, b), nn.ELU()]
        layers.append(nn.Linear(dims[-1], NUM_SKILLS + 1))
        self.mlp = nn.Sequential(*layers)

    def fit_normalization(self, x: torch.Tensor, height_m: torch.Tensor) -> None:
        """Input and height statistics from training data x (N, 145), height_m (N,)."""
        mean = torch.zeros(PLANNER_INPUT_DIM)
        std = torch.ones(PLANNER_INPUT_DIM)
        cont = torch.from_numpy(CONTINUOUS)
        mean[cont] = x[:, cont].mean(dim=0)
        std[cont] = x[:, cont].std(dim=0).clamp_min(MIN_STD)
        self.input_mean.copy_(mean)
        self.input_std.copy_(std)
        self.height_mean_m.copy_(height_m.mean())
        self.height_std_m.copy_(height_m.std().clamp_min(MIN_STD))

    def forward_normalized(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Logits (n, 3) and the height in units of the training std around its mean (n,)."""
        out = self.mlp((x - self.input_mean) / self.input_std)
        return out[:, :NUM_SKILLS], out[:, NUM_SKILLS]

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits, h = self.forward_normalized(x)
        return logits, self.height_mean_m + self.height_std_m * h

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """numpy in and out: x (n, 145) -> logits (n, 3), height (n,) m."""
        with torch.inference_mode():
            logits, h = self(torch.from_numpy(np.asarray(x, dtype=np.float32)))
        return logits.numpy(), h.numpy().astype(np.float64)


def planner_record(net: PlannerNet, **info) -> dict:
    """The file format of a trained planner: weights, architecture and whatever describes the run."""
    return {
        "state_dict": net.state_dict(),
        "hidden_dims": list(net.hidden_dims),
        "input_dim": PLANNER_INPUT_DIM,
        **info,
    }


def load_planner(path: Path) -> tuple[PlannerNet, dict]:
    """A planner file written by ``gyf train planner``; checks it fits the 145 -> 3 + 1 task."""
    data = read_torch_file(path, "planner")
    if not isinstance(data, dict) or "state_dict" not in data or "hidden_dims" not in data:
        raise PolicyLoadError(f"{str(path)!r} is not a gyf planner file")
    if data.get("input_dim") != PLANNER_INPUT_DIM:
        raise PolicyLoadError(
            f"planner {str(path)!r} takes {data.get('input_dim')} inputs, the task has {PLANNER_INPUT_DIM}"
        )
    net = PlannerNet(tuple(data["hidden_dims"]))
    try:
        net.load_state_dict(data["state_dict"], strict=True)
    except RuntimeError as e:
        raise PolicyLoadError(f"planner {str(path)!r} does not match its network: {str(e).splitlines()[0]}") from None
    net.eval()
    return net, data
