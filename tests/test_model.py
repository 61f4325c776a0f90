"""The generated Go1 against its published numbers."""

import mujoco
import numpy as np
import pytest

from gyf.robot import go1_constants as c
from gyf.robot.go1_model import SceneCfg, build_model


def robot_bodies(m):
    root = m.body("trunk").id
    return [i for i in range(m.nbody) if m.body_rootid[i] == root]


def test_total_mass_matches_go1(model):
    mass = model.body_mass[robot_bodies(model)].sum()
    assert mass == pytest.approx(12.744, abs=1e-6)  # 5.204 + 4 * (0.68 + 1.009 + 0.136 + 0.06)
    assert model.body("trunk").mass[0] == pytest.approx(5.204)
    calf_with_foot = model.body("FR_calf").mass[0] + model.body("FR_foot").mass[0]
    assert calf_with_foot == pytest.approx(0.196, abs=0.001)


def _foot_rel_hip(model, q_leg, leg="FR"):
    d = mujoco.MjData(model)
    d.qpos[3:7] = (1, 0, 0, 0)
    d.qpos[7:19] = 0.0
    i = c.LEG_NAMES.index(leg)
    d.qpos[7 + 3 * i : 10 + 3 * i] = q_leg
    mujoco.mj_kinematics(model, d)
    return d.body(f"{leg}_foot").xpos - d.body("trunk").xpos, d.body(f"{leg}_hip").xpos - d.body("trunk").xpos


def test_leg_kinematics_straight_leg(model):
    foot, hip = _foot_rel_hip(model, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(hip, [0.1881, -0.04675, 0.0], atol=1e-9)
    np.testing.assert_allclose(foot, [0.1881, -0.04675 - 0.08, -0.426], atol=1e-9)


def test_leg_kinematics_thigh_forward_swing_moves_foot_back(model):
    # A thigh at +pi/2 points the straight leg backwards along -x.
    foot, _ = _foot_rel_hip(model, [0.0, np.pi / 2, 0.0], leg="FL")
    np.testing.assert_allclose(foot, [0.1881 - 0.426, 0.04675 + 0.08, 0.0], atol=1e-9)


def test_knee_bend_places_foot_by_two_link_geometry(model):
    th, ca = 0.8, -1.5
    foot, hip = _foot_rel_hip(model, [0.0, th, ca], leg="RR")
    L = 0.213
    expected_x = hip[0] - L * (np.sin(th) + np.sin(th + ca))
    expected_z = -L * (np.cos(th) + np.cos(th + ca))
    assert foot[0] == pytest.approx(expected_x, abs=1e-9)
    assert foot[2] == pytest.approx(expected_z, abs=1e-9)


def test_joint_ranges_torque_limits_and_gains(model):
    for j, name in enumerate(c.JOINT_NAMES):
        jnt = model.joint(name)
        np.testing.assert_allclose(jnt.range, [c.JOINT_LOWER_RAD[j], c.JOINT_UPPER_RAD[j]])
        act = model.actuator(j)
        assert act.forcerange[1] == pytest.approx(c.TORQUE_LIMITS_NM[j])
        assert act.gainprm[0] == pytest.approx(20.0)
        assert act.biasprm[1] == pytest.approx(-20.0)
        assert act.biasprm[2] == pytest.approx(-0.5)
    assert c.TORQUE_LIMIT_NM == (23.7, 23.7, 35.55)
    assert model.joint("FR_thigh_joint").range[1] == pytest.approx(4.501)


def test_every_link_can_touch_the_ground_and_feet_are_separate_geoms(model):
    floor = model.geom("floor")
    for g in range(model.ngeom):
        if g == floor.id:
            continue
        collides = (model.geom_contype[g] & floor.conaffinity[0]) or (floor.contype[0] & model.geom_conaffinity[g])
        assert collides, model.geom(g).name
    for name in c.FOOT_NAMES:
        geom = model.geom(name)
        assert geom.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert geom.size[0] == pytest.approx(0.02)
        assert model.body(geom.bodyid[0]).name == name


def test_stage_top_is_0_4_m_and_ball_is_10_kg():
    m = build_model(SceneCfg(stage=True, ball=True))
    stage = m.geom("stage")
    assert stage.pos[2] + stage.size[2] == pytest.approx(0.4)
    assert stage.pos[0] + stage.size[0] == pytest.approx(0.0)  # sharp edge at x = 0
    assert m.body("ball").mass[0] == pytest.approx(10.0)
