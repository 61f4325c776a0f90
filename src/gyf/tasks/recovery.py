"""The recovery controller's RL task: from the reversed mode turn over into the regular mode.

Set up after the recovery controllers the paper cites (Lee et al. 2019; Margolis
et al. 2022): starts near the reversed mode, the target always the regular
mode's nominal state, a bonus once settled there, and the transition
controller's safety and smoothness terms at lower weight (the robot turns over
from rest, so impacts are small to begin with).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from gyf.tasks.fall_env import EnvCfg
from gyf.tasks.modes import REGULAR, Mode
from gyf.tasks.rl_task import RLTask, TaskCfg, training_env


@dataclass(frozen=True)
class RecoveryRewardScales:
    """Weight of each reward term (per second: the step reward is sum_i w_i term_i dt)."""

    # The angle, not ||g - g_m||: on its back the distance is flat (2 - roll²/4), the angle
    # falls linearly with the roll. The joint and height terms are light because turning
    # over means first leaving the reversed pose and height.
    transition_gravity_angle: float = -1.0
    transition_joint_distance: float = -0.2
    transition_height_distance: float = -1.0
    safety_contact_force_z: float = -3.0e-3
    safety_net_force_z: float = -1.5e-3
    safety_yank_z: float = -1.5e-5
    smooth_torque: float = -2.0e-4
    smooth_action_rate: float = -0.02
    stable_mode_bonus: float = 1.0


@dataclass(frozen=True)
class RecoveryTaskCfg(TaskCfg):
    env: EnvCfg = field(default_factory=lambda: training_env(2048))
    episode_s: float = 4.0
    scenario: str = "train_recovery"
    rewards: RecoveryRewardScales = field(default_factory=RecoveryRewardScales)


class RecoveryTask(RLTask):
    targets = (REGULAR,)
    goal_modes = (Mode.REGULAR,)

    def __init__(self, cfg: RecoveryTaskCfg, seed: int):
        super().__init__(cfg, cfg.rewards, seed)
