"""The official code's transition recipe as a gyf task (sheet, sections 3, 4 and 7).

Starts (``train_code``): half falling in the air near upright and nose up, half crouched
in the regular or reversed mode and struck by the ball at 1 s. Reward: bounded kernels on
orientation, height, pose and foot height towards the mode the trunk faces (the sign of
g_z, with a dead band |g_z| <= 0.6 where the kernels are off), squared vertical penalties
on contact force (every contact), net force and yank over the 13 non-foot bodies, and
light effort, action-rate and joint-limit costs. Actions are the code's: radians about
q_avg, not clipped to the joint range.

Where the code disagrees with the paper's text, this task keeps the text: the 3-step
observation history, the 20 ms action delay, and observation noise and domain
randomization as for every gyf task (docs/training.md, "The official recipe").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gyf.tasks.actions import ActionSpace
from gyf.tasks.modes import CODE_BACK, CODE_FRONT, Mode
from gyf.tasks.observations import projected_gravity
from gyf.tasks.rl_task import RLTask, TaskCfg


@dataclass(frozen=True)
class CodeTransitionRewardScales:
    """The code's weights (``curr_config.py``; per second: the step reward is sum_i w_i term_i dt)."""

    code_orientation: float = 1.0
    code_height: float = 2.0
    code_joint_pose: float = 2.0
    code_foot_height: float = 1.0
    code_collision: float = -5.0e-5
    code_net_force: float = -5.0e-5
    code_yank: float = -1.25e-5
    smooth_torque: float = -1.0e-5
    smooth_action_rate: float = -5.0e-3
    code_joint_limits: float = -10.0
    # Not the code's: ours to A/B against it (the evaluated quantity itself, its mean and its peak;
    # stillness once in a mode, so that the planner's settled test can fire; the classifier's
    # stable mode itself, whose four feet down the shuffling policies miss).
    safety_ground_contact: float = 0.0
    safety_ground_contact_peak: float = 0.0
    mode_at_rest: float = 0.0
    stable_mode_bonus: float = 0.0


@dataclass(frozen=True)
class CodeTransitionTaskCfg(TaskCfg):
    episode_s: float = 5.0  # [CODE] 5 s episodes, ended by the time-out only
    scenario: str = "train_code"
    action_space: ActionSpace = "offset"
    rewards: CodeTransitionRewardScales = field(default_factory=CodeTransitionRewardScales)


class CodeTransitionTask(RLTask):
    targets = (CODE_FRONT, CODE_BACK)
    goal_modes = (Mode.REGULAR, Mode.REVERSED)

    def __init__(self, cfg: CodeTransitionTaskCfg, seed: int):
        super().__init__(cfg, cfg.rewards, seed)

    def target_index(self) -> np.ndarray:
        """0 (regular) where g_z < 0, 1 (reversed) where g_z > 0, (n,); the kernels gate the dead band."""
        g = projected_gravity(self.env.sim.qpos[:, 3:7])
        return self.xp.astype(g[:, 2] > 0.0, self.xp.int64)
