"""The official code's starts (facts sheet 4.2-4.3): its near-upright falls and crouched strikes, and its ball launch."""

from __future__ import annotations

import numpy as np

from gyf.robot import go1_constants as c
from gyf.tasks.kinematics import Kinematics, axis_angle_quat, quat_mul, uniform_quat
from gyf.tasks.modes import CODE_BACK, CODE_FRONT, CODE_Q_AVG, REGULAR
from gyf.tasks.starts import (
    DROP_CLEARANCE_M,
    InitialStates,
    base_states,
    mixture,
    rest_on,
    sample_standing_pushed,
    sample_train_air,
)

CODE_FALL_TILT_RAD = 1.2  # roll U(-1.2, 1.2), pitch -pi/2 + U(-1.2, 1.2), yaw 0
CODE_CROUCH_HEIGHT_M = 0.268
CODE_MIN_CLEARANCE_M = 0.01  # the code's base heights can put a geom into the floor: lift those


def code_fall_quat(rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The code's init-fall orientations (Euler XYZ, R = Ry(pitch) Rx(roll)): near upright on the
    hind legs, nose up. Returns (quat (k, 4) wxyz, pitch offset (k,) rad)."""
    roll = rng.uniform(-CODE_FALL_TILT_RAD, CODE_FALL_TILT_RAD, size=k)
    offset = rng.uniform(-CODE_FALL_TILT_RAD, CODE_FALL_TILT_RAD, size=k)
    qy = axis_angle_quat(np.array([0.0, 1.0, 0.0]), -np.pi / 2 + offset)
    qx = axis_angle_quat(np.array([1.0, 0.0, 0.0]), roll)
    return quat_mul(qy, qx), offset


def _code_fall_joints(rng: np.random.Generator, k: int) -> np.ndarray:
    """q_avg x U(0.5, 1.5) per joint (hips stay 0), within the joint range."""
    return np.clip(CODE_Q_AVG * rng.uniform(0.5, 1.5, size=(k, 12)), c.JOINT_LOWER_RAD, c.JOINT_UPPER_RAD)


def sample_drop_code(kin: Kinematics, rng: np.random.Generator, k: int) -> InitialStates:
    """The official code's falls: near upright and nose up, joints q_avg x U(0.5, 1.5), at rest, lowest point 0.1 m up."""
    quat, _ = code_fall_quat(rng, k)
    st = base_states(kin.model, k, np.zeros(12), quat)
    st.qpos[:, 7:19] = st.q_target[:] = _code_fall_joints(rng, k)
    rest_on(kin, st, 0.0, DROP_CLEARANCE_M)
    return st


def _code_init_fall(kin: Kinematics, rng: np.random.Generator, k: int) -> InitialStates:
    """The code's "init fall" training start: as ``drop_code`` but the base 0.6 cos(pitch offset) +
    U(0, 0.15) m up (lifted where that puts a geom within 1 cm of the floor); no ball."""
    quat, offset = code_fall_quat(rng, k)
    st = base_states(kin.model, k, np.zeros(12), quat)
    st.qpos[:, 7:19] = st.q_target[:] = _code_fall_joints(rng, k)
    st.qpos[:, 2] = 0.6 * np.cos(offset) + rng.uniform(0.0, 0.15, size=k)
    for i in range(k):
        st.qpos[i, 2] += max(0.0, CODE_MIN_CLEARANCE_M - kin.lowest_point(st.qpos[i]))
    st.strike = np.zeros(k, dtype=bool)
    return st


def _code_crouch(kin: Kinematics, rng: np.random.Generator, k: int) -> InitialStates:
    """The code's "crouch strike" start: base 0.268 m up at rest, half regular (q_front x U(0.75, 1.25)),
    half reversed (q_back); struck by the ball at 1 s."""
    rev = rng.random(k) < 0.5
    quat = np.where(rev[:, None], CODE_BACK.quat_wxyz, CODE_FRONT.quat_wxyz)
    st = base_states(kin.model, k, np.zeros(12), quat)
    front = np.clip(CODE_FRONT.q * rng.uniform(0.75, 1.25, size=(k, 12)), c.JOINT_LOWER_RAD, c.JOINT_UPPER_RAD)
    st.qpos[:, 7:19] = st.q_target[:] = np.where(rev[:, None], CODE_BACK.q, front)
    st.qpos[:, 2] = CODE_CROUCH_HEIGHT_M
    for i in range(k):  # the crouched legs reach below 0.268 m in a few draws
        st.qpos[i, 2] += max(0.0, 0.001 - kin.lowest_point(st.qpos[i]))
    st.strike = np.ones(k, dtype=bool)
    return st


def sample_train_code(kin, rng, k):
    """The official code's transition starts: 1/2 falling near upright in the air, 1/2 crouched (regular or reversed) and struck at 1 s."""
    return mixture(
        kin, rng, k, [(0.5, lambda m: _code_init_fall(kin, rng, m)), (0.5, lambda m: _code_crouch(kin, rng, m))]
    )


def sample_train_code_noball(kin, rng, k):
    """The ablation's starts for the recipe (paper, "GYF w/o transition": in the air, never struck):
    all of them the code's near-upright falls, none crouched near a stable mode."""
    return _code_init_fall(kin, rng, k)


def _unstruck(st: InitialStates) -> InitialStates:
    st.strike = np.zeros(len(st.qpos), dtype=bool)
    return st


# Ours, not the code's: the shares of the recipe's starts given to the two kinds of fall the
# recipe never trains on and the evaluation has (``drop``'s any orientation, ``stage``'s standing).
CODE_PLUS_AIR_SHARE = 0.15
CODE_PLUS_LEDGE_SHARE = 0.15


def sample_train_code_plus(kin, rng, k):
    """The recipe's starts with room made for the evaluation's other falls: 0.35 the code's near-upright
    falls, 0.15 random in the air (``train_air``), 0.35 crouched and struck at 1 s, 0.15 on the hind
    feet pushed off a ledge (as into ``stage``). Only the crouched starts are struck."""
    rest = (1.0 - CODE_PLUS_AIR_SHARE - CODE_PLUS_LEDGE_SHARE) / 2
    return mixture(
        kin,
        rng,
        k,
        [
            (rest, lambda m: _code_init_fall(kin, rng, m)),
            (CODE_PLUS_AIR_SHARE, lambda m: _unstruck(sample_train_air(kin, rng, m))),
            (rest, lambda m: _code_crouch(kin, rng, m)),
            (CODE_PLUS_LEDGE_SHARE, lambda m: _unstruck(sample_standing_pushed(kin, rng, m))),
        ],
    )


# Ours: the shares of ``train_code_drops``. ``drop`` (any orientation) is the one evaluation fall
# the recipe's policy lands too hard on by itself; ``train_air``'s random joints and spin did not help it.
CODE_DROPS_FALL_SHARE = 0.25
CODE_DROPS_CROUCH_SHARE = 0.35
CODE_DROPS_DROP_SHARE = 0.25
CODE_DROPS_LEDGE_SHARE = 0.15
DROP_LIKE_JOINT_NOISE_RAD = 0.2
DROP_LIKE_CLEARANCE_M = (0.05, 0.4)


def _drop_like(kin: Kinematics, rng: np.random.Generator, k: int) -> InitialStates:
    """Like ``drop`` but wider: any orientation, the regular pose +- 0.2 rad per joint, at rest, the
    lowest point 0.05-0.4 m up."""
    q = REGULAR.q + rng.uniform(-DROP_LIKE_JOINT_NOISE_RAD, DROP_LIKE_JOINT_NOISE_RAD, size=(k, 12))
    st = base_states(kin.model, k, np.clip(q, c.JOINT_LOWER_RAD, c.JOINT_UPPER_RAD), uniform_quat(rng, k))
    rest_on(kin, st, 0.0, rng.uniform(*DROP_LIKE_CLEARANCE_M, size=k))
    return st


def sample_train_code_drops(kin, rng, k):
    """The recipe's starts with room for any-orientation drops and ledge falls: 0.25 the code's
    near-upright falls, 0.35 crouched and struck at 1 s, 0.25 dropped at any orientation in about the
    regular pose, 0.15 on the hind feet pushed off a ledge. Only the crouched starts are struck."""
    return mixture(
        kin,
        rng,
        k,
        [
            (CODE_DROPS_FALL_SHARE, lambda m: _code_init_fall(kin, rng, m)),
            (CODE_DROPS_CROUCH_SHARE, lambda m: _code_crouch(kin, rng, m)),
            (CODE_DROPS_DROP_SHARE, lambda m: _unstruck(_drop_like(kin, rng, m))),
            (CODE_DROPS_LEDGE_SHARE, lambda m: _unstruck(sample_standing_pushed(kin, rng, m))),
        ],
    )


def sample_train_code_drops_noball(kin, rng, k):
    """``train_code_drops`` for the ablation's controller, which is never struck: the same draws,
    the crouched starts left alone."""
    return _unstruck(sample_train_code_drops(kin, rng, k))


CODE_BALL_FLIGHT_S = 0.2  # [CODE] the ball starts 0.2 s of flight from the trunk


def code_ball_launch(rng: np.random.Generator, trunk_pos_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The official code's launch at trunks at trunk_pos_w (k, 3): velocity (k, 3) with each horizontal
    component U(1, 5) m/s of random sign and none vertical, from 0.2 s of flight away at trunk height."""
    k = len(trunk_pos_w)
    vel = np.zeros((k, 3))
    vel[:, :2] = rng.uniform(1.0, 5.0, size=(k, 2)) * rng.choice([-1.0, 1.0], size=(k, 2))
    return trunk_pos_w - CODE_BALL_FLIGHT_S * vel, vel
