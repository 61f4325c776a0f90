"""Every RL task in one registry: adding a task is one entry here.

The trainer builds a task and its training config from its entry, the CLI lists the names
(``gyf train NAME``), the controller registry knows each shipped policy by name, and the report
says how a missing policy file is made.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from gyf.tasks.recovery import RecoveryTask, RecoveryTaskCfg
from gyf.tasks.rl_task import RLTask, TaskCfg
from gyf.tasks.standing import StandingTask, StandingTaskCfg
from gyf.tasks.transition import TransitionTask, TransitionTaskCfg
from gyf.tasks.transition_code import CodeTransitionTask, CodeTransitionTaskCfg


def _ship(name: str) -> str:
    return f"gyf train {name}, then gyf ship --controller {name} --checkpoint runs/train/{name}/model_latest.pt"


@dataclass(frozen=True)
class TaskSpec:
    """One task: its class and config, the policy files it ships (name -> how each is made) and its PPO defaults."""

    task: type[RLTask]
    cfg: type[TaskCfg]
    shipped: dict[str, str] = field(default_factory=dict)
    init_std: float = 0.2
    """Initial action std, in the task's action units."""
    gamma: float = 0.97
    max_iterations: int = 1000


TASKS: dict[str, TaskSpec] = {
    "transition": TaskSpec(TransitionTask, TransitionTaskCfg),
    # The official code's recipe (docs/training.md, "The official recipe"): its PPO differs from ours
    # where the code's does, gamma 0.99 and an initial action std of 1 rad (facts sheet 7);
    # 2035 iterations are 200 M samples at 4096 envs x 24 steps (the official run: 3.7e8).
    "transition_code": TaskSpec(
        CodeTransitionTask,
        CodeTransitionTaskCfg,
        shipped={
            "transition": (
                "gyf train transition_code (2035 iterations), then 240 iterations on --task.scenario train_code_drops "
                "and 180 more with --task.rewards.stable-mode-bonus 2.0 (docs/training.md, 'The shipped policy'), "
                "then gyf ship --controller transition"
            ),
            # The ablation's "GYF w/o transition": the same runs on starts without ball strikes.
            "transition_noball": (
                "the same runs on --task.scenario train_code_noball, then train_code_drops_noball (docs/training.md, "
                "'The ablation's transition controller'), then gyf ship --controller transition_noball"
            ),
        },
        init_std=1.0,
        gamma=0.99,
        max_iterations=2035,
    ),
    # Balancing on two feet does not survive the transition task's exploration noise (0.2 = 0.52 rad
    # at the thighs): with it every standing start fell within a second.
    "standing": TaskSpec(StandingTask, StandingTaskCfg, shipped={"standing": _ship("standing")}, init_std=0.07),
    "recovery": TaskSpec(RecoveryTask, RecoveryTaskCfg, shipped={"recovery": _ship("recovery")}, max_iterations=500),
}
# Shipped policy name -> how it is made, over every task.
SHIPPED_POLICIES: dict[str, str] = {p: how for spec in TASKS.values() for p, how in spec.shipped.items()}


def task_for(cfg: TaskCfg) -> type[RLTask]:
    """The task class whose config ``cfg`` is."""
    for spec in TASKS.values():
        if type(cfg) is spec.cfg:
            return spec.task
    raise TypeError(f"no task for config {type(cfg).__name__}")
