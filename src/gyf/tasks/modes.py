"""The three stable modes: nominal states and a classifier.

Nominal state of a mode = (joint angles q (12,), trunk height h (m), projected
gravity g (3,)), the target of the transition rewards. Heights are where the
trunk origin settles under the default PD (Kp 20, Kd 0.5) holding q on flat
ground (pinned by ``test_pd_holds_flat_mode_pose_at_its_height`` in ``tests/test_physics.py``); see ``docs/simulation.md`` for
how each pose was chosen.
"""

from __future__ import annotations

import functools
import operator
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from gyf.sim.arrays import device_of, xp_of

PI = np.pi


class Mode(IntEnum):
    NONE = 0
    REGULAR = 1
    REVERSED = 2
    STANDING = 3


MODE_NAMES = {Mode.NONE: "none", Mode.REGULAR: "regular", Mode.REVERSED: "reversed", Mode.STANDING: "standing"}


@dataclass(frozen=True)
class NominalState:
    q: np.ndarray  # (12,) joint angles, legs FR, FL, RR, RL x (hip, thigh, calf)
    height_m: float  # trunk origin height
    gravity_b: np.ndarray  # (3,) projected gravity in the body frame
    quat_wxyz: np.ndarray  # (4,) a trunk orientation of the mode (yaw 0)


def _legs(fr, fl, rr, rl) -> np.ndarray:
    return np.array([*fr, *fl, *rr, *rl], dtype=float)


# Regular: legged_gym's Go1 stance (hips splayed 0.1 rad, rear thighs 0.2 rad further
# back so the support polygon spans the forward-biased CoM).
REGULAR = NominalState(
    q=_legs((-0.1, 0.8, -1.5), (0.1, 0.8, -1.5), (-0.1, 1.0, -1.5), (0.1, 1.0, -1.5)),
    height_m=0.28,
    gravity_b=np.array([0.0, 0.0, -1.0]),
    quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
)
# Reversed: rolled over by pi about x, each thigh swung over the back by pi (within the
# 4.501 rad limit). Front and rear thigh offsets are swapped relative to REGULAR so the
# stance is the regular one mirrored front-to-back: the support polygon again surrounds
# the CoM and the joints carry the same small static torques (< 6 N·m, sag 0.25 rad).
# The hip signs flip because the body's y axis points the other way.
REVERSED = NominalState(
    q=_legs((0.1, PI + 1.0, -1.5), (-0.1, PI + 1.0, -1.5), (0.1, PI + 0.8, -1.5), (-0.1, PI + 0.8, -1.5)),
    height_m=0.28,
    gravity_b=np.array([0.0, 0.0, 1.0]),
    quat_wxyz=np.array([0.0, 1.0, 0.0, 0.0]),
)
# Standing: nose up (pitch -90 deg) on the hind feet, front legs folded, hind calves at -1.9 rad
# and hind thighs solved so the whole-body CoM lies above the hind feet. The crouch is what Kp 20
# can carry: each hind knee needs ~12 N·m, and with targets inside the joint range (calf >= -0.89
# rad) PD gives 20 (q + 0.89) N·m, only 8 N·m at a straighter -1.3 rad (which sags to -1.86).
STANDING = NominalState(
    q=_legs((0.0, 1.0, -2.6), (0.0, 1.0, -2.6), (0.0, 2.523, -1.9), (0.0, 2.523, -1.9)),
    height_m=0.456,
    gravity_b=np.array([-1.0, 0.0, 0.0]),
    quat_wxyz=np.array([np.cos(-PI / 4), 0.0, np.sin(-PI / 4), 0.0]),
)
# A straighter stance for targets past the joint range (the ``offset`` action space): the official
# code's q_stand knees (hind calves -1.0 rad, front legs thigh 1.3 / calf -2.2; sheet 2.4) with the
# hind thighs solved, as above, so the CoM lies above the hind feet (2.067 rad; the code's 2.2 puts it
# 4.8 cm off). The trunk stands 0.582 m up, and the hind calves clear the ground by 3.5 cm (2.5 cm in
# the crouch), so a small pitch back no longer sets the shins down.
STANDING_STRAIGHT = NominalState(
    q=_legs((0.0, 1.3, -2.2), (0.0, 1.3, -2.2), (0.0, 2.067, -1.0), (0.0, 2.067, -1.0)),
    height_m=0.582,
    gravity_b=STANDING.gravity_b,
    quat_wxyz=STANDING.quat_wxyz,
)
NOMINAL = {Mode.REGULAR: REGULAR, Mode.REVERSED: REVERSED, Mode.STANDING: STANDING}

# [CODE] The official code's nominal poses (sheet 2.4) and its one height target, 0.267 m for
# both flat modes (sheet 3): the targets of the official transition recipe (tasks/transition_code.py).
# The hips are at 0 and the reversed front legs differ from the rear ones, unlike ours above.
CODE_HEIGHT_M = 0.267
CODE_FRONT = NominalState(
    q=_legs((0.0, 0.9, -1.8), (0.0, 0.9, -1.8), (0.0, 0.9, -1.8), (0.0, 0.9, -1.8)),
    height_m=CODE_HEIGHT_M,
    gravity_b=np.array([0.0, 0.0, -1.0]),
    quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
)
CODE_BACK = NominalState(
    q=_legs((0.0, 3.7, -1.5), (0.0, 3.7, -1.5), (0.0, 4.0416, -1.8), (0.0, 4.0416, -1.8)),
    height_m=CODE_HEIGHT_M,
    gravity_b=np.array([0.0, 0.0, 1.0]),
    quat_wxyz=np.array([0.0, 0.0, -1.0, 0.0]),  # 180 deg about y, as the code's (x, y, z, w) = (0, -1, 0, 0)
)
CODE_Q_AVG = _legs((0.0, 2.4708, -1.8), (0.0, 2.4708, -1.8), (0.0, 2.4708, -1.8), (0.0, 2.4708, -1.8))


@dataclass(frozen=True)
class ModeThresholds:
    """Classifier thresholds (documented in docs/simulation.md)."""

    gz_flat: float = 0.8  # |g_z| above this: belly or back facing the ground
    gz_upright: float = 0.5  # |g_z| below this and g_x < -gx_nose_up: standing
    gx_nose_up: float = 0.8
    min_height_frac: float = 0.6  # trunk at least this fraction of the nominal height
    max_lin_speed_m_s: float = 0.5  # "settled"
    max_ang_speed_rad_s: float = 1.5


STANDING_CONDITIONS = ("settled", "both_hind_feet_down", "front_feet_up", "nose_up", "high_enough")
# Those that say the robot is up on its hind legs, whatever its hind feet do.
UP_CONDITIONS = ("front_feet_up", "nose_up", "high_enough")


def standing_conditions(
    height_m: np.ndarray,
    gravity_b: np.ndarray,
    lin_vel_w: np.ndarray,
    ang_vel_b: np.ndarray,
    foot_contact: np.ndarray,
    th: ModeThresholds = ModeThresholds(),
) -> dict[str, np.ndarray]:
    """Each of the standing mode's conditions (``STANDING_CONDITIONS``), (n,) bool, by name
    (arguments as ``classify_modes``).

    The mode needs them all. ``upright_on_hind_feet`` drops ``settled`` and ``both_hind_feet_down``:
    on two point feet the pitch is balanced by stepping, and a robot caught mid-step is still up.
    """
    xp = xp_of(height_m)
    gz = gravity_b[:, 2]
    return {
        "settled": (xp.linalg.vector_norm(lin_vel_w, axis=1) < th.max_lin_speed_m_s)
        & (xp.linalg.vector_norm(ang_vel_b, axis=1) < th.max_ang_speed_rad_s),
        "both_hind_feet_down": foot_contact[:, 2:].all(axis=1),
        "front_feet_up": ~foot_contact[:, :2].any(axis=1),
        "nose_up": (xp.abs(gz) < th.gz_upright) & (gravity_b[:, 0] < -th.gx_nose_up),
        "high_enough": height_m > th.min_height_frac * STANDING.height_m,
    }


def upright_on_hind_feet(conditions: dict[str, np.ndarray], foot_contact: np.ndarray) -> np.ndarray:
    """Nose up and high on the hind feet with the front feet up, one hind foot at least down, (n,) bool."""
    up = functools.reduce(operator.and_, (conditions[k] for k in UP_CONDITIONS))
    return up & foot_contact[:, 2:].any(axis=1)


def classify_modes(
    height_m: np.ndarray,
    gravity_b: np.ndarray,
    lin_vel_w: np.ndarray,
    ang_vel_b: np.ndarray,
    foot_contact: np.ndarray,
    th: ModeThresholds = ModeThresholds(),
) -> np.ndarray:
    """Mode of each state, (n,) int (values of ``Mode``).

    height_m (n,), gravity_b (n, 3), lin_vel_w (n, 3), ang_vel_b (n, 3),
    foot_contact (n, 4) bool in FR, FL, RR, RL order.
    A flat mode needs all four feet on the ground carrying the trunk (not lying on it)
    and the robot settled; standing needs both hind feet down, front feet up.
    """
    xp = xp_of(height_m)
    stand = standing_conditions(height_m, gravity_b, lin_vel_w, ang_vel_b, foot_contact, th)
    settled = stand["settled"]
    four_feet = foot_contact.all(axis=1)
    gz = gravity_b[:, 2]
    out = xp.full(height_m.shape, int(Mode.NONE), dtype=xp.int64, device=device_of(height_m))
    regular = settled & four_feet & (gz < -th.gz_flat) & (height_m > th.min_height_frac * REGULAR.height_m)
    reversed_ = settled & four_feet & (gz > th.gz_flat) & (height_m > th.min_height_frac * REVERSED.height_m)
    standing = settled & stand["both_hind_feet_down"] & stand["front_feet_up"] & stand["nose_up"] & stand["high_enough"]
    out[regular] = int(Mode.REGULAR)
    out[reversed_] = int(Mode.REVERSED)
    out[standing] = int(Mode.STANDING)
    return out
