"""The Guardian: the paper's hierarchy, a planner scheduling three low-level controllers.

Every 50 Hz step the planner sees the observation history, the command, its own previous
height estimate and its own previous choice, and the controller it ranks highest (argmax)
drives the robot: any working policy (skill 0), the transition controller (1) or the
recovery controller (2).

The command follows the data-collection rule (``gyf.controllers.planner_rules.update_cmd``): 0 while
working; 1 once the planner chose the transition controller and its own height estimate
is below ``LOW_HEIGHT_M``; 2 once, after that, the observation shows the reversed mode for
``SETTLE_STEPS`` steps (``reversed_in_obs``: the planner is never trained to pick recovery
with cmd < 2, so its own choice cannot be what raises cmd to 2). ``reset(ids)`` returns
those environments to cmd 0 and the working policy: the command to resume work after a fall.

The Guardian decides from a rollout's first step: the evaluation puts no working-policy
stand-in in front of it (``controllers/handover.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from gyf.controllers.base import Controller
from gyf.controllers.planner import planner_input
from gyf.controllers.planner_rules import INITIAL_HEIGHT_M, SETTLE_STEPS, Skill, reversed_in_obs, update_cmd
from gyf.sim.command import PDCommand, mix_commands
from gyf.tasks.observations import HISTORY

# A planner maps inputs (n, 145) to skill logits (n, 3) and a CoM height estimate (n,) m.
PlannerFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
# A fresh environment has no previous estimate: the planner's own, iterated from
# INITIAL_HEIGHT_M on the first observation, so a robot that starts upright is not told 0.3 m.
FRESH_HEIGHT_PASSES = 2


def dispatch(choice: np.ndarray, controllers: Sequence[Controller], obs_history: np.ndarray) -> PDCommand:
    """Per environment the command of ``controllers[choice]``, choice (n,) int; unused ones do not run."""
    out: PDCommand | None = None
    for i, ctrl in enumerate(controllers):
        use = choice == i
        if not use.any():
            continue
        cmd = ctrl.act(obs_history)
        out = cmd if out is None else mix_commands(use, cmd, out)
    if out is None:
        raise ValueError("empty batch")
    return out


class Guardian:
    """Planner + (working, transition, recovery) behind the Controller interface.

    After each ``act``: last_choice (n,) int the skill that drove, cmd (n,) int the command
    the planner saw, height_est_m (n,) its CoM height estimate. ``fall_over()`` is True from
    the first step the planner chooses recovery after it has chosen the transition controller:
    turning over after a fall is not part of the fall.
    """

    def __init__(
        self,
        num_envs: int,
        planner: PlannerFn,
        working: Controller,
        transition: Controller,
        recovery: Controller,
        name: str = "gyf",
    ):
        self.n = num_envs
        self.name = name
        self.planner = planner
        self.controllers = (working, transition, recovery)
        self.history_steps = max(HISTORY, *(c.history_steps for c in self.controllers))  # the planner reads 3
        self.cmd = np.zeros(num_envs, dtype=np.int64)
        self.last_choice = np.zeros(num_envs, dtype=np.int64)
        self.height_est_m = np.full(num_envs, INITIAL_HEIGHT_M)
        self.reversed_steps = np.zeros(num_envs, dtype=np.int64)
        self.fresh = np.ones(num_envs, dtype=bool)
        self.fell = np.zeros(num_envs, dtype=bool)
        self._fall_over = np.zeros(num_envs, dtype=bool)

    def fall_over(self) -> np.ndarray:
        return self._fall_over

    def reset(self, ids: np.ndarray) -> None:
        self.cmd[ids] = 0
        self.last_choice[ids] = Skill.WORKING
        self.height_est_m[ids] = INITIAL_HEIGHT_M
        self.reversed_steps[ids] = 0
        self.fresh[ids] = True
        self.fell[ids] = False
        self._fall_over[ids] = False
        for ctrl in self.controllers:
            ctrl.reset(ids)

    def act(self, obs_history: np.ndarray) -> PDCommand:
        if self.fresh.any():
            for _ in range(FRESH_HEIGHT_PASSES):
                x = planner_input(obs_history, self.cmd, self.height_est_m, self.last_choice)
                self.height_est_m = np.where(self.fresh, self.planner(x)[1], self.height_est_m)
            self.fresh[:] = False
        self.reversed_steps = np.where(reversed_in_obs(obs_history), self.reversed_steps + 1, 0)
        self.cmd = update_cmd(self.cmd, self.last_choice, self.height_est_m, self.reversed_steps >= SETTLE_STEPS)
        logits, height_m = self.planner(planner_input(obs_history, self.cmd, self.height_est_m, self.last_choice))
        self.last_choice = np.argmax(logits, axis=1).astype(np.int64)
        self.height_est_m = np.asarray(height_m, dtype=np.float64)
        self.fell |= self.last_choice == Skill.TRANSITION
        self._fall_over |= self.fell & (self.last_choice == Skill.RECOVERY)
        return dispatch(self.last_choice, self.controllers, obs_history)
