"""Reward terms on hand-built states with known answers."""

import numpy as np
import pytest

from gyf.tasks.modes import REGULAR, REVERSED, STANDING, Mode
from gyf.tasks.rewards import (
    RewardContext,
    balance_angular_velocity,
    balance_capture_point,
    balance_com_speed,
    balance_front_feet_contact,
    balance_hind_feet_air,
    balance_hind_feet_unloaded,
    code_standing_height,
    safety_base_acc,
    safety_base_jerk,
    safety_contact_force_z,
    safety_net_force_z,
    safety_yank_z,
    smooth_action_rate,
    smooth_torque,
    stable_mode_bonus,
    stable_mode_streak,
    standing_height,
    standing_height_wide,
    standing_orientation,
    transition_gravity_angle,
    transition_gravity_distance,
    transition_height_distance,
    transition_joint_distance,
)

DT = 0.005


def ctx(**kw):
    n, S, nbody, B = 1, 2, 7, 2
    base = dict(
        q=REGULAR.q[None].copy(),
        height_m=np.array([REGULAR.height_m]),
        gravity_b=REGULAR.gravity_b[None].copy(),
        target_q=REGULAR.q[None].copy(),
        target_height_m=np.array([REGULAR.height_m]),
        target_gravity_b=REGULAR.gravity_b[None].copy(),
        contact_w=np.zeros((n, S, nbody, 3)),
        non_foot_body_ids=np.array([1, 2]),
        foot_body_ids=np.arange(3, 7),  # FR FL RR RL
        body_acc_w=np.tile([0.0, 0.0, 9.81], (n, S, B, 1)),  # at rest: accelerometers read +g
        body_mass_kg=np.array([[5.0, 1.0]]),
        prev_net_force_z=np.zeros((n, B)),
        prev_base_acc_w=np.zeros((n, 3)),
        torque=np.zeros((n, S, 12)),
        action=np.zeros((n, 12)),
        last_action=np.zeros((n, 12)),
        mode=np.array([Mode.REGULAR]),
        goal_modes=(Mode.REGULAR, Mode.REVERSED),
        goal_streak_s=np.zeros(n),
        ang_vel_b=np.zeros((n, 3)),
        foot_contact=np.ones((n, 4), dtype=bool),
        physics_dt_s=DT,
        foot_pos_w=np.tile([0.0, 0.0, 0.02], (n, 4, 1)),
        com_w=np.tile([0.0, 0.0, 0.3], (n, 1)),
        com_vel_w=np.zeros((n, 3)),
        step_acc_z=np.zeros((n, B)),
        prev_step_acc_z=np.zeros((n, B)),
        ground_contact_w=np.zeros((n, S, B, 3)),
    )
    base.update(kw)
    return RewardContext(**base)


def test_robot_at_its_nominal_state_has_zero_transition_distance():
    c = ctx()
    assert transition_joint_distance(c)[0] == 0.0
    assert transition_height_distance(c)[0] == 0.0
    assert transition_gravity_distance(c)[0] == 0.0


def test_upside_down_robot_is_distance_2_from_regular_gravity():
    c = ctx(gravity_b=REVERSED.gravity_b[None].copy(), height_m=np.array([0.1]))
    assert transition_gravity_distance(c)[0] == pytest.approx(2.0)
    assert transition_height_distance(c)[0] == pytest.approx(0.18)
    q = REGULAR.q.copy()
    q[:3] += [0.3, 0.0, 0.4]
    assert transition_joint_distance(ctx(q=q[None]))[0] == pytest.approx(0.5)


def test_gravity_angle_is_linear_in_the_roll_even_upside_down():
    for roll in (0.0, 0.3, np.pi / 2, np.pi - 0.1, np.pi):
        g = np.array([[0.0, np.sin(roll), -np.cos(roll)]])
        assert transition_gravity_angle(ctx(gravity_b=g))[0] == pytest.approx(roll, abs=1e-6)


def test_body_pressing_on_ground_gives_its_vertical_contact_force():
    contact = np.zeros((1, 2, 4, 3))
    contact[0, :, 1] = [30.0, 0.0, 120.0]  # trunk pressed down with 120 N vertical (+ friction)
    contact[0, 0, 2] = [0.0, 0.0, -40.0]  # a thigh, first substep only
    contact[0, :, 3] = [0.0, 0.0, 500.0]  # a foot: not counted
    c = ctx(contact_w=contact)
    assert safety_contact_force_z(c)[0] == pytest.approx((160.0 + 120.0) / 2)


def test_net_force_is_zero_at_rest_and_weight_in_free_fall():
    assert safety_net_force_z(ctx())[0] == pytest.approx(0.0, abs=1e-9)
    free_fall = ctx(body_acc_w=np.zeros((1, 2, 2, 3)))  # accelerometers read 0
    assert safety_net_force_z(free_fall)[0] == pytest.approx(6.0 * 9.81)


def test_yank_is_the_change_of_vertical_net_force_over_dt():
    # Body 0 (5 kg) goes from rest (net 0) to a 2 g deceleration over one substep, then holds.
    acc = np.tile([0.0, 0.0, 9.81], (1, 2, 2, 1))
    acc[0, :, 0, 2] = 9.81 + 2 * 9.81
    c = ctx(body_acc_w=acc)
    expected_first = 5.0 * 2 * 9.81 / DT
    assert safety_yank_z(c)[0] == pytest.approx(expected_first / 2)  # mean over 2 substeps, second is 0


def test_base_acc_and_jerk_are_the_trunk_peaks_in_3d():
    # Trunk (body 0): at rest, then a sideways 3-4-0 m/s² push in the second substep; body 1 ignored.
    acc = np.tile([0.0, 0.0, 9.81], (1, 2, 2, 1))
    acc[0, 1, 0] = [3.0, 4.0, 9.81]
    acc[0, :, 1] = [100.0, 0.0, 9.81]
    c = ctx(body_acc_w=acc)
    assert safety_base_acc(c)[0] == pytest.approx(5.0)
    assert safety_base_jerk(c)[0] == pytest.approx(5.0 / DT)
    # From a previous step that ended in free fall (a = -g): the first substep's jerk is g / dt.
    fell = ctx(prev_base_acc_w=np.array([[0.0, 0.0, -9.81]]))
    assert safety_base_jerk(fell)[0] == pytest.approx(9.81 / DT)
    assert safety_base_acc(ctx(body_acc_w=np.zeros((1, 2, 2, 3))))[0] == pytest.approx(9.81)  # free fall


def test_smooth_terms():
    torque = np.zeros((1, 2, 12))
    torque[0, 0, 0] = 3.0
    torque[0, 1, 1] = 4.0
    assert smooth_torque(ctx(torque=torque))[0] == pytest.approx((9.0 + 16.0) / 2)
    a = np.zeros((1, 12))
    a[0, 5] = 0.5
    assert smooth_action_rate(ctx(action=a))[0] == pytest.approx(0.25)


def test_stable_mode_bonus_counts_only_the_goal_modes():
    modes = np.array([Mode.REGULAR, Mode.REVERSED, Mode.STANDING, Mode.NONE])
    np.testing.assert_array_equal(stable_mode_bonus(ctx(mode=modes)), [1.0, 1.0, 0.0, 0.0])
    standing = ctx(mode=modes, goal_modes=(Mode.STANDING,))
    np.testing.assert_array_equal(stable_mode_bonus(standing), [0.0, 0.0, 1.0, 0.0])


def test_balance_terms_on_a_hopping_wobbling_robot():
    # FR down, FL up, RR up, RL down; spinning at 1 rad/s about x and 2 rad/s about y.
    c = ctx(foot_contact=np.array([[True, False, False, True]]), ang_vel_b=np.array([[1.0, 2.0, 0.0]]))
    assert balance_front_feet_contact(c)[0] == 1.0
    assert balance_hind_feet_air(c)[0] == 1.0
    assert balance_angular_velocity(c)[0] == pytest.approx(5.0)
    still = ctx(foot_contact=np.array([[False, False, True, True]]))
    assert (balance_front_feet_contact(still)[0], balance_hind_feet_air(still)[0]) == (0.0, 0.0)


def test_hind_feet_unloaded_counts_every_substep():
    # Four substeps: RR carries 60 N, then bounces (0.5 N, at most the 1 N contact threshold) and lands
    # again at the last, which the last-substep count sees as down; RL is up at every substep but the first.
    contact = np.zeros((1, 4, 7, 3))
    contact[0, :, 5, 2] = [60.0, 0.5, 0.0, 60.0]
    contact[0, 0, 6, 2] = 60.0
    contact[0, :, 3:5, 2] = 80.0  # the front feet's load is not counted
    c = ctx(contact_w=contact)
    assert balance_hind_feet_unloaded(c)[0] == pytest.approx((2 + 3) / 4)


def test_standing_orientation_and_height_rewards():
    flat, nose_up, nose_down = REGULAR.gravity_b, STANDING.gravity_b, -STANDING.gravity_b
    g = np.stack([flat, nose_up, nose_down])
    np.testing.assert_allclose(standing_orientation(ctx(gravity_b=g)), [0.25, 1.0, 0.0])
    h = ctx(height_m=np.array([0.28, 0.456, 0.6]), target_height_m=np.full(3, 0.456))
    np.testing.assert_allclose(standing_height(h), [np.exp(-1.76), 1.0, 1.0])  # capped at the target
    # The straight stance (0.582 m) from 0.382 m: 0.2 m short.
    short = ctx(height_m=np.array([0.382, 0.582]), target_height_m=np.full(2, 0.582))
    np.testing.assert_allclose(standing_height_wide(short), [np.exp(-2.0 / 3.0), 1.0])
    code = ctx(height_m=np.array([0.28, 0.56, 0.7]))
    np.testing.assert_allclose(code_standing_height(code), [np.exp(0.28) - 1, np.exp(0.56) - 1, np.exp(0.56) - 1])


def test_code_kernels_reward_the_mode_the_trunk_faces_and_switch_off_in_the_dead_band():
    from gyf.tasks.rewards import code_foot_height, code_height, code_joint_pose, code_orientation

    at = ctx(height_m=np.array([0.267]), target_height_m=np.array([0.267]))
    assert code_height(at)[0] == pytest.approx(1.0) and code_joint_pose(at)[0] == pytest.approx(1.0)
    assert code_orientation(at)[0] == pytest.approx(1.0)
    assert code_foot_height(at)[0] == pytest.approx(np.exp(-10 * 4 * 0.02**2))
    half = ctx(height_m=np.array([0.1335]), target_height_m=np.array([0.267]))  # (1/2)^2 short
    assert code_height(half)[0] == pytest.approx(0.75)
    off = REGULAR.q + np.array([1.0] * 5 + [0.0] * 7)  # ||dq||^2 = 5 of the kernel's 20
    assert code_joint_pose(ctx(q=off[None]))[0] == pytest.approx(0.75)
    side = ctx(gravity_b=np.array([[0.0, -0.8, -0.6]]))  # |g_z| = 0.6: inside the dead band
    assert code_height(side)[0] == 0.0 and code_joint_pose(side)[0] == 0.0 and code_foot_height(side)[0] == 0.0
    assert code_orientation(side)[0] == pytest.approx(0.36)


def test_mode_at_rest_rewards_a_still_trunk_in_a_mode_only():
    from gyf.tasks.rewards import mode_at_rest

    still = ctx(ang_vel_b=np.array([[0.0, 0.0, 0.0]]))
    rocking = ctx(ang_vel_b=np.array([[1.0, 1.0, 0.0]]))  # ||omega||^2 = 2 rad^2/s^2
    side = ctx(gravity_b=np.array([[0.0, -0.8, -0.6]]), ang_vel_b=np.array([[0.0, 0.0, 0.0]]))
    assert mode_at_rest(still)[0] == pytest.approx(1.0)
    assert mode_at_rest(rocking)[0] == pytest.approx(np.exp(-2.0))
    assert mode_at_rest(side)[0] == 0.0  # in the dead band, no mode to rest in


def test_code_impact_terms_square_the_vertical_forces():
    from gyf.tasks.rewards import code_collision, code_joint_limits, code_net_force, code_yank

    contact = np.zeros((1, 2, 4, 3))
    contact[0, 0, 1, 2] = 1000.0  # first substep: not sampled
    contact[0, 1, 1] = [500.0, 0.0, 30.0]
    contact[0, 1, 2, 2] = -40.0
    assert code_collision(ctx(contact_w=contact))[0] == pytest.approx(30.0**2 + 40.0**2)
    c2 = ctx(step_acc_z=np.array([[2.0, -10.0]]), prev_step_acc_z=np.array([[1.0, -4.0]]))  # masses 5, 1
    assert code_net_force(c2)[0] == pytest.approx(10.0**2 + 10.0**2)
    assert code_yank(c2)[0] == pytest.approx(5.0**2 + 6.0**2)
    q = REGULAR.q.copy()
    q[2] = -0.888  # calf at its upper limit: 2.5 % of the half range (0.965) past the soft limit
    assert code_joint_limits(ctx(q=q[None]))[0] == pytest.approx(0.025 * 0.965, rel=1e-6)


def test_ground_contact_terms_read_the_evaluated_quantity_mean_and_peak():
    from gyf.tasks.rewards import safety_ground_contact, safety_ground_contact_peak

    ground = np.zeros((1, 2, 2, 3))  # (n, S, B, 3)
    ground[0, 0, 0] = [30.0, 0.0, 40.0]  # |F| = 50 on the trunk
    ground[0, 1, 1] = [0.0, 0.0, 150.0]  # 150 on a calf at the second substep
    c = ctx(ground_contact_w=ground)
    assert safety_ground_contact(c)[0] == pytest.approx(100.0)
    assert safety_ground_contact_peak(c)[0] == pytest.approx(150.0)


def test_the_capture_point_term_reads_the_cm_offset_and_velocity_from_the_hind_feet():
    # Hind feet (RR, RL) at x = 0.1, y = +-0.08, z = 0.02; front feet far ahead (ignored).
    feet = np.array([[[0.5, 0.1, 0.02], [0.5, -0.1, 0.02], [0.1, 0.08, 0.02], [0.1, -0.08, 0.02]]])
    over = ctx(foot_pos_w=feet, com_w=np.array([[0.1, 0.0, 0.52]]))
    assert balance_capture_point(over)[0] == pytest.approx(1.0)
    ahead = ctx(foot_pos_w=feet, com_w=np.array([[0.15, 0.0, 0.52]]))  # 5 cm ahead, at rest
    assert balance_capture_point(ahead)[0] == pytest.approx(np.exp(-1.0))
    # Over the feet but moving: a 0.5 m pendulum has omega_0 = sqrt(9.81 / 0.5) = 4.429 /s, so
    # 0.2215 m/s puts the capture point 5 cm out; moving back towards the feet from 5 cm cancels it.
    v = 0.05 * np.sqrt(9.81 / 0.5)
    moving = ctx(foot_pos_w=feet, com_w=np.array([[0.1, 0.0, 0.52]]), com_vel_w=np.array([[0.0, v, 0.0]]))
    assert balance_capture_point(moving)[0] == pytest.approx(np.exp(-1.0))
    coming = ctx(foot_pos_w=feet, com_w=np.array([[0.15, 0.0, 0.52]]), com_vel_w=np.array([[-v, 0.0, 0.0]]))
    assert balance_capture_point(coming)[0] == pytest.approx(1.0)


def test_the_com_speed_term_is_the_squared_horizontal_speed_of_the_cm():
    moving = ctx(com_vel_w=np.array([[0.3, -0.4, 2.0], [0.0, 0.0, -1.0]]))  # vertical speed is not counted
    np.testing.assert_allclose(balance_com_speed(moving), [0.25, 0.0])


def test_the_streak_term_ramps_over_a_second_of_unbroken_stance():
    np.testing.assert_allclose(stable_mode_streak(ctx(goal_streak_s=np.array([0.0, 0.25, 1.0, 3.0]))), [0, 0.25, 1, 1])
