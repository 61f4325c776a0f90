"""The transition controller's RL task (paper, "Transition Controller").

From the training mix of starts (in the air; near the regular or reversed mode
and struck by the 10 kg ball) the policy drives the robot into the regular or
the reversed mode — the target chosen each step from which way up the trunk is —
while keeping vertical impacts, effort and action rate small.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gyf.tasks.modes import REGULAR, REVERSED, Mode
from gyf.tasks.observations import projected_gravity
from gyf.tasks.rl_task import RLTask, TaskCfg


@dataclass(frozen=True)
class TransitionRewardScales:
    """Weight of each reward term (per second: the step reward is sum_i w_i term_i dt)."""

    transition_joint_distance: float = -0.5
    transition_height_distance: float = -4.0
    transition_gravity_distance: float = -2.0
    safety_contact_force_z: float = -6.0e-3
    safety_net_force_z: float = -3.0e-3
    safety_yank_z: float = -3.0e-5
    # The evaluation's own trunk peaks; off in the first run, on in the safety fine-tune
    # (docs/training.md, "The shipped policy").
    safety_base_acc: float = 0.0
    safety_base_jerk: float = 0.0
    # Light smoothness costs: heavier ones made the policy shrink its exploration noise
    # (the noise itself pays them) before it had found the stable modes.
    smooth_torque: float = -2.0e-4
    smooth_action_rate: float = -0.02
    stable_mode_bonus: float = 1.0


@dataclass(frozen=True)
class TransitionTaskCfg(TaskCfg):
    scenario: str = "train"  # "train_noball" for the ablation
    rewards: TransitionRewardScales = field(default_factory=TransitionRewardScales)


class TransitionTask(RLTask):
    targets = (REGULAR, REVERSED)
    goal_modes = (Mode.REGULAR, Mode.REVERSED)

    def __init__(self, cfg: TransitionTaskCfg, seed: int):
        super().__init__(cfg, cfg.rewards, seed)

    def target_index(self) -> np.ndarray:
        """0 (regular) where the belly faces down, 1 (reversed) where the back does, (n,)."""
        g = projected_gravity(self.env.sim.qpos[:, 3:7])
        return self.xp.astype(g[:, 2] > 0.0, self.xp.int64)
