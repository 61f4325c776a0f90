"""The action space shared by every learned low-level controller.

Actions u are offsets from the regular pose in units of half each joint's range, so
u = 0 holds the regular mode and |u| ~ 1.3 reaches the reversed pose (thighs near
pi + 1). Using one space for all three policies lets the guardian switch between
them without re-scaling, and lets one policy's weights start another's training.
"""

from __future__ import annotations

import numpy as np

from gyf.robot import go1_constants as c
from gyf.tasks.modes import REGULAR

ACTION_DEFAULT_RAD = REGULAR.q.copy()
ACTION_SCALE_RAD = (c.JOINT_UPPER_RAD - c.JOINT_LOWER_RAD) / 2
NUM_ACTIONS = 12


def action_to_joint_targets(u: np.ndarray) -> np.ndarray:
    """Policy output u (n, 12) -> joint targets q_reg + scale * u (rad), clipped to the joint ranges."""
    return np.clip(ACTION_DEFAULT_RAD + ACTION_SCALE_RAD * u, c.JOINT_LOWER_RAD, c.JOINT_UPPER_RAD)
