"""The action spaces of the learned low-level controllers.

``half_range`` (every policy shipped so far): actions u are offsets from the regular
pose in units of half each joint's range, so u = 0 holds the regular mode and |u| ~ 1.3
reaches the reversed pose (thighs near pi + 1); targets are clipped to the joint range.
One space for all three policies lets the guardian switch between them without
re-scaling, and lets one policy's weights start another's training.

``offset`` (the official code's, sheet 2.5-2.7): q* = q_avg + u in radians, about the
pose halfway between the regular and reversed modes, and not clipped to the joint
range: a target past the range makes PD push harder into the limit (only the torque is
clamped, at the effort limits). With targets clipped to the range, Kp 20 gives a knee
only 20 (q + 0.888) N·m, too little to straighten the hind legs under the robot's weight.

Each policy file records its space (``train_cfg.task.action_space``); files without the
field are ``half_range``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from gyf.robot import go1_constants as c
from gyf.sim.arrays import const, xp_of
from gyf.tasks.modes import CODE_Q_AVG, REGULAR

ActionSpace = Literal["half_range", "offset"]
ACTION_SPACES: tuple[ActionSpace, ...] = ("half_range", "offset")
ACTION_DEFAULT_RAD = REGULAR.q.copy()
ACTION_SCALE_RAD = (c.JOINT_UPPER_RAD - c.JOINT_LOWER_RAD) / 2
NUM_ACTIONS = c.NUM_JOINTS
# [CODE] q_avg (sheet 2.4): hips 0, thighs 2.4708 (the mean of 0.9 and 4.0416), calves -1.8.
Q_AVG_RAD = CODE_Q_AVG


def action_to_joint_targets(u: np.ndarray) -> np.ndarray:
    """``half_range``: u (n, 12) -> joint targets q_reg + scale * u (rad), clipped to the joint ranges."""
    q = const(ACTION_DEFAULT_RAD, u) + const(ACTION_SCALE_RAD, u) * u
    return xp_of(u).clip(q, const(c.JOINT_LOWER_RAD, u), const(c.JOINT_UPPER_RAD, u))


def offset_to_joint_targets(u: np.ndarray) -> np.ndarray:
    """``offset``: u (n, 12) rad -> joint targets q_avg + u, within the PD target range (``c.TARGET_*``)."""
    return xp_of(u).clip(const(Q_AVG_RAD, u) + u, const(c.TARGET_LOWER_RAD, u), const(c.TARGET_UPPER_RAD, u))


TO_JOINT_TARGETS = {"half_range": action_to_joint_targets, "offset": offset_to_joint_targets}


def joint_target_map(space: str):
    """The function u (n, 12) -> joint targets (n, 12) of action space ``space``."""
    if space not in TO_JOINT_TARGETS:
        raise ValueError(f"unknown action space {space!r} (choose from {', '.join(TO_JOINT_TARGETS)})")
    return TO_JOINT_TARGETS[space]


def action_space_affine(src: str, dst: str) -> tuple[np.ndarray, np.ndarray]:
    """(scale, shift), each (12,), with u_dst = scale * u_src + shift giving the same joint targets before
    clipping: a policy's output layer carries over between spaces exactly (``--init-from``).

    The spaces differ only in their clip: ``half_range`` stops targets at the joint range,
    ``offset`` at the PD target range, so a converted policy may push past the range where
    the old one was clipped."""
    for space in (src, dst):
        joint_target_map(space)  # a one-line error for an unknown space
    # Both spaces are affine in u: q* = base + scale * u before the clip.
    affine = {"half_range": (ACTION_DEFAULT_RAD, ACTION_SCALE_RAD), "offset": (Q_AVG_RAD, np.ones(NUM_ACTIONS))}
    (b_src, s_src), (b_dst, s_dst) = affine[src], affine[dst]
    return s_src / s_dst, (b_src - b_dst) / s_dst
