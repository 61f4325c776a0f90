"""Scenario distributions: what the paper specifies, checked with MuJoCo's own collision detection."""

import mujoco
import numpy as np
import pytest

from gyf.sim.batch_sim import SimCfg
from gyf.sim.command import PDCommand
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.kinematics import Kinematics
from gyf.tasks.modes import STANDING, STANDING_STRAIGHT
from gyf.tasks.observations import projected_gravity
from gyf.tasks.scenarios import SCENARIOS, get_scenario
from gyf.tasks.starts import sample_near_standing, sample_rising, sample_rolling


def contacts_with_ground(kin, qpos, dz=0.0):
    d = mujoco.MjData(kin.model)
    d.qpos[:] = qpos
    d.qpos[2] += dz
    mujoco.mj_forward(kin.model, d)
    m = kin.model
    ground = {g for g in range(m.ngeom) if m.geom(g).name in ("floor", "stage")}
    return sum(bool(ground & {c.geom1, c.geom2}) for c in d.contact[: d.ncon])


def test_drop_lowest_point_is_0_1_m_above_ground():
    sc = get_scenario("drop")
    kin = Kinematics(sc.scene)
    st = sc.sample(kin, np.random.default_rng(0), 20)
    np.testing.assert_allclose(st.qvel, 0.0)
    for qpos in st.qpos:
        assert contacts_with_ground(kin, qpos, -0.0995) == 0
        assert contacts_with_ground(kin, qpos, -0.1005) > 0


def test_drop_orientations_cover_the_sphere():
    sc = get_scenario("drop")
    st = sc.sample(Kinematics(sc.scene), np.random.default_rng(1), 400)
    gz = projected_gravity(st.qpos[:, 3:7])[:, 2]
    # Uniform orientations make g_z uniform on [-1, 1]: mean 0, variance 1/3.
    assert abs(gz.mean()) < 0.1
    assert gz.var() == pytest.approx(1 / 3, abs=0.05)


def run_working_phase(name, k, seed):
    """Step a scenario's env through its working phase with PD holding the start pose."""
    env = FallEnv(get_scenario(name), EnvCfg(SimCfg(num_envs=k)), seed=seed)
    env.reset()
    hold = PDCommand(env.initial_q_target.copy(), np.ones(k))
    for _ in range(env.disturbance_step - 1):
        env.step(hold)
    before = env.sim.qvel[:, :3].copy(), env.sim.qpos.copy()
    env.step(hold)
    return env, hold, before


def test_ball_is_launched_at_the_standing_robot_after_the_working_phase():
    env, _, (_, qpos_before) = run_working_phase("ball", 40, seed=2)
    s = env.sim
    assert env.disturbance_step == 50  # 1 s at 50 Hz
    a, v = s.ball_qpos_adr, s.ball_qvel_adr
    vel = s.qvel[:, v : v + 3]
    speed = np.linalg.norm(vel, axis=1)
    assert speed.min() >= 1.0 and speed.max() <= 5.0 and speed.max() - speed.min() > 2.5
    assert (vel[:, 2] == 0.0).all()  # horizontal
    assert (qpos_before[:, a + 2] > 5.0).all()  # parked until then
    for i in range(40):
        com = env.kin.robot_com(s.qpos[i])
        to_robot = com - s.qpos[i, a : a + 3]
        assert np.linalg.norm(to_robot) == pytest.approx(0.40)
        assert to_robot @ vel[i] / (np.linalg.norm(to_robot) * speed[i]) == pytest.approx(1.0, abs=1e-9)
    assert not env.active.any() and not env.ball_gone.any()


def test_ball3_flies_at_exactly_3_m_s():
    env, _, _ = run_working_phase("ball3", 4, seed=0)
    v = env.sim.ball_qvel_adr
    np.testing.assert_allclose(np.linalg.norm(env.sim.qvel[:, v : v + 3], axis=1), 3.0)


def test_stage_robot_stands_on_hind_feet_at_the_0_4_m_edge():
    sc = get_scenario("stage")
    kin = Kinematics(sc.scene)
    st = sc.sample(kin, np.random.default_rng(3), 20)
    for qpos in st.qpos:
        feet = kin.hind_feet_pos(qpos)
        assert -0.0301 <= feet[:, 0].max() <= 0.0  # both on the stage, the nearer at most 3 cm from the edge
        assert feet[:, 2].min() > 0.4
        assert contacts_with_ground(kin, qpos) == 0
        assert contacts_with_ground(kin, qpos, -0.0015) > 0  # 1 mm above the stage top
    g = projected_gravity(st.qpos[:, 3:7])
    assert (g[:, 0] < -0.99).all()  # nose up


def test_stage_starts_moving_towards_the_drop_and_hands_over_at_once():
    sc = get_scenario("stage")
    st = sc.sample(Kinematics(sc.scene), np.random.default_rng(3), 200)
    assert (st.qvel[:, 0] >= 0.5).all() and (st.qvel[:, 0] <= 1.5).all()  # the 0.5-1.5 m/s push, +x
    assert st.qvel[:, 0].min() < 0.6 and st.qvel[:, 0].max() > 1.4
    np.testing.assert_array_equal(st.qvel[:, 1:], 0.0)  # the whole robot translates, nothing spins
    env = FallEnv(sc, EnvCfg(SimCfg(num_envs=4)), seed=3)
    env.reset()
    assert env.active.all() and env.disturbance_step == 0


def test_training_starts_near_modes_launch_side_balls():
    for name, gz_sign in (("train_regular", -1), ("train_reversed", 1)):
        sc = get_scenario(name)
        kin = Kinematics(sc.scene)
        st = sc.sample(kin, np.random.default_rng(4), 30)
        gz = projected_gravity(st.qpos[:, 3:7])[:, 2]
        assert (np.sign(gz) == gz_sign).all() and (np.abs(gz) > np.cos(0.3) - 1e-9).all()
        v = kin.model.joint("ball_free").dofadr[0]
        speed = np.linalg.norm(st.qvel[:, v : v + 3], axis=1)
        assert speed.max() <= 5.0


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_every_scenario_samples_finite_states(name):
    sc = get_scenario(name)
    st = sc.sample(Kinematics(sc.scene), np.random.default_rng(5), 8)
    assert np.isfinite(st.qpos).all() and np.isfinite(st.qvel).all()
    np.testing.assert_allclose(np.linalg.norm(st.qpos[:, 3:7], axis=1), 1.0)


def test_rising_and_rolling_starts_span_the_path_between_modes():
    kin = Kinematics(get_scenario("standup").scene)
    up = sample_rising(kin, np.random.default_rng(6), 200)
    g = projected_gravity(up.qpos[:, 3:7])
    # Pitched nose-up 0-90 deg: g moves from -z (regular) to -x (standing), never sideways.
    assert (g[:, 0] <= 1e-9).all() and (g[:, 2] <= 1e-9).all() and np.abs(g[:, 1]).max() < 1e-9
    assert g[:, 0].min() < -0.95 and g[:, 2].min() < -0.95
    over = sample_rolling(kin, np.random.default_rng(7), 200)
    gz = projected_gravity(over.qpos[:, 3:7])[:, 2]
    assert gz.max() > 0.95 and gz.min() < -0.4 and gz.min() >= np.cos(2 * np.pi / 3) - 1e-9
    for st in (up, over):
        for qpos in st.qpos[:10]:
            assert contacts_with_ground(kin, qpos) == 0 and contacts_with_ground(kin, qpos, -0.0015) > 0


def test_straight_standing_starts_stand_in_the_straight_stance_on_the_hind_feet():
    sc = get_scenario("train_standing_straight")
    kin = Kinematics(sc.scene)
    st = sample_near_standing(kin, np.random.default_rng(8), 50, STANDING_STRAIGHT)
    hind_calves = st.qpos[:, 7:][:, [8, 11]]
    assert np.abs(hind_calves - (-1.0)).max() <= 0.1 + 1e-12  # the crouch has them at -1.9
    for qpos in st.qpos[:10]:
        assert contacts_with_ground(kin, qpos) == 0 and contacts_with_ground(kin, qpos, -0.0015) > 0
    mix = sc.sample(kin, np.random.default_rng(9), 200)
    standing = projected_gravity(mix.qpos[:, 3:7])[:, 0] < -0.9  # 2/5 already up
    assert 0.3 < standing.mean() < 0.55
    assert np.abs(mix.qpos[standing][:, 7:][:, [8, 11]] + 1.0).max() < 0.2
    balance = get_scenario("train_standing_balance").sample(kin, np.random.default_rng(9), 50)
    assert (projected_gravity(balance.qpos[:, 3:7])[:, 0] < -0.99).all()  # tilt <= 0.1 rad: cos 0.1 = 0.995
    assert np.abs(balance.qpos[:, 7:][:, [8, 11]] + 1.0).max() <= 0.1 + 1e-12
    nudged = get_scenario("train_standing_nudged").sample(kin, np.random.default_rng(9), 200)
    up = projected_gravity(nudged.qpos[:, 3:7])[:, 0] < -0.9
    assert 0.3 < up.mean() < 0.55
    v = nudged.qvel[:, 0:2]
    assert np.abs(v[up]).max() <= 0.3 and np.abs(v[up]).max() > 0.25 and (v[up, 0] < -0.1).any()
    assert (v[~up] == 0).all() and (nudged.qvel[:, 2:] == 0).all()  # only the standing starts move


def test_train_plus_adds_standing_falls_to_the_paper_mix():
    """1/5 of train_plus starts on the hind feet (g along -x; train_standing_falls: 1/2), half pushed in the air, half struck."""
    for name, struck, share in (
        ("train_plus", True, 0.2),
        ("train_plus_noball", False, 0.2),
        ("train_standing_falls", True, 0.5),
    ):
        sc = get_scenario(name)
        kin = Kinematics(sc.scene)
        st = sc.sample(kin, np.random.default_rng(8), 2000)
        upright = projected_gravity(st.qpos[:, 3:7])[:, 0] < -np.cos(0.1) + 1e-9
        standing = upright & (np.abs(st.qpos[:, 7:19] - STANDING.q) <= 0.1 + 1e-9).all(axis=1)
        assert abs(standing.mean() - share) < 0.03
        v = kin.model.joint("ball_free").dofadr[0]
        ball_speed = np.linalg.norm(st.qvel[standing, v : v + 3], axis=1)
        base_speed = np.linalg.norm(st.qvel[standing, 0:3], axis=1)
        pushed = base_speed > 0
        assert 0.4 < pushed.mean() < 0.6
        assert base_speed[pushed].min() >= 0.5 and base_speed[pushed].max() <= 1.5
        if struck:
            assert (ball_speed[~pushed] >= 1.0).all() and (ball_speed[~pushed] <= 5.0).all()
            assert (ball_speed[pushed] == 0).all()
        else:
            assert (ball_speed == 0).all()


def test_drop_code_starts_near_upright_nose_up_with_the_code_joint_spread():
    kin = Kinematics(get_scenario("drop_code").scene)
    st = get_scenario("drop_code").sample(kin, np.random.default_rng(3), 200)
    g = projected_gravity(st.qpos[:, 3:7])
    # pitch -90 deg +- 1.2 rad, roll +-1.2 rad: the trunk's forward axis points up (g_x < 0) in every start
    assert (g[:, 0] < -(np.cos(1.2) ** 2) + 1e-9).all() and g[:, 0].min() < -0.99
    q = st.qpos[:, 7:19].reshape(-1, 4, 3)
    np.testing.assert_array_equal(q[:, :, 0], 0.0)  # hips stay at q_avg's 0
    assert (q[:, :, 1] >= 0.5 * 2.4708 - 1e-9).all() and (q[:, :, 1] <= 1.5 * 2.4708 + 1e-9).all()
    assert q[:, :, 1].std() > 0.3
    np.testing.assert_allclose([kin.lowest_point(x) for x in st.qpos[:20]], 0.1, atol=1e-9)
    np.testing.assert_array_equal(st.qvel, 0.0)


def test_train_code_strikes_only_the_crouched_half_with_the_code_launch():
    sc = get_scenario("train_code")
    env = FallEnv(sc, EnvCfg(SimCfg(num_envs=64)), seed=2)
    env.reset()
    # Crouched: level, 0.268 m up or lifted until the feet clear the floor; the falls start near upright.
    crouched = (env.sim.qpos[:, 2] < 0.36) & (np.abs(projected_gravity(env.sim.qpos[:, 3:7])[:, 2]) > 0.99)
    np.testing.assert_array_equal(env.strike, crouched)
    assert 0.3 < env.strike.mean() < 0.7
    hold = PDCommand(env.sim.last_action.copy(), np.ones(64))
    for _ in range(env.disturbance_step):
        env.step(hold)
    v = env.sim.ball_qvel_adr
    struck = ~env.ball_gone
    np.testing.assert_array_equal(struck, env.strike)
    vel = env.sim.qvel[struck, v : v + 3]
    assert (np.abs(vel[:, :2]) >= 1.0).all() and (np.abs(vel[:, :2]) <= 5.0).all()
    np.testing.assert_allclose(vel[:, 2], 0.0)
    assert env.sim.model.geom("ball").size[0] == pytest.approx(0.17)


def test_train_code_plus_gives_drops_and_ledge_falls_their_shares_and_strikes_only_the_crouched():
    sc = get_scenario("train_code_plus")
    kin = Kinematics(sc.scene)
    st = sc.sample(kin, np.random.default_rng(4), 600)
    g = projected_gravity(st.qpos[:, 3:7])
    lin, ang = st.qvel[:, 0:3], st.qvel[:, 3:6]
    crouched = (np.abs(g[:, 2]) > 0.99) & (st.qpos[:, 2] < 0.36) & (np.abs(st.qvel).max(axis=1) == 0.0)
    speed = np.linalg.norm(lin[:, :2], axis=1)
    # On the hind feet, moving horizontally at the stage's push speed, not turning.
    pushed = (g[:, 0] < -0.98) & (speed >= 0.5) & (speed <= 1.5) & (lin[:, 2] == 0.0) & (np.abs(ang).max(axis=1) == 0.0)
    tumbling = np.abs(ang).max(axis=1) > 0.0  # train_air's random spin
    at_rest = np.abs(st.qvel).max(axis=1) == 0.0
    falling = at_rest & ~crouched & (g[:, 0] < 0.0)  # the code's near-upright falls, nose up
    np.testing.assert_array_equal(crouched | pushed | tumbling | falling, True)
    assert not (crouched & falling).any() and not (pushed & tumbling).any()
    # 600 draws: a share p is off by more than 4 standard errors with probability < 1e-4.
    for kind, share in ((crouched, 0.35), (falling, 0.35), (tumbling, 0.15), (pushed, 0.15)):
        assert abs(kind.mean() - share) < 4 * np.sqrt(share * (1 - share) / 600)
    np.testing.assert_array_equal(st.strike, crouched)


def test_train_code_noball_starts_all_fall_near_upright_in_the_air_unstruck():
    sc = get_scenario("train_code_noball")
    kin = Kinematics(sc.scene)
    st = sc.sample(kin, np.random.default_rng(4), 300)
    g = projected_gravity(st.qpos[:, 3:7])
    assert (np.abs(st.qvel).max(axis=1) == 0.0).all()  # released at rest
    assert (g[:, 0] < 0.0).all()  # nose up: pitch -90 deg +- 69 deg puts the body x axis above level
    # The code's 0.6 cos(offset) + U(0, 0.15) m, lifted to clear the floor by 1 cm where needed.
    assert min(kin.lowest_point(q) for q in st.qpos) >= 0.01 - 1e-9
    assert not st.strike.any()


def test_train_code_drops_gives_each_kind_of_start_its_share_and_strikes_only_the_crouched():
    from gyf.tasks.modes import REGULAR

    sc = get_scenario("train_code_drops")
    kin = Kinematics(sc.scene)
    st = sc.sample(kin, np.random.default_rng(6), 600)
    g = projected_gravity(st.qpos[:, 3:7])
    at_rest = np.abs(st.qvel).max(axis=1) == 0.0
    speed = np.linalg.norm(st.qvel[:, :2], axis=1)
    pushed = (g[:, 0] < -0.98) & (speed >= 0.5) & (speed <= 1.5)
    hips_zero = (st.qpos[:, 7:19][:, [0, 3, 6, 9]] == 0.0).all(axis=1)  # the code's starts keep the hips at 0
    dropped = at_rest & ~hips_zero
    crouched = at_rest & hips_zero & (np.abs(g[:, 2]) > 0.99) & (st.qpos[:, 2] < 0.36)
    falling = at_rest & hips_zero & (g[:, 0] < 0.0)
    np.testing.assert_array_equal(pushed | dropped | crouched | falling, True)
    assert not (crouched & falling).any() and not (pushed & at_rest).any()
    for kind, share in ((falling, 0.25), (crouched, 0.35), (dropped, 0.25), (pushed, 0.15)):
        assert abs(kind.mean() - share) < 4 * np.sqrt(share * (1 - share) / 600)
    np.testing.assert_array_equal(st.strike, crouched)
    # The drops: about the regular pose, lowest point 0.05-0.4 m up, and at every orientation (both
    # upside down and upright among them).
    assert np.abs(st.qpos[dropped, 7:19] - REGULAR.q).max() <= 0.2 + 1e-12
    low = np.array([kin.lowest_point(q) for q in st.qpos[dropped]])
    assert low.min() >= 0.05 - 1e-9 and low.max() <= 0.4 + 1e-9
    assert g[dropped, 2].min() < -0.9 and g[dropped, 2].max() > 0.9


def test_a_higher_stage_puts_the_robot_on_its_top():
    import dataclasses

    sc = get_scenario("stage")
    high = dataclasses.replace(sc, scene=dataclasses.replace(sc.scene, stage_height_m=0.8))
    kin = Kinematics(high.scene)
    st = high.sample(kin, np.random.default_rng(0), 3)
    for q in st.qpos:
        assert abs(kin.lowest_point(q) - 0.801) < 1e-9  # 1 mm above the 0.8 m stage


def test_a_drop_onto_a_slope_starts_0_1_m_above_the_tilted_floor():
    import dataclasses

    sc = get_scenario("drop")
    sloped = dataclasses.replace(sc, scene=dataclasses.replace(sc.scene, floor_slope_deg=20.0))
    kin = Kinematics(sloped.scene)
    n = np.array(sloped.scene.floor_normal)
    np.testing.assert_allclose(n, [np.sin(np.radians(20.0)), 0.0, np.cos(np.radians(20.0))])
    st = sloped.sample(kin, np.random.default_rng(1), 5)
    for q in st.qpos:
        assert abs(kin.lowest_point(q, n) - 0.1) < 1e-9
        # MuJoCo's own collision detection: clear of the slope, and touching it 0.11 m further along -n.
        assert contacts_with_ground(kin, q) == 0
        assert contacts_with_ground(kin, q, dz=-0.11 / n[2]) > 0


def test_train_code_drops_noball_is_train_code_drops_unstruck():
    drops, noball = get_scenario("train_code_drops"), get_scenario("train_code_drops_noball")
    kin = Kinematics(drops.scene)
    a = drops.sample(kin, np.random.default_rng(6), 200)
    b = noball.sample(kin, np.random.default_rng(6), 200)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    np.testing.assert_array_equal(a.qvel, b.qvel)
    assert a.strike.sum() > 40 and not b.strike.any()  # 0.35 of 200 crouched starts struck in one, none in the other
