"""Scenario distributions: what the paper specifies, checked with MuJoCo's own collision detection."""

import mujoco
import numpy as np
import pytest

from gyf.robot.go1_model import BALL_RADIUS_M, SceneCfg
from gyf.tasks.observations import projected_gravity
from gyf.tasks.scenarios import SCENARIOS, Kinematics, get_scenario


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


def test_ball_speed_in_range_and_aimed_at_the_robot():
    sc = get_scenario("ball")
    kin = Kinematics(sc.scene)
    st = sc.sample(kin, np.random.default_rng(2), 50)
    a = kin.model.joint("ball_free").qposadr[0]
    v = kin.model.joint("ball_free").dofadr[0]
    speed = np.linalg.norm(st.qvel[:, v : v + 3], axis=1)
    assert speed.min() >= 1.0 and speed.max() <= 5.0
    assert speed.max() - speed.min() > 3.0
    for i in range(50):
        com = kin.robot_com(st.qpos[i])
        to_robot = com - st.qpos[i, a : a + 3]
        vel = st.qvel[i, v : v + 3]
        assert vel[2] == 0.0  # horizontal
        cos = to_robot @ vel / (np.linalg.norm(to_robot) * speed[i])
        assert cos == pytest.approx(1.0, abs=1e-9)
        # The ball starts clear of the robot.
        d = mujoco.MjData(kin.model)
        d.qpos[:] = st.qpos[i]
        mujoco.mj_forward(kin.model, d)
        ball = kin.model.geom("ball").id
        assert all(ball not in (c.geom1, c.geom2) for c in d.contact[: d.ncon])
    assert np.linalg.norm(to_robot) > BALL_RADIUS_M


def test_stage_robot_stands_on_hind_feet_at_the_0_4_m_edge():
    sc = get_scenario("stage")
    kin = Kinematics(sc.scene)
    st = sc.sample(kin, np.random.default_rng(3), 20)
    feet_ids = kin.hind_feet
    for qpos in st.qpos:
        feet = kin.hind_feet_mid(qpos)
        assert -0.0301 <= feet[0] <= 0.0  # on the stage, at most 3 cm from the edge
        lowest_foot = kin.data.xpos[feet_ids, 2].min()
        assert lowest_foot == pytest.approx(0.4 + 0.02 + 0.001, abs=1e-9)  # 1 mm above the stage top
        assert contacts_with_ground(kin, qpos) == 0
    # Tipping towards the drop (+x): positive pitch rate about world y.
    assert (st.qvel[:, 0] > 0).all()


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
