"""Reward terms: one plain function each, ``(ctx: RewardContext) -> (n,)``.

A task lists the terms it uses with a weight (``RewardScales``); a weight of 0
turns a term off. Every term returns a non-negative quantity in physical units,
so weights are negative for penalties, and the logs show the raw quantity next
to its weighted contribution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gyf.robot import go1_constants as c
from gyf.sim.arrays import const, vec_norm, xp_of
from gyf.sim.physics import GRAVITY_W, ground_contact_force, jerk_magnitude, kinematic_acc, peak_acc_magnitude
from gyf.tasks.observations import foot_down


@dataclass
class RewardContext:
    """Everything the terms read, for one control step of n environments.

    q (n, 12), height_m (n,), gravity_b (n, 3): state after the step.
    target_q (n, 12), target_height_m (n,), target_gravity_b (n, 3): the target mode's nominal state.
    contact_w (n, S, nbody, 3): contact force on every body at each substep.
    non_foot_body_ids (B,), foot_body_ids (4,): body ids into contact_w's third axis (feet FR FL RR RL).
    body_acc_w (n, S, B, 3): accelerometer readings (a - g) of the B sensed (non-foot) bodies.
    body_mass_kg (n, B), prev_net_force_z (n, B): masses and last substep's vertical net force.
    prev_base_acc_w (n, 3): the trunk's kinematic acceleration at the last substep before this
    step (a fresh episode: this step's first, so that its first substep has no jerk).
    torque (n, S, 12), action (n, 12), last_action (n, 12): joint torques and targets (rad).
    mode (n,): the classifier's stable mode after the step (values of ``Mode``).
    goal_modes: the stable modes that count as the task's success.
    goal_streak_s (n,): how long the robot has been in a goal mode without a break, this step
    included (0 out of one).
    ang_vel_b (n, 3): trunk angular velocity (body frame); foot_contact (n, 4) bool, FR FL RR RL.
    foot_pos_w (n, 4, 3): world positions of the foot centres.
    com_w (n, 3), com_vel_w (n, 3): the robot's centre of mass and its velocity over the step
    (a fresh episode: 0).
    ground_contact_w (n, S, B, 3): contact force between each sensed (non-foot) body and the ground,
    the quantity the evaluation's contact-force metric sums.
    step_acc_z (n, B), prev_step_acc_z (n, B): each sensed body's vertical kinematic acceleration
    over this control step and the last (the 20 ms velocity difference: the substeps' mean);
    a fresh episode's previous step is its first, so that it has no yank.
    """

    q: np.ndarray
    height_m: np.ndarray
    gravity_b: np.ndarray
    target_q: np.ndarray
    target_height_m: np.ndarray
    target_gravity_b: np.ndarray
    contact_w: np.ndarray
    non_foot_body_ids: np.ndarray
    foot_body_ids: np.ndarray
    body_acc_w: np.ndarray
    body_mass_kg: np.ndarray
    prev_net_force_z: np.ndarray
    prev_base_acc_w: np.ndarray
    torque: np.ndarray
    action: np.ndarray
    last_action: np.ndarray
    mode: np.ndarray
    goal_modes: tuple[int, ...]
    goal_streak_s: np.ndarray
    ang_vel_b: np.ndarray
    foot_contact: np.ndarray
    physics_dt_s: float
    foot_pos_w: np.ndarray
    com_w: np.ndarray
    com_vel_w: np.ndarray
    step_acc_z: np.ndarray
    prev_step_acc_z: np.ndarray
    ground_contact_w: np.ndarray

    def net_force_z(self) -> np.ndarray:
        """Vertical net force m a_z of each sensed body at each substep, (n, S, B)."""
        return self.body_mass_kg[:, None, :] * kinematic_acc(self.body_acc_w)[..., 2]


# --- transition: distance to the target stable mode's nominal state ------------------


def transition_joint_distance(ctx: RewardContext) -> np.ndarray:
    """||q - q_m|| (rad)."""
    return vec_norm(ctx.q - ctx.target_q)


def transition_height_distance(ctx: RewardContext) -> np.ndarray:
    """|h - h_m| (m)."""
    return xp_of(ctx.height_m).abs(ctx.height_m - ctx.target_height_m)


def transition_gravity_distance(ctx: RewardContext) -> np.ndarray:
    """||g - g_m|| of the projected gravity."""
    return vec_norm(ctx.gravity_b - ctx.target_gravity_b)


def transition_gravity_angle(ctx: RewardContext) -> np.ndarray:
    """Angle between g and g_m (rad): unlike ||g - g_m|| it does not flatten out upside down."""
    cos = (ctx.gravity_b * ctx.target_gravity_b).sum(axis=-1) / (
        vec_norm(ctx.gravity_b) * vec_norm(ctx.target_gravity_b)
    )
    xp = xp_of(cos)
    return xp.acos(xp.clip(cos, -1.0, 1.0))


# --- safety: vertical impacts on the rigid bodies except the feet ---------------------


def safety_contact_force_z(ctx: RewardContext) -> np.ndarray:
    """Mean over substeps of sum_b |F_contact,z| on the non-foot bodies (N)."""
    return xp_of(ctx.contact_w).abs(ctx.contact_w[:, :, ctx.non_foot_body_ids, 2]).sum(axis=-1).mean(axis=1)


def safety_net_force_z(ctx: RewardContext) -> np.ndarray:
    """Mean over substeps of sum_b |m_b a_b,z| on the non-foot bodies (N)."""
    return xp_of(ctx.body_acc_w).abs(ctx.net_force_z()).sum(axis=-1).mean(axis=1)


def safety_yank_z(ctx: RewardContext) -> np.ndarray:
    """Mean over substeps of sum_b |d(m_b a_b,z)/dt|, the vertical yank (N/s)."""
    xp = xp_of(ctx.body_acc_w)
    full = xp.concat([ctx.prev_net_force_z[:, None], ctx.net_force_z()], axis=1)
    return (xp.abs(xp.diff(full, axis=1)) / ctx.physics_dt_s).sum(axis=-1).mean(axis=1)


def safety_ground_contact(ctx: RewardContext) -> np.ndarray:
    """Mean over substeps of sum_b |F_ground,b| on the non-foot bodies (N): the evaluated contact force,
    ground only (a robot kneeling on its shins pays for it every step)."""
    return ground_contact_force(ctx.ground_contact_w).mean(axis=1)


def safety_ground_contact_peak(ctx: RewardContext) -> np.ndarray:
    """Max over substeps of sum_b |F_ground,b| on the non-foot bodies (N): the metric's own peak."""
    return xp_of(ctx.ground_contact_w).max(ground_contact_force(ctx.ground_contact_w), axis=1)


def safety_base_acc(ctx: RewardContext) -> np.ndarray:
    """Peak over substeps of the trunk's |a| (m/s²): the evaluation's net force over the trunk mass."""
    return peak_acc_magnitude(kinematic_acc(ctx.body_acc_w[:, :, 0]))


def safety_base_jerk(ctx: RewardContext) -> np.ndarray:
    """Peak over substeps of the trunk's |da/dt| (m/s³): the evaluation's jerk."""
    acc = kinematic_acc(ctx.body_acc_w[:, :, 0])
    return xp_of(acc).max(jerk_magnitude(acc, ctx.prev_base_acc_w, ctx.physics_dt_s), axis=1)


# --- smooth: effort and action rate --------------------------------------------------


def smooth_torque(ctx: RewardContext) -> np.ndarray:
    """Mean over substeps of sum_j tau_j^2 (N²m²)."""
    return (ctx.torque**2).sum(axis=-1).mean(axis=1)


def smooth_action_rate(ctx: RewardContext) -> np.ndarray:
    """sum_j (a_k - a_{k-1})^2 of the joint targets (rad²)."""
    return ((ctx.action - ctx.last_action) ** 2).sum(axis=-1)


# --- task success -----------------------------------------------------------------


def in_goal_mode(mode: np.ndarray, goal_modes: tuple[int, ...]) -> np.ndarray:
    """(n,) bool: the classifier's mode is one of the task's goal modes."""
    return xp_of(mode).any(mode[:, None] == const(goal_modes, mode), axis=1)


def stable_mode_bonus(ctx: RewardContext) -> np.ndarray:
    """1 where the robot is settled in one of the task's goal modes (the evaluation's classifier)."""
    return xp_of(ctx.mode).astype(in_goal_mode(ctx.mode, ctx.goal_modes), ctx.height_m.dtype)


STREAK_RAMP_S = 1.0


def stable_mode_streak(ctx: RewardContext) -> np.ndarray:
    """min(t / 1 s, 1) in [0, 1], t the unbroken time in a goal mode: a robot that keeps stepping out
    of its stance and back earns little of it, one that stays put for a second all of it."""
    return xp_of(ctx.goal_streak_s).clip(ctx.goal_streak_s / STREAK_RAMP_S, 0.0, 1.0)


# --- balance: the working policy on its hind feet ------------------------------------


def standing_orientation(ctx: RewardContext) -> np.ndarray:
    """((1 + f_z) / 2)^2 in [0, 1], f_z the world-z of the trunk's forward axis (-g_b,x): 1 nose-up, 0.25 flat."""
    return (0.5 - 0.5 * ctx.gravity_b[:, 0]) ** 2


STANDING_HEIGHT_SCALE_M = 0.1  # the regular mode's 0.18 m shortfall scores exp(-1.8) = 0.17


def _height_kernel(ctx: RewardContext, scale_m: float) -> np.ndarray:
    xp = xp_of(ctx.height_m)
    shortfall = ctx.target_height_m - xp.minimum(ctx.height_m, ctx.target_height_m)
    return xp.exp(-shortfall / scale_m)


def standing_height(ctx: RewardContext) -> np.ndarray:
    """exp(-(h_m - min(h, h_m)) / 0.1 m) in (0, 1]: 1 at or above the target trunk height."""
    return _height_kernel(ctx, STANDING_HEIGHT_SCALE_M)


# Three times wider: a trunk 0.2 m short of the straight stance (where run S5 settled) still has
# half the pull at its height (slope exp(-0.67) / 0.3 against exp(-2) / 0.1 per metre).
STANDING_HEIGHT_WIDE_SCALE_M = 0.3


def standing_height_wide(ctx: RewardContext) -> np.ndarray:
    """exp(-(h_m - min(h, h_m)) / 0.3 m) in (0, 1]: ``standing_height`` with a pull that reaches further down."""
    return _height_kernel(ctx, STANDING_HEIGHT_WIDE_SCALE_M)


CODE_STAND_HEIGHT_CAP_M = 0.56  # [CODE] go1_stand's max_height term (sheet 5.2)


def code_standing_height(ctx: RewardContext) -> np.ndarray:
    """exp(min(h, 0.56 m)) - 1, the official standing policy's height reward: a pull that never fades
    below the cap (slope e^h, 1.3-1.75 per metre), unlike the kernels above."""
    xp = xp_of(ctx.height_m)
    return xp.exp(xp.minimum(ctx.height_m, CODE_STAND_HEIGHT_CAP_M)) - 1.0


def balance_angular_velocity(ctx: RewardContext) -> np.ndarray:
    """||omega_b||^2 of the trunk (rad²/s²): wobbling and hopping."""
    return (ctx.ang_vel_b**2).sum(axis=-1)


def balance_front_feet_contact(ctx: RewardContext) -> np.ndarray:
    """Number of front feet touching the ground (0-2)."""
    return xp_of(ctx.height_m).astype(ctx.foot_contact[:, :2].sum(axis=-1), ctx.height_m.dtype)


def balance_hind_feet_air(ctx: RewardContext) -> np.ndarray:
    """Number of hind feet off the ground (0-2): hopping instead of standing."""
    return 2.0 - xp_of(ctx.height_m).astype(ctx.foot_contact[:, 2:].sum(axis=-1), ctx.height_m.dtype)


def balance_hind_feet_unloaded(ctx: RewardContext) -> np.ndarray:
    """Number of hind feet off the ground (0-2), averaged over the step's substeps: ``balance_hind_feet_air``
    for the millimetre bounces that land again within the 20 ms, which a check on the last substep misses."""
    down = foot_down(ctx.contact_w[:, :, ctx.foot_body_ids[2:]])  # (n, S, 2) RR, RL
    return 2.0 - xp_of(ctx.height_m).astype(down, ctx.height_m.dtype).sum(axis=-1).mean(axis=-1)


def balance_com_speed(ctx: RewardContext) -> np.ndarray:
    """|v_xy|² of the robot's CoM over the step (m²/s²): walking about instead of standing in place."""
    return (ctx.com_vel_w[:, :2] ** 2).sum(axis=-1)


# On two point feet the CoM must come to rest over them. The instantaneous capture point (Pratt
# et al. 2006: where a linear inverted pendulum must step to stop) is the CoM's ground
# projection plus v / omega_0; over the hind feet, the robot drifts to rest in balance. A robot
# leaning and hopping forward (the failure this term targets) keeps it ahead of its feet.
CAPTURE_SCALE_M = 0.05
MIN_PENDULUM_M = 0.1  # a CoM this low is lying, not balancing: keeps omega_0 finite


def capture_point_offset(ctx: RewardContext) -> np.ndarray:
    """(n, 2) horizontal offset (m) of the instantaneous capture point from the hind feet's midpoint."""
    xp = xp_of(ctx.com_w)
    feet = ctx.foot_pos_w[:, 2:].mean(axis=1)  # (n, 3) RR, RL
    length = xp.maximum(ctx.com_w[:, 2] - feet[:, 2], MIN_PENDULUM_M)
    omega = xp.sqrt(-GRAVITY_W[2] / length)
    return ctx.com_w[:, :2] - feet[:, :2] + ctx.com_vel_w[:, :2] / omega[:, None]


def balance_capture_point(ctx: RewardContext) -> np.ndarray:
    """exp(-|xi - p_hind|² / (0.05 m)²) in (0, 1]: 1 with the capture point over the hind feet."""
    d = capture_point_offset(ctx)
    return xp_of(d).exp(-(d**2).sum(axis=-1) / CAPTURE_SCALE_M**2)


# --- the official code's transition reward (sheet 3): bounded kernels, squared impacts -------

CODE_FLAT_GZ = 0.6  # |g_z| above this: a flat mode's target applies (the code's dead band)
CODE_POSE_SCALE_RAD2 = 20.0
MODE_REST_SCALE_RAD2_S2 = 1.0  # a trunk turning at 1 rad/s earns e^-1 of mode_at_rest
CODE_FOOT_HEIGHT_SCALE = 10.0  # 1/m²
CODE_SOFT_LIMIT_FRACTION = 0.975
_CODE_LIMIT_MID = (c.JOINT_LOWER_RAD + c.JOINT_UPPER_RAD) / 2
_CODE_LIMIT_HALF = CODE_SOFT_LIMIT_FRACTION * (c.JOINT_UPPER_RAD - c.JOINT_LOWER_RAD) / 2


def _flat(ctx: RewardContext) -> np.ndarray:
    xp = xp_of(ctx.gravity_b)
    return xp.astype(xp.abs(ctx.gravity_b[:, 2]) > CODE_FLAT_GZ, ctx.gravity_b.dtype)


def code_orientation(ctx: RewardContext) -> np.ndarray:
    """g_z² in [0, 1]: 1 with the belly or the back facing the ground."""
    return ctx.gravity_b[:, 2] ** 2


def code_height(ctx: RewardContext) -> np.ndarray:
    """1 - clip(((h_m - h) / h_m)², 0, 1) where |g_z| > 0.6, else 0."""
    rel = (ctx.target_height_m - ctx.height_m) / ctx.target_height_m
    return _flat(ctx) * (1.0 - xp_of(rel).clip(rel**2, 0.0, 1.0))


def code_joint_pose(ctx: RewardContext) -> np.ndarray:
    """1 - clip(||q - q_m||² / 20, 0, 1) where |g_z| > 0.6 (q_m the mode the trunk faces), else 0."""
    d2 = ((ctx.q - ctx.target_q) ** 2).sum(axis=-1)
    return _flat(ctx) * (1.0 - xp_of(d2).clip(d2 / CODE_POSE_SCALE_RAD2, 0.0, 1.0))


def code_foot_height(ctx: RewardContext) -> np.ndarray:
    """exp(-10 sum_f z_f²) where |g_z| > 0.6, else 0: feet, not links, on the ground."""
    return _flat(ctx) * xp_of(ctx.q).exp(-CODE_FOOT_HEIGHT_SCALE * (ctx.foot_pos_w[..., 2] ** 2).sum(axis=-1))


def mode_at_rest(ctx: RewardContext) -> np.ndarray:
    """exp(-||omega_b||² / 1 rad²/s²) where |g_z| > 0.6, else 0 (ours, not the code's): a robot that
    lands in a mode and keeps rocking there never counts as settled, so the recovery never starts."""
    return _flat(ctx) * xp_of(ctx.ang_vel_b).exp(-balance_angular_velocity(ctx) / MODE_REST_SCALE_RAD2_S2)


def code_collision(ctx: RewardContext) -> np.ndarray:
    """sum_b F_z,b² over the non-foot bodies at the step's last substep, every contact counted (N²)."""
    return (ctx.contact_w[:, -1, ctx.non_foot_body_ids, 2] ** 2).sum(axis=-1)


def code_net_force(ctx: RewardContext) -> np.ndarray:
    """sum_b (m_b a_z,b)² over the sensed bodies, a over the 20 ms step (N²)."""
    return ((ctx.body_mass_kg * ctx.step_acc_z) ** 2).sum(axis=-1)


def code_yank(ctx: RewardContext) -> np.ndarray:
    """sum_b (m_b (a_z,b - a_z,b,prev))², the code's yank (j dt m)² over one 20 ms step (N²)."""
    return ((ctx.body_mass_kg * (ctx.step_acc_z - ctx.prev_step_acc_z)) ** 2).sum(axis=-1)


def code_joint_limits(ctx: RewardContext) -> np.ndarray:
    """sum_j of how far q_j lies beyond 97.5 % of its range about the midpoint (rad)."""
    xp = xp_of(ctx.q)
    mid, half = const(_CODE_LIMIT_MID, ctx.q), const(_CODE_LIMIT_HALF, ctx.q)
    return (xp.maximum(0.0, mid - half - ctx.q) + xp.maximum(0.0, ctx.q - mid - half)).sum(axis=-1)


TERMS = {
    f.__name__: f
    for f in (
        transition_joint_distance,
        transition_height_distance,
        transition_gravity_distance,
        transition_gravity_angle,
        safety_contact_force_z,
        safety_net_force_z,
        safety_yank_z,
        safety_ground_contact,
        safety_ground_contact_peak,
        safety_base_acc,
        safety_base_jerk,
        smooth_torque,
        smooth_action_rate,
        stable_mode_bonus,
        stable_mode_streak,
        standing_orientation,
        standing_height,
        standing_height_wide,
        code_standing_height,
        balance_angular_velocity,
        balance_front_feet_contact,
        balance_hind_feet_air,
        balance_hind_feet_unloaded,
        balance_com_speed,
        balance_capture_point,
        code_orientation,
        code_height,
        code_joint_pose,
        code_foot_height,
        mode_at_rest,
        code_collision,
        code_net_force,
        code_yank,
        code_joint_limits,
    )
}
