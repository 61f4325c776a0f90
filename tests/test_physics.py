"""Physics facts the simulation must reproduce."""

import numpy as np
import pytest

from gyf.errors import ConfigError
from gyf.robot import go1_constants as c
from gyf.robot.go1_model import PHYSICS_DT_S, SceneCfg
from gyf.sim.batch_sim import BatchSim, SimCfg
from gyf.sim.physics import jerk_magnitude, kinematic_acc
from gyf.sim.randomization import RandomizationCfg, apply_randomization
from gyf.tasks.modes import REGULAR, REVERSED, Mode, classify_modes
from gyf.tasks.observations import FOOT_CONTACT_THRESHOLD_N, projected_gravity


def start(sim, z, nominal, qvel=None):
    n = sim.n
    qpos = np.tile(sim.model.qpos0, (n, 1))
    qpos[:, 2] = z
    qpos[:, 3:7] = nominal.quat_wxyz
    qpos[:, 7:19] = nominal.q
    sim.set_state(np.arange(n), qpos, np.zeros((n, sim.model.nv)) if qvel is None else qvel, np.tile(nominal.q, (n, 1)))


def hold(sim, q, steps):
    rec = None
    for _ in range(steps):
        rec = sim.step(np.tile(q, (sim.n, 1)))
    return rec


def test_free_fall_has_acceleration_g_and_zero_jerk():
    sim = BatchSim(SimCfg(num_envs=2))
    start(sim, 1.5, REGULAR)
    accs = []
    for _ in range(10):  # 0.2 s, still 1.3 m above ground
        accs.append(kinematic_acc(sim.step(np.tile(REGULAR.q, (2, 1))).base_acc_w))
    acc = np.concatenate(accs, axis=1)  # (2, 40, 3)
    np.testing.assert_allclose(acc[..., 2], -9.81, atol=1e-6)
    np.testing.assert_allclose(acc[..., :2], 0.0, atol=1e-6)
    jerk = jerk_magnitude(acc[:, 1:], acc[:, 0], PHYSICS_DT_S)
    assert jerk.max() < 1e-3


@pytest.mark.parametrize("nominal,mode", [(REGULAR, Mode.REGULAR), (REVERSED, Mode.REVERSED)])
def test_pd_holds_flat_mode_pose_at_its_height(nominal, mode):
    sim = BatchSim(SimCfg(num_envs=2))
    start(sim, nominal.height_m + 0.06, nominal)
    rec = hold(sim, nominal.q, 150)  # 3 s
    h = sim.qpos[:, 2]
    np.testing.assert_allclose(h, nominal.height_m, atol=0.015)
    g = projected_gravity(sim.qpos[:, 3:7])
    np.testing.assert_allclose(g, np.tile(nominal.gravity_b, (2, 1)), atol=0.05)
    contact = np.linalg.norm(rec.contact_w[:, -1, sim.foot_body_ids], axis=-1)
    # The feet carry the whole weight (12.744 kg) and nothing else touches.
    vertical = rec.contact_w[:, -1, sim.foot_body_ids, 2].sum(axis=1)
    np.testing.assert_allclose(vertical, 12.744 * 9.81, rtol=0.01)
    non_foot = np.linalg.norm(rec.contact_w[:, -1, sim.non_foot_body_ids], axis=-1).sum(axis=1)
    assert non_foot.max() < 1e-6
    modes = classify_modes(h, g, sim.qvel[:, :3], sim.qvel[:, 3:6], contact > FOOT_CONTACT_THRESHOLD_N)
    assert (modes == mode).all()


def test_torque_is_clamped_at_the_motor_limits():
    sim = BatchSim(SimCfg(num_envs=1, action_delay_s=0.0))
    start(sim, 1.0, REGULAR)
    sim.qpos[0, 7:10] = [-0.8, 0.0, -2.8]
    sim.batch.forward()
    target = REGULAR.q.copy()
    target[[0, 1, 2]] = [0.863, 4.5, -0.888]  # Kp * error = 33, 90, 38 N·m: beyond every limit
    rec = sim.step(target[None])
    tau = rec.torque[0, 0]
    np.testing.assert_allclose(np.abs(tau[:3]), c.TORQUE_LIMITS_NM[:3], rtol=1e-9)


def test_damping_mode_torque_is_minus_kd_times_velocity():
    sim = BatchSim(SimCfg(num_envs=1, action_delay_s=0.0))  # no delay: the switch acts at once
    qvel = np.zeros((1, sim.model.nv))
    qvel[0, 6:18] = np.linspace(-2, 2, 12)
    start(sim, 1.0, REGULAR, qvel)
    rec = sim.step(np.zeros((1, 12)), kp_scale=np.zeros(1))
    # First substep: torque from the initial velocities, Kp = 0 whatever the target.
    np.testing.assert_allclose(rec.torque[0, 0], -0.5 * qvel[0, 6:18], rtol=1e-9)


def test_action_delay_of_20_ms_applies_the_previous_action():
    sim = BatchSim(SimCfg(num_envs=1, action_delay_s=0.02))
    start(sim, 1.0, REGULAR)
    q_new = REGULAR.q + 0.3
    rec1 = sim.step(q_new[None])
    # During the first step the motors still track the old target: ctrl is still REGULAR.q.
    np.testing.assert_allclose(sim.ctrl[0], REGULAR.q)
    rec2 = sim.step(q_new[None])
    np.testing.assert_allclose(sim.ctrl[0], np.clip(q_new, c.JOINT_LOWER_RAD, c.JOINT_UPPER_RAD))
    assert np.abs(rec2.torque).max() > np.abs(rec1.torque).max()


def test_half_step_delay_switches_target_mid_step():
    """10 ms delay: the step's first two substeps still track the old target, the last two the new one."""
    sim = BatchSim(SimCfg(num_envs=1, action_delay_s=0.01))
    np.testing.assert_array_equal(sim._ctrl_slot, [1, 1, 0, 0])
    start(sim, 1.0, REGULAR)
    target = REGULAR.q.copy()
    target[0] += 0.3  # the FR hip: 20 N·m/rad x 0.3 rad = 6 N·m once it applies
    rec = sim.step(target[None])
    hip = rec.torque[0, :, 0]
    assert np.abs(hip[:2]).max() < 0.5 and (hip[2:] > 5.0).all()


def test_unstable_simulation_is_detected():
    sim = BatchSim(SimCfg(num_envs=3))
    start(sim, 0.5, REGULAR)
    sim.qvel[1, 0] = np.nan
    rec = sim.step(np.tile(REGULAR.q, (3, 1)))
    assert rec.unstable.tolist() == [False, True, False]


def test_restitution_randomization_sets_the_bounce():
    """A ball thrown at the ground rebounds more the higher the drawn restitution.

    MuJoCo's discrete soft contact adds about 0.15 of rebound at the 5 ms step:
    measured e = 0.15 / 0.42 / 0.65 for drawn 0 / 0.3 / 0.6 (docs/simulation.md).
    """
    sim = BatchSim(SimCfg(num_envs=3), SceneCfg(ball=True))
    for i, e in enumerate([0.0, 0.3, 0.6]):
        apply_randomization(sim, np.array([i]), RandomizationCfg(restitution=(e, e)), np.random.default_rng(0))
    start(sim, 2.0, REGULAR)  # robot high above, out of the way
    a, v = sim.ball_qpos_adr, sim.ball_qvel_adr
    sim.qpos[:, a : a + 3] = (1.0, 1.0, 0.1005)
    sim.qvel[:, v + 2] = -2.0
    sim.batch.forward()
    peak_up = np.zeros(3)
    for _ in range(10):
        sim.step(np.tile(REGULAR.q, (3, 1)))
        peak_up = np.maximum(peak_up, sim.qvel[:, v + 2])
    e_measured = peak_up / 2.0
    np.testing.assert_allclose(e_measured, [0.148, 0.42, 0.654], atol=0.02)


def test_damping_switch_waits_for_the_action_delay():
    sim = BatchSim(SimCfg(num_envs=1, action_delay_s=0.02))
    start(sim, 1.0, REGULAR)
    target = REGULAR.q + 0.2
    first = sim.step(target[None], kp_scale=np.zeros(1))
    # Still the previous step's PD (Kp 20) towards the previous target (REGULAR.q).
    assert np.abs(first.torque[0, 0]).max() == pytest.approx(0.0, abs=1e-9)  # at rest on target
    sim.qvel[0, 6:18] = 1.0
    sim.batch.forward()
    second = sim.step(target[None], kp_scale=np.zeros(1))
    np.testing.assert_allclose(second.torque[0, 0], -0.5 * np.ones(12), rtol=1e-6)


def test_ground_contact_sensor_carries_the_weight_of_a_robot_on_its_back():
    sim = BatchSim(SimCfg(num_envs=1))
    qpos = sim.model.qpos0.copy()[None]
    qpos[0, 2] = 0.2
    qpos[0, 3:7] = (0.0, 1.0, 0.0, 0.0)  # upside down: feet in the air, the back on the floor
    qpos[0, 7:19] = REGULAR.q
    sim.set_state(np.arange(1), qpos, np.zeros((1, sim.model.nv)), REGULAR.q[None])
    rec = hold(sim, REGULAR.q, 100)  # 2 s to settle
    ground = rec.ground_contact_w[0, -1]  # (B, 3): the force each body exerts on the ground
    np.testing.assert_allclose(ground[:, 2].sum(), -12.744 * 9.81, rtol=0.01)
    # Nothing but the ground touches: the sensor agrees with MuJoCo's total on each body.
    np.testing.assert_allclose(-ground, rec.contact_w[0, -1, sim.sensed_body_ids], atol=1e-6)
    assert np.abs(rec.contact_w[0, -1, sim.foot_body_ids]).max() < 1e-9


def test_the_ball_blow_is_a_contact_but_not_a_ground_contact():
    sim = BatchSim(SimCfg(num_envs=1), SceneCfg(ball=True))
    start(sim, REGULAR.height_m + 0.01, REGULAR)
    hold(sim, REGULAR.q, 25)  # settle on the feet
    trunk = sim.qpos[0, :3].copy()
    sim.launch_ball(np.arange(1), (trunk + [0.0, 0.4, 0.0])[None], np.array([[0.0, -4.0, 0.0]]))
    hit = None
    for _ in range(10):
        rec = sim.step(np.tile(REGULAR.q, (1, 1)))
        ball_on_trunk = np.linalg.norm(rec.contact_w[0, :, sim.trunk_id], axis=-1)
        if ball_on_trunk.max() > 100.0:
            hit = rec
            break
    assert hit is not None, "the ball never hit the trunk"
    np.testing.assert_allclose(hit.ground_contact_w[0], 0.0, atol=1e-9)


def test_sparse_and_dense_jacobians_step_the_same_physics():
    """Training's sparse layout solves the same equations as evaluation's dense one."""
    states = []
    for jacobian in ("dense", "sparse"):
        sim = BatchSim(SimCfg(num_envs=3, jacobian=jacobian), SceneCfg(ball=True))
        qvel = np.zeros((3, sim.model.nv))
        qvel[:, 3] = (-3.0, 0.0, 3.0)
        qvel[:, 2] = -1.0
        # Upside down with the legs up: the back lands, with or without a roll.
        start(sim, 0.3, REVERSED, qvel)
        contact = np.stack([hold(sim, REGULAR.q, 1).contact_w for _ in range(15)], axis=1)  # 0.3 s
        states.append((sim.qpos.copy(), contact))
        assert np.abs(contact[..., sim.non_foot_body_ids, 2]).max() > 50.0  # the trunk or legs hit the ground
    np.testing.assert_allclose(states[0][0], states[1][0], atol=1e-8)
    np.testing.assert_allclose(states[0][1], states[1][1], atol=1e-4)


def test_unknown_jacobian_layout_is_refused():
    with pytest.raises(ConfigError, match="jacobian must be one of"):
        SimCfg(num_envs=1, jacobian="banded")


def test_training_contact_model_lands_the_robot_where_evaluation_does():
    """impratio 10 (training) against 100 (evaluation): a different solution, the same landing within 1 cm."""
    states = []
    for impratio in (100.0, 10.0):
        sim = BatchSim(SimCfg(num_envs=3, impratio=impratio))
        assert sim.model.opt.impratio == impratio
        qvel = np.zeros((3, sim.model.nv))
        qvel[:, 3] = (-3.0, 0.0, 3.0)
        qvel[:, 2] = -1.0
        start(sim, 0.3, REVERSED, qvel)
        for _ in range(25):  # 0.5 s: landing, and a roll for the spun starts
            hold(sim, REGULAR.q, 1)
        states.append(sim.qpos[:, :3].copy())
    gap = np.linalg.norm(states[0] - states[1], axis=1)
    assert gap.max() > 1e-6  # the contact model did change
    assert gap.max() < 0.01


def test_non_positive_impratio_is_refused():
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ConfigError, match="impratio must be a positive number"):
            SimCfg(num_envs=1, impratio=bad)


@pytest.mark.parametrize(
    "kwargs,field",
    [({"num_envs": 0}, "num_envs"), ({"action_delay_s": 0.013}, "action_delay_s"), ({"nthread": 0}, "nthread")],
)
def test_a_simulation_config_refuses_values_out_of_range(kwargs, field):
    with pytest.raises(ConfigError) as e:
        SimCfg(**kwargs)
    assert e.value.owner is SimCfg and e.value.field == field


@pytest.mark.parametrize("impratio", [10.0, 100.0])
def test_a_kp_20_stance_holds_its_place_under_both_contact_models(impratio):
    """Holding the regular or reversed pose for 5 s, the trunk drifts under 2 cm (impratio 1: 3 cm)."""
    for nominal in (REGULAR, REVERSED):
        sim = BatchSim(SimCfg(num_envs=1, impratio=impratio, nthread=1))
        start(sim, nominal.height_m + 0.005, nominal)
        hold(sim, nominal.q, 25)  # 0.5 s to land
        settled = sim.qpos[0, :2].copy()
        hold(sim, nominal.q, 250)
        assert np.linalg.norm(sim.qpos[0, :2] - settled) < 0.02


def test_targets_past_the_joint_range_reach_the_motors():
    """A calf target 0.5 rad past its upper limit: Kp 20 pushes with 20 x (target - q), not 20 x (limit - q)."""
    sim = BatchSim(SimCfg(num_envs=1, action_delay_s=0.0))
    start(sim, 1.0, REGULAR)
    sim.qpos[0, 9] = -1.5
    sim.batch.forward()
    target = REGULAR.q.copy()
    target[2] = c.CALF_RANGE_RAD[1] + 0.5  # -0.388 rad
    rec = sim.step(target[None])
    np.testing.assert_allclose(rec.torque[0, 0, 2], 20.0 * (target[2] + 1.5), rtol=1e-6)  # 22.2, not 12.2 N·m
    np.testing.assert_allclose(sim.last_action[0, 2], target[2])


def test_code_damping_torque_is_minus_40_times_velocity():
    sim = BatchSim(SimCfg(num_envs=1, action_delay_s=0.0))
    qvel = np.zeros((1, sim.model.nv))
    qvel[0, 6:18] = np.linspace(-0.5, 0.5, 12)  # |40 qdot| <= 20 N·m: under every limit
    start(sim, 1.0, REGULAR, qvel)
    rec = sim.step(np.zeros((1, 12)), kp_scale=np.zeros(1), kd_scale=np.full(1, 40.0 / c.KD_DEFAULT))
    np.testing.assert_allclose(rec.torque[0, 0], -40.0 * qvel[0, 6:18], rtol=1e-9)
    qdot = sim.qvel[0, 6:18].copy()
    rec = sim.step(np.zeros((1, 12)), kp_scale=np.zeros(1))  # no kd_scale: back to Kd 0.5
    np.testing.assert_allclose(rec.torque[0, 0], -0.5 * qdot, rtol=1e-6, atol=1e-9)


def test_effort_scale_sets_the_motors_torque_limits():
    sim = BatchSim(SimCfg(num_envs=1, action_delay_s=0.0, effort_scale=0.6))
    start(sim, 1.0, REGULAR)
    target = REGULAR.q.copy()
    target[[0, 1, 2]] = [0.863, 4.5, -0.888]  # far from the pose: every one of the three saturates
    sim.qpos[0, 7:10] = [-0.8, 0.0, -2.8]
    sim.batch.forward()
    rec = sim.step(target[None])
    np.testing.assert_allclose(np.abs(rec.torque[0, 0, :3]), 0.6 * c.TORQUE_LIMITS_NM[:3], rtol=1e-9)


def test_scene_fields_set_the_stage_and_the_ball():
    from gyf.robot.go1_model import build_model

    m = build_model(SceneCfg(stage=True, ball=True, stage_height_m=0.7, ball_mass_kg=5.0))
    assert m.geom("stage").size[2] == pytest.approx(0.35) and m.geom("stage").pos[2] == pytest.approx(0.35)
    assert m.body("ball").mass[0] == pytest.approx(5.0)
    with pytest.raises(ConfigError, match="ball_mass_kg must be a positive number"):
        SceneCfg(ball_mass_kg=-1.0)
