"""ONNX export of a learned controller: observation history (n, 46 h) -> joint targets (n, 12) in rad.

The exported graph includes the observation normalizer and the mapping of the
action onto joint targets, so a deployment needs nothing but the observation
history (138 values for the paper's 3 steps). ``export_onnx`` checks onnxruntime against torch.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from gyf.controllers.policy import load_actor, policy_action_space
from gyf.robot import go1_constants as c
from gyf.tasks.actions import ACTION_DEFAULT_RAD, ACTION_SCALE_RAD, Q_AVG_RAD


class JointTargetPolicy(nn.Module):
    """ActorNet followed by its action space's map, q* = clip(default + scale * u, lower, upper).

    ``half_range``: default q_reg, scale half the joint range, clipped to the joint range;
    ``offset``: default q_avg, scale 1, clipped to the wider PD target range (tasks/actions.py).
    """

    def __init__(self, actor: nn.Module, action_space: str = "half_range"):
        super().__init__()
        self.actor = actor
        if action_space == "half_range":
            default, scale, lower, upper = ACTION_DEFAULT_RAD, ACTION_SCALE_RAD, c.JOINT_LOWER_RAD, c.JOINT_UPPER_RAD
        elif action_space == "offset":
            default, scale, lower, upper = Q_AVG_RAD, np.ones(12), c.TARGET_LOWER_RAD, c.TARGET_UPPER_RAD
        else:
            raise ValueError(f"unknown action space {action_space!r}")
        self.register_buffer("default", torch.tensor(default, dtype=torch.float32))
        self.register_buffer("scale", torch.tensor(scale, dtype=torch.float32))
        self.register_buffer("lower", torch.tensor(lower, dtype=torch.float32))
        self.register_buffer("upper", torch.tensor(upper, dtype=torch.float32))

    def forward(self, obs_history: torch.Tensor) -> torch.Tensor:
        q = self.default + self.scale * self.actor(obs_history)
        return torch.minimum(torch.maximum(q, self.lower), self.upper)


@dataclass(frozen=True)
class ExportReport:
    path: Path
    max_abs_diff_rad: float
    samples: int


def to_onnx(model: nn.Module, dummy: torch.Tensor, out: Path, input_name: str, output_names: list[str]) -> None:
    """``model`` as an ONNX file at ``out`` (opset 18, any batch size): one input, the named outputs."""
    # torch.export's exporter warns about its own internals (pytree API, torchvision ops).
    logging.getLogger("torch.onnx").setLevel(logging.ERROR)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        torch.onnx.export(
            model,
            (dummy,),
            str(out),
            input_names=[input_name],
            output_names=output_names,
            dynamic_shapes=({0: torch.export.Dim("batch", min=1)},),
            opset_version=18,
            dynamo=True,
            verbose=False,
        )


def export_onnx(policy_path: Path, out: Path, samples: int = 256, seed: int = 0) -> ExportReport:
    import onnxruntime as ort

    actor, info = load_actor(policy_path)
    model = JointTargetPolicy(actor, policy_action_space(info)).eval()
    width = info["obs_dim"]
    dummy = torch.zeros(1, width)
    out.parent.mkdir(parents=True, exist_ok=True)
    to_onnx(model, dummy, out, "obs_history", ["joint_targets_rad"])
    # Sample observations around the normalizer's statistics: the inputs the policy sees.
    rng = np.random.default_rng(seed)
    mean = actor.obs_mean.numpy()
    std = actor.obs_std.numpy()
    obs = (mean + std * rng.normal(size=(samples, width))).astype(np.float32)
    with torch.inference_mode():
        expected = model(torch.from_numpy(obs)).numpy()
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    got = session.run(["joint_targets_rad"], {"obs_history": obs})[0]
    return ExportReport(out, float(np.abs(got - expected).max()), samples)
