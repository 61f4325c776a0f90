"""Where policy files live and how they are read: the one place that opens a torch file.

Shipped policies live in ``gyf/policies/<name>.pt`` (with the config and command that made them);
any other file is given by path.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import torch

from gyf.errors import PolicyLoadError


def shipped_policy_path(name: str) -> Path:
    return Path(str(resources.files("gyf") / "policies" / f"{name}.pt"))


def read_torch_file(path: Path, kind: str):
    """The object saved in a torch file; a missing or unreadable one is one ``PolicyLoadError`` line."""
    if not path.is_file():
        raise PolicyLoadError(f"{kind} file {str(path)!r} not found")
    try:
        return torch.load(path, weights_only=False, map_location="cpu")
    except Exception as e:  # noqa: BLE001 - any unreadable file is reported the same way
        raise PolicyLoadError(f"cannot read {kind} file {str(path)!r}: {e}") from None


def recorded_task(data: dict) -> dict:
    """The task config a policy file or checkpoint records (``train_cfg.task``); {} where it records none."""
    return data.get("train_cfg", {}).get("task", {})
