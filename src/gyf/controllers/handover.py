"""The working-policy stand-in: who drives a scenario before its handover.

Before a scenario's handover (the ball's first contact) the working policy drives, and from it
on the controller under test. A guardian runs its own working policy from the first step and
needs no stand-in. Evaluation, ``gyf render`` and the report all decide it here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from gyf.controllers.base import Controller
from gyf.controllers.registry import GUARDIANS, make_controller
from gyf.sim.command import PDCommand, mix_commands


def needs_stand_in(controller: str, handover: str) -> bool:
    """Whether the working policy drives for controller ``controller`` until a ``handover`` scenario's handover."""
    return handover != "start" and controller not in GUARDIANS


class HandoverController:
    """The working policy until ``handed_over()`` (n,) says so per environment, then the controller under test.

    The controller under test acts every step, so that any state it keeps is current at the handover.
    """

    def __init__(self, under_test: Controller, working: Controller, handed_over: Callable[[], np.ndarray]):
        self.name = under_test.name
        self.under_test = under_test
        self.working = working
        self.handed_over = handed_over
        self.history_steps = max(under_test.history_steps, working.history_steps)

    def reset(self, ids: np.ndarray) -> None:
        self.under_test.reset(ids)
        self.working.reset(ids)

    def act(self, obs_history: np.ndarray) -> PDCommand:
        cmd = self.under_test.act(obs_history)
        active = self.handed_over()
        if active.all():
            return cmd
        return mix_commands(active, cmd, self.working.act(obs_history))


def scenario_driver(
    controller: str,
    num_envs: int,
    handover: str,
    handed_over: Callable[[], np.ndarray],
    working: str = "standing",
    checkpoint: Path | None = None,
    policies: Mapping[str, Path] | None = None,
) -> Controller:
    """Controller ``controller`` as a scenario with ``handover`` runs it: behind the ``working`` stand-in
    until ``handed_over()`` where ``needs_stand_in``, else alone (``make_controller`` for the rest)."""
    ctrl = make_controller(controller, num_envs, checkpoint, policies)
    if not needs_stand_in(controller, handover):
        return ctrl
    return HandoverController(ctrl, make_controller(working, num_envs, policies=policies), handed_over)
