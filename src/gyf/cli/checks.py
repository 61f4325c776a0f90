"""Input checks shared by the commands: each failure is one ``UserError`` line naming the flag."""

from __future__ import annotations

import math
from pathlib import Path

from gyf.errors import UserError


def check_impratio(impratio: float, flag: str) -> None:
    if not (math.isfinite(impratio) and impratio > 0):
        raise UserError(f"{flag} must be a positive number, got {impratio}")


def check_delay(delay_s: float) -> None:
    from gyf.robot.go1_model import PHYSICS_DT_S

    steps = delay_s / PHYSICS_DT_S
    if delay_s < 0 or abs(steps - round(steps)) > 1e-9:
        raise UserError(f"action delay must be a non-negative multiple of the 5 ms physics step, got {delay_s} s")


def check_names(controller: str, scenario: str) -> None:
    from gyf.controllers.registry import CONTROLLERS
    from gyf.tasks.scenarios import SCENARIOS

    if controller not in CONTROLLERS:
        raise UserError(f"unknown controller {controller!r} (choose from {', '.join(CONTROLLERS)})")
    if scenario not in SCENARIOS:
        raise UserError(f"unknown scenario {scenario!r} (choose from {', '.join(SCENARIOS)})")


def check_checkpoint(controller: str, checkpoint: Path | None) -> None:
    from gyf.controllers.registry import LEARNED

    if checkpoint is not None and controller not in LEARNED:
        raise UserError(f"controller {controller!r} is not learned and takes no --checkpoint")


def check_writable_dir(path: Path) -> None:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".gyf_write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise UserError(f"cannot write to {str(path)!r}: {e.strerror or e}") from None


def learned(name: str) -> None:
    from gyf.controllers.registry import LEARNED

    if name not in LEARNED:
        raise UserError(f"{name!r} is not a learned controller (choose from {', '.join(LEARNED)})")
