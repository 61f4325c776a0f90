"""The stable-mode classifier on hand-built states at and around its thresholds."""

import numpy as np
import pytest

from gyf.robot.go1_model import SceneCfg
from gyf.tasks.kinematics import Kinematics
from gyf.tasks.modes import (
    REGULAR,
    REVERSED,
    STANDING,
    STANDING_CONDITIONS,
    STANDING_STRAIGHT,
    Mode,
    ModeThresholds,
    classify_modes,
    standing_conditions,
    upright_on_hind_feet,
)

TH = ModeThresholds()
FEET = np.ones((1, 4), dtype=bool)
HIND = np.array([[False, False, True, True]])
STILL = np.zeros((1, 3))


def mode(height, g, feet=FEET, v=STILL, w=STILL):
    return int(classify_modes(np.array([height]), np.array([g], dtype=float), v, w, feet)[0])


def test_each_nominal_state_is_its_mode():
    assert mode(REGULAR.height_m, REGULAR.gravity_b) == Mode.REGULAR
    assert mode(REVERSED.height_m, REVERSED.gravity_b) == Mode.REVERSED
    assert mode(STANDING.height_m, STANDING.gravity_b, feet=HIND) == Mode.STANDING


def test_flat_modes_need_the_tilt_strictly_inside_the_band():
    tilt = np.sqrt(1 - TH.gz_flat**2)
    assert mode(0.28, [tilt, 0.0, -TH.gz_flat]) == Mode.NONE  # exactly at |g_z| = 0.8
    assert mode(0.28, [tilt - 0.01, 0.0, -TH.gz_flat - 0.01]) == Mode.REGULAR


def test_a_robot_lying_on_its_belly_or_with_a_foot_up_is_not_regular():
    assert mode(0.6 * REGULAR.height_m - 0.001, REGULAR.gravity_b) == Mode.NONE  # trunk on the ground
    assert mode(REGULAR.height_m, REGULAR.gravity_b, feet=np.array([[True, True, True, False]])) == Mode.NONE


@pytest.mark.parametrize("v,w", [([0.51, 0.0, 0.0], [0.0, 0.0, 0.0]), ([0.0, 0.0, 0.0], [0.0, 1.51, 0.0])])
def test_a_moving_robot_is_in_no_mode(v, w):
    assert mode(REGULAR.height_m, REGULAR.gravity_b, v=np.array([v]), w=np.array([w])) == Mode.NONE


def test_standing_needs_both_hind_feet_down_and_both_front_feet_up():
    g = STANDING.gravity_b
    assert mode(STANDING.height_m, g, feet=np.array([[True, False, True, True]])) == Mode.NONE
    assert mode(STANDING.height_m, g, feet=np.array([[False, False, True, False]])) == Mode.NONE
    assert mode(STANDING.height_m, [-0.85, 0.0, -0.527], feet=HIND) == Mode.NONE  # nose up, but |g_z| > 0.5


def upright(height, g, feet, v=STILL, w=STILL):
    c = standing_conditions(np.array([height]), np.array([g], dtype=float), v, w, feet)
    return bool(upright_on_hind_feet(c, feet)[0])


def test_the_standing_mode_is_its_named_conditions():
    c = standing_conditions(np.array([STANDING.height_m]), STANDING.gravity_b[None], STILL, STILL, HIND)
    assert tuple(c) == STANDING_CONDITIONS and all(bool(m[0]) for m in c.values())
    c = standing_conditions(np.array([0.2]), STANDING.gravity_b[None], np.array([[0.6, 0.0, 0.0]]), STILL, HIND)
    assert {k for k, m in c.items() if not m[0]} == {"settled", "high_enough"}  # 0.2 m < 0.6 x 0.456 m


def test_a_robot_mid_step_is_on_its_hind_legs_but_not_in_the_standing_mode():
    g, one_hind = STANDING.gravity_b, np.array([[False, False, True, False]])
    fast = np.array([[0.8, 0.0, 0.0]])
    assert mode(STANDING.height_m, g, feet=one_hind) == Mode.NONE
    assert upright(STANDING.height_m, g, one_hind, v=fast)  # stepping: moving, one foot down
    assert not upright(STANDING.height_m, g, np.zeros((1, 4), dtype=bool))  # both hind feet in the air
    assert not upright(STANDING.height_m, g, np.array([[True, False, True, True]]))  # a front foot down
    assert not upright(0.6 * STANDING.height_m - 0.001, g, HIND)  # sunk onto the shins
    assert not upright(STANDING.height_m, [-0.85, 0.0, -0.527], HIND)  # |g_z| > 0.5


@pytest.mark.parametrize("pose", [STANDING, STANDING_STRAIGHT])
def test_standing_poses_put_the_com_over_the_hind_feet_at_their_height(pose):
    """With the trunk upright, each standing pose's whole-body CoM lies above the hind feet (to 1 mm)
    and the trunk origin stands at the pose's nominal height (to 1 mm) when the lowest point touches."""
    kin = Kinematics(SceneCfg())
    qpos = np.zeros((1, 19))
    qpos[0, 2], qpos[0, 3:7], qpos[0, 7:19] = 1.0, pose.quat_wxyz, pose.q
    offset = kin.robot_com(qpos)[..., 0].ravel()[0] - kin.hind_feet_pos(qpos)[..., 0].mean()
    assert abs(offset) < 1e-3
    assert 1.0 - kin.lowest_point(qpos) == pytest.approx(pose.height_m, abs=1e-3)
