"""The working policy's RL task: rise from the regular mode onto the hind feet and balance.

The paper's working policy (after Smith et al. 2023) stands the Go1 on its hind
legs; it is also the paper's Standing baseline. Starts are mostly near the
regular mode (the rise) and partly already upright (the balance), with noise,
domain randomization and the action delay on, as for the transition controller.
Positive terms reward a nose-up trunk at the standing height; an episode fails
(ends, not bootstrapped) once the robot has fallen; light costs keep the front feet
up and discourage (but allow) the steps and hops with which a robot on two point
feet keeps its pitch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from gyf.errors import ConfigError
from gyf.sim.arrays import zeros_like_ns
from gyf.sim.batch_sim import CONTROL_DT_S
from gyf.tasks.fall_env import EnvCfg
from gyf.tasks.modes import STANDING, STANDING_STRAIGHT, Mode, ModeThresholds
from gyf.tasks.observations import projected_gravity
from gyf.tasks.rl_task import RLTask, TaskCfg, training_env

# An episode fails (ends without bootstrapping) once the trunk is this low or the nose points
# down, and, once the robot has been upright (forward axis above UPRIGHT_FORWARD_Z), as soon as
# it tips back below TIPPED_FORWARD_Z: dropping back onto four feet then costs the rest of the
# episode, which makes balancing worth learning.
FALLEN_HEIGHT_M = 0.16
NOSE_DOWN_FORWARD_Z = -0.25
UPRIGHT_FORWARD_Z = 0.9
TIPPED_FORWARD_Z = 0.5
STANCES = {"crouch": STANDING, "straight": STANDING_STRAIGHT}


@dataclass(frozen=True)
class StandingRewardScales:
    """Weight of each reward term (per second: the step reward is sum_i w_i term_i dt).

    Mostly positive, as MuJoCo Playground's Go1 footstand: with falls ending the episode,
    every second upright is worth having. Negative-only distances made the earlier runs
    settle for lying calmly in the regular mode.
    """

    standing_orientation: float = 2.0
    standing_height: float = 1.0
    standing_height_wide: float = 0.0  # off by default: the wider pull, to A/B against standing_height
    code_standing_height: float = 0.0  # off by default: the official code's unfading height pull
    stable_mode_bonus: float = 1.0
    stable_mode_streak: float = 0.0  # off by default: A/B run S24k
    transition_joint_distance: float = -0.05
    # On two point feet the pitch can only be balanced by stepping and hopping: keep those cheap.
    balance_angular_velocity: float = -0.005
    balance_front_feet_contact: float = -0.1
    balance_hind_feet_air: float = -0.05
    balance_hind_feet_unloaded: float = 0.0  # off by default: the same count over every substep
    balance_com_speed: float = 0.0  # off by default: A/B run S24v
    balance_capture_point: float = 0.0  # off by default: A/B run S18c
    smooth_torque: float = -1.0e-4
    smooth_action_rate: float = -0.01
    # Off in the shipped policy, which kneels on its calves (docs/results.md): the stance's own cost.
    safety_ground_contact: float = 0.0
    # Off by default: A/B run S41a. A stance that catches itself on a front foot jolts the trunk
    # past the planner's 3 g fall rule.
    safety_base_acc: float = 0.0


@dataclass(frozen=True)
class StandingTaskCfg(TaskCfg):
    env: EnvCfg = field(default_factory=lambda: training_env(2048))
    episode_s: float = 5.0
    scenario: str = "train_standing"
    rewards: StandingRewardScales = field(default_factory=StandingRewardScales)
    stance: Literal["crouch", "straight"] = "crouch"
    """The standing pose the rewards pull towards: ``modes.STANDING`` (the shipped policy's) or
    ``modes.STANDING_STRAIGHT`` (straighter hind knees, which need targets past the joint range)."""
    kneel_limit_n: float = math.inf
    """Nose up (as the evaluation counts standing), a step whose mean non-foot ground contact passes this ends the episode as a fall:
    leaning on the shins (a heel) then costs the rest of the episode (the official code ends its
    standing episodes on trunk and rear-hip contact)."""

    jolt_limit_m_s2: float = math.inf
    """Once the robot has been upright, a step whose trunk |a| passes this at some substep ends the
    episode as a fall: a stance that catches itself on a front foot jolts the trunk, and the
    Guardian's planner reads a jolt past its fall rule (30 m/s², ``planner_rules.FALL_ACC_M_S2``) as a
    fall."""

    stance_lapse_limit_s: float = math.inf
    """From ``stance_lapse_from_s`` into an episode on, the episode ends as a fall once the robot has
    been out of the standing mode for longer than this: a stance that keeps stepping out of the mode
    (as the evaluation counts it at one step) costs the rest of the episode. 0.02: two control steps
    out in a row."""
    stance_lapse_from_s: float = 2.0
    """When the lapse limit starts to apply, counted from the episode's start, whether or not the robot
    has stood by then: gated on having stood, the limit taught a policy never to enter the mode (S36l)."""

    def __post_init__(self):
        if not self.kneel_limit_n > 0:
            raise ConfigError(StandingTaskCfg, "kneel_limit_n", f"must be positive (N), got {self.kneel_limit_n}")
        if not self.jolt_limit_m_s2 > 0:
            raise ConfigError(
                StandingTaskCfg, "jolt_limit_m_s2", f"must be positive (m/s²), got {self.jolt_limit_m_s2}"
            )
        for name in ("stance_lapse_limit_s", "stance_lapse_from_s"):
            if not getattr(self, name) >= 0:
                raise ConfigError(StandingTaskCfg, name, f"must be non-negative (s), got {getattr(self, name)}")


class StandingTask(RLTask):
    goal_modes = (Mode.STANDING,)

    def __init__(self, cfg: StandingTaskCfg, seed: int):
        self.targets = (STANCES[cfg.stance],)
        super().__init__(cfg, cfg.rewards, seed)
        self._was_upright = zeros_like_ns(self.n, self.ref, self.xp.bool)
        # Time since the episode began: episode_step is no such clock, the first episodes start staggered.
        self._age_s = zeros_like_ns(self.n, self.ref)
        self._lapse_s = zeros_like_ns(self.n, self.ref)  # time out of the standing mode since it was last in it

    def _begin(self, ids: np.ndarray) -> None:
        super()._begin(ids)
        self._was_upright[ids] = False
        self._age_s[ids] = 0.0
        self._lapse_s[ids] = 0.0

    def terminated(self) -> np.ndarray:
        """Fallen (trunk low, nose down), kneeling while nose up, tipped back or jolted after having been
        upright, or out of the standing mode too long once the lapse limit applies, (n,) bool."""
        s = self.env.sim
        lapsed = self.stance_lapsed(self._goal_streak_s > 0)  # this step's streak, counted before
        forward_z = -projected_gravity(s.qpos[:, 3:7])[:, 0]
        self._was_upright |= forward_z > UPRIGHT_FORWARD_Z
        fallen = (s.qpos[:, 2] < FALLEN_HEIGHT_M) | (forward_z < NOSE_DOWN_FORWARD_Z)
        # Armed as the evaluation counts a robot standing (nose up past gx_nose_up), not only once it
        # has passed UPRIGHT_FORWARD_Z: a robot leaning forward between the two could kneel unpunished.
        kneeling = (self.step_ground_contact_n > self.cfg.kneel_limit_n) & (forward_z > ModeThresholds().gx_nose_up)
        jolted = self.step_peak_base_acc > self.cfg.jolt_limit_m_s2
        tipped = forward_z < TIPPED_FORWARD_Z
        return fallen | kneeling | lapsed | (self._was_upright & (tipped | jolted))

    def stance_lapsed(self, in_mode: np.ndarray) -> np.ndarray:
        """One control step of the lapse clock: (n,) bool, in the standing mode this step -> (n,) bool,
        out of it longer than ``stance_lapse_limit_s`` with the episode past ``stance_lapse_from_s``."""
        self._age_s = self._age_s + CONTROL_DT_S
        self._lapse_s = self.xp.where(in_mode, 0.0, self._lapse_s + CONTROL_DT_S)
        applies = self._age_s > self.cfg.stance_lapse_from_s + 1e-9
        return applies & (self._lapse_s > self.cfg.stance_lapse_limit_s + 1e-9)
