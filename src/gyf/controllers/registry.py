"""Controllers by name, as the CLI knows them."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from gyf.controllers.base import Controller
from gyf.controllers.builtin import DampingController, HoldController
from gyf.controllers.guardian import Guardian
from gyf.controllers.policy import PolicyController, shipped_policy_path
from gyf.planner.model import load_planner
from gyf.tasks.modes import Mode
from gyf.tasks.actions import action_to_joint_targets

BUILTIN: dict[str, Callable[[int], Controller]] = {
    "damping": DampingController,
    "hold": lambda n: HoldController(n, Mode.STANDING),
    "hold-regular": lambda n: HoldController(n, Mode.REGULAR),
    "hold-reversed": lambda n: HoldController(n, Mode.REVERSED),
}
# Learned controllers: name -> how their normalized actions become joint targets.
LEARNED = {"transition": action_to_joint_targets, "standing": action_to_joint_targets, "recovery": action_to_joint_targets}
# The Guardian (planner + transition + recovery) around a working policy: name -> working policy.
GUARDIANS = {"gyf": "standing", "gyf-hold": "hold"}
CONTROLLERS = (*BUILTIN, *LEARNED, *GUARDIANS)


def make_controller(name: str, num_envs: int, checkpoint: Path | None = None) -> Controller:
    """A controller by name; learned ones load ``checkpoint`` or the shipped policy.

    For a Guardian ``checkpoint`` is the planner file (default: the shipped planner); its
    low-level controllers are the shipped policies.
    """
    if name in BUILTIN:
        if checkpoint is not None:
            raise ValueError(f"controller {name!r} takes no checkpoint")
        return BUILTIN[name](num_envs)
    if name in LEARNED:
        return PolicyController(name, num_envs, checkpoint or shipped_policy_path(name), LEARNED[name])
    if name in GUARDIANS:
        planner, _ = load_planner(checkpoint or shipped_policy_path("planner"))
        return Guardian(
            num_envs,
            planner.predict,
            working=make_controller(GUARDIANS[name], num_envs),
            transition=make_controller("transition", num_envs),
            recovery=make_controller("recovery", num_envs),
            name=name,
        )
    raise KeyError(f"unknown controller {name!r} (choose from {', '.join(CONTROLLERS)})")
