"""Controllers by name, as the CLI knows them."""

from __future__ import annotations

from typing import Callable

from gyf.controllers.base import Controller
from gyf.controllers.builtin import DampingController, HoldController
from gyf.tasks.modes import Mode

CONTROLLERS: dict[str, Callable[[int], Controller]] = {
    "damping": DampingController,
    "hold": lambda n: HoldController(n, Mode.STANDING),
    "hold-regular": lambda n: HoldController(n, Mode.REGULAR),
    "hold-reversed": lambda n: HoldController(n, Mode.REVERSED),
}


def make_controller(name: str, num_envs: int) -> Controller:
    if name not in CONTROLLERS:
        raise KeyError(f"unknown controller {name!r} (choose from {', '.join(CONTROLLERS)})")
    return CONTROLLERS[name](num_envs)
