"""The working policy's RL task: rise from the regular mode onto the hind feet and balance.

The paper's working policy (after Smith et al. 2023) stands the Go1 on its hind
legs; it is also the paper's Standing baseline. Starts are mostly near the
regular mode (the rise) and partly already upright (the balance), with noise,
domain randomization and the action delay on, as for the transition controller.
The distance terms pull towards the standing nominal state; light balance terms
keep the front feet up and discourage (but allow) the steps and hops with which a
robot on two point feet keeps its pitch.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from gyf.tasks.modes import STANDING, Mode
from gyf.tasks.rl_task import RLTask, TaskCfg


@dataclass(frozen=True)
class StandingRewardScales:
    """Weight of each reward term (per second: the step reward is sum_i w_i term_i dt)."""

    transition_joint_distance: float = -0.1
    transition_height_distance: float = -4.0
    transition_gravity_distance: float = -2.0
    # On two point feet the pitch can only be balanced by stepping and hopping: keep those
    # cheap (a first run with -1.0 per hind foot in the air and -0.02 on the body rate learned
    # to lie down instead). The classifier still wants both feet down and the body settled.
    balance_angular_velocity: float = -0.005
    balance_front_feet_contact: float = -0.3
    balance_hind_feet_air: float = -0.1
    safety_contact_force_z: float = -2.0e-3
    smooth_torque: float = -2.0e-4
    smooth_action_rate: float = -0.02
    stable_mode_bonus: float = 2.0


@dataclass(frozen=True)
class StandingTaskCfg(TaskCfg):
    num_envs: int = 2048
    episode_s: float = 5.0
    scenario: str = "train_standing"
    rewards: StandingRewardScales = field(default_factory=StandingRewardScales)


class StandingTask(RLTask):
    targets = (STANDING,)
    goal_modes = (Mode.STANDING,)

    def __init__(self, cfg: StandingTaskCfg, seed: int):
        super().__init__(cfg, cfg.rewards, seed)
