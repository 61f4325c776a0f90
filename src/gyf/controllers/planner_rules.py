"""The planner's labelling rules (paper, "Data collection") and the command rule the Guardian mirrors.

Skills (the planner's classes, the paper's sigma index): 0 working policy, 1 transition
controller, 2 recovery controller. The high-level command cmd uses the same numbers.

Per rollout, at every 50 Hz step k:

* the target sigma_hat is the working policy until the trunk's acceleration passes
  ``FALL_ACC_M_S2`` (or, where enabled, no foot has touched the ground for ``airborne_steps``;
  once the trigger is armed, see ``LabelStateMachine``), or the robot is found in the reversed
  mode; from then on the transition controller;
* cmd becomes 1 once the previous step's target was the transition controller and the
  previous CoM height was below ``LOW_HEIGHT_M`` (``update_cmd``);
* cmd becomes 2, and the target the recovery controller, once cmd is 1 and the robot has
  been in the reversed mode for ``SETTLE_STEPS`` steps;
* a rollout that has fallen ends once it has been in the regular mode for ``SETTLE_STEPS``.

``update_cmd`` is shared with the Guardian, which feeds it its own height estimate and
choice and judges the reversed mode from the observation (``reversed_in_obs``), so the
planner sees the same input distribution at run time as in its training data.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from gyf.sim.arrays import vec_norm
from gyf.tasks.modes import Mode, ModeThresholds
from gyf.tasks.observations import ANG_VEL, FOOT_CONTACT, GRAVITY, OBS_DIM


class Skill(IntEnum):
    WORKING = 0
    TRANSITION = 1
    RECOVERY = 2


NUM_SKILLS = 3

# Peak kinematic trunk acceleration |a| (gravity removed, as the metrics' peak base
# acceleration) over a control step's substeps. Chosen from 32 seeded ball strikes (1-5 m/s,
# EnvCfg defaults) on robots in the standing pose, launched after 0.1 s while PD still held
# them upright: every first contact peaked at 34-200 m/s^2 within 3 steps, while before the
# ball |a| stayed below 10 (settling from 1 mm up; free fall reads 9.8). 30 m/s^2 (about 3 g)
# sits between the two. A working policy on its point feet passes it where it catches itself on
# a front foot (``gyf eval --scenario standup`` reports the share of rollouts: ``fall_rule_spike_fraction``).
FALL_ACC_M_S2 = 30.0
# Whole-body CoM height (m). Nominal poses (``Kinematics.robot_com``): standing 0.45, regular
# and reversed 0.30; 0.375 lies midway, so every fall that ends in a flat mode passes it before
# settling there and an upright robot swaying by less than 7 cm does not.
LOW_HEIGHT_M = 0.375
# 0.2 s in a mode counts as settled there: a roll passing through the reversed pose does
# not, and it is short against the seconds a recovery takes.
SETTLE_STEPS = 10
# The Guardian's previous height estimate before its first step: the regular mode's CoM height.
INITIAL_HEIGHT_M = 0.30


def update_cmd(
    cmd: np.ndarray, prev_sigma: np.ndarray, prev_height_m: np.ndarray, reversed_settled: np.ndarray
) -> np.ndarray:
    """The step's command from the previous one, (n,) int each; once raised, cmd never goes back.

    prev_sigma: (n,) the previous step's skill; prev_height_m: (n,) the previous CoM height
    (true in the data, the planner's estimate at run time); reversed_settled: (n,) bool.
    """
    fallen = (cmd == 0) & (prev_sigma == Skill.TRANSITION) & (prev_height_m < LOW_HEIGHT_M)
    cmd = np.where(fallen, 1, cmd)
    return np.where((cmd == 1) & reversed_settled, 2, cmd)


def reversed_in_obs(obs_history: np.ndarray, th: ModeThresholds = ModeThresholds()) -> np.ndarray:
    """(n,) bool: o_k of obs_history (n, 138) looks like the reversed mode.

    ``classify_modes``'s test on what the robot senses: back down (g_z > 0.8), four feet in
    contact, body rate below 1.5 rad/s. The linear speed and height it also checks are not
    observed; ``SETTLE_STEPS`` of agreement stand in for "settled".
    """
    o = obs_history[:, -OBS_DIM:]
    return (
        (o[:, GRAVITY][:, 2] > th.gz_flat)
        & (o[:, FOOT_CONTACT] > 0.5).all(axis=1)
        & (vec_norm(o[:, ANG_VEL]) < th.max_ang_speed_rad_s)
    )


@dataclass
class Labels:
    """One step's planner inputs and targets, (n,) each: cmd, prev_sigma (inputs), sigma (target), done."""

    cmd: np.ndarray
    prev_sigma: np.ndarray
    sigma: np.ndarray
    done: np.ndarray


class LabelStateMachine:
    """The data-collection rules over a batch of rollouts, one step at a time."""

    def __init__(self, num_envs: int, airborne_steps: int = 0):
        """airborne_steps: steps with no foot down that count as a fall once armed (0: never). A robot
        going over an edge is in free fall, |a| ~ 9.8 m/s² under FALL_ACC_M_S2, until the impact."""
        self.n = num_envs
        self.airborne_steps = airborne_steps
        self.cmd = np.zeros(num_envs, dtype=np.int64)
        self.sigma = np.zeros(num_envs, dtype=np.int64)  # the last step's target
        self.fallen = np.zeros(num_envs, dtype=bool)
        self.reversed_steps = np.zeros(num_envs, dtype=np.int64)
        self.regular_steps = np.zeros(num_envs, dtype=np.int64)
        self.air_steps = np.zeros(num_envs, dtype=np.int64)

    def reset(self, ids: np.ndarray, falling: bool = False) -> None:
        """New rollouts in ``ids``: cmd 0, the working policy as the previous choice (as a fresh
        Guardian has it), and (``falling``: a start in the air) the transition controller as target."""
        self.cmd[ids] = 0
        self.sigma[ids] = Skill.WORKING
        self.fallen[ids] = falling
        self.reversed_steps[ids] = 0
        self.regular_steps[ids] = 0
        self.air_steps[ids] = 0

    def step(
        self,
        peak_acc_m_s2: np.ndarray,
        prev_height_m: np.ndarray,
        mode: np.ndarray,
        armed: np.ndarray,
        airborne: np.ndarray,
    ) -> Labels:
        """Labels of step k, all (n,).

        peak_acc_m_s2: peak |a| of the trunk during the step that led to state k;
        prev_height_m: true CoM height at step k - 1; mode: ``FallEnv.modes()`` at step k;
        armed: bool, where an acceleration spike or a flight counts as a fall (not during the rise);
        airborne: bool, no foot in contact at step k.
        """
        prev_sigma = self.sigma.copy()
        self.reversed_steps = np.where(mode == Mode.REVERSED, self.reversed_steps + 1, 0)
        self.regular_steps = np.where(mode == Mode.REGULAR, self.regular_steps + 1, 0)
        self.cmd = update_cmd(self.cmd, prev_sigma, prev_height_m, self.reversed_steps >= SETTLE_STEPS)
        self.air_steps = np.where(airborne, self.air_steps + 1, 0)
        spike = peak_acc_m_s2 > FALL_ACC_M_S2
        # The working policy never drives a robot on its back, whatever the acceleration said.
        flight = (self.air_steps >= self.airborne_steps) if self.airborne_steps > 0 else False
        self.fallen |= (armed & (spike | flight)) | (mode == Mode.REVERSED)
        self.sigma = np.where(
            self.cmd == 2, Skill.RECOVERY, np.where(self.fallen, Skill.TRANSITION, Skill.WORKING)
        ).astype(np.int64)
        done = self.fallen & (self.regular_steps >= SETTLE_STEPS)
        return Labels(self.cmd.copy(), prev_sigma, self.sigma.copy(), done)
