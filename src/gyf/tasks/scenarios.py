"""Seeded initial-state distributions: the paper's evaluation scenarios and training starts.

Every scenario draws ``k`` initial states (qpos, qvel, the PD target the delayed
first substeps hold) from a ``numpy`` generator, so a seed fixes a run. The
controller under test takes over at ``handover``: at the start, or (``ball``)
at the ball's first contact, before which the standing pose is held by PD as
the stand-in working policy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Literal

import mujoco
import numpy as np

from gyf.robot import go1_constants as c
from gyf.robot.go1_model import STAGE_HEIGHT_M, SceneCfg, build_model
from gyf.tasks.modes import REGULAR, REVERSED, STANDING, NominalState
from gyf.tasks.observations import quat_rotate_inverse

BALL_START_DISTANCE_M = 0.40  # horizontal distance of the ball centre from the robot's CoM at launch
DROP_CLEARANCE_M = 0.10  # [PAPER] lowest point 0.1 m above the ground
EVAL_HORIZON_S = 3.0


@dataclass
class InitialStates:
    """qpos (k, nq), qvel (k, nv), q_target (k, 12)."""

    qpos: np.ndarray
    qvel: np.ndarray
    q_target: np.ndarray


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (k, 4) wxyz quaternions."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=1,
    )


def axis_angle_quat(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(k, 4) quaternions rotating by angle (k,) about unit axis (3,) or (k, 3)."""
    axis = np.broadcast_to(axis, (len(angle), 3))
    return np.concatenate([np.cos(angle / 2)[:, None], axis * np.sin(angle / 2)[:, None]], axis=1)


def uniform_quat(rng: np.random.Generator, k: int) -> np.ndarray:
    """Orientations uniform on SO(3) (normalized Gaussian 4-vectors), (k, 4) wxyz."""
    q = rng.normal(size=(k, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


_SPHERE, _CAPSULE, _CYLINDER, _BOX = (
    int(t) for t in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_BOX)
)


class Kinematics:
    """Forward kinematics on one scratch MjData, for placing sampled robots."""

    def __init__(self, scene: SceneCfg):
        self.model = build_model(scene)
        self.data = mujoco.MjData(self.model)
        m = self.model
        root = m.body("trunk").id
        self.robot_geoms = np.array([g for g in range(m.ngeom) if m.body_rootid[m.geom_bodyid[g]] == root])
        self.hind_feet = np.array([m.body("RR_foot").id, m.body("RL_foot").id])

    def _forward(self, qpos: np.ndarray) -> None:
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def lowest_point(self, qpos: np.ndarray) -> float:
        """Lowest z of any robot collision geom at qpos (nq,)."""
        self._forward(qpos)
        m, d = self.model, self.data
        low = np.inf
        for g in self.robot_geoms:
            size, pos, rot = m.geom_size[g], d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)
            t = int(m.geom_type[g])
            if t == _SPHERE:
                z = pos[2] - size[0]
            elif t in (_CAPSULE, _CYLINDER):
                half_axis = abs(rot[2, 2]) * size[1]
                radial = size[0] * np.sqrt(max(0.0, 1.0 - rot[2, 2] ** 2))
                z = pos[2] - half_axis - (size[0] if t == _CAPSULE else radial)
            elif t == _BOX:
                z = pos[2] - np.abs(rot[2, :]) @ size[:3]
            else:
                raise ValueError(f"no lowest-point rule for geom type {t}")
            low = min(low, z)
        return float(low)

    def robot_com(self, qpos: np.ndarray) -> np.ndarray:
        self._forward(qpos)
        return self.data.subtree_com[1].copy()

    def hind_feet_mid(self, qpos: np.ndarray) -> np.ndarray:
        self._forward(qpos)
        return self.data.xpos[self.hind_feet].mean(axis=0)


def _base_states(model: mujoco.MjModel, k: int, q: np.ndarray, quat: np.ndarray) -> InitialStates:
    qpos = np.tile(model.qpos0, (k, 1))
    qpos[:, 3:7] = quat
    qpos[:, 7:19] = q
    return InitialStates(qpos=qpos, qvel=np.zeros((k, model.nv)), q_target=np.broadcast_to(q, (k, 12)).copy())


def _rest_on(kin: Kinematics, st: InitialStates, ground_z: float, clearance: float) -> None:
    """Shift each robot vertically so its lowest point is ``clearance`` above ``ground_z``."""
    for i in range(len(st.qpos)):
        st.qpos[i, 2] = 0.0
        st.qpos[i, 2] = ground_z + clearance - kin.lowest_point(st.qpos[i])


def _launch_ball(kin: Kinematics, st: InitialStates, speed: np.ndarray, direction_w: np.ndarray) -> None:
    """Ball centre BALL_START_DISTANCE_M from each robot's CoM, flying at it (gravity-compensated)."""
    a = kin.model.joint("ball_free").qposadr[0]
    v = kin.model.joint("ball_free").dofadr[0]
    for i in range(len(st.qpos)):
        com = kin.robot_com(st.qpos[i])
        st.qpos[i, a : a + 3] = com - direction_w[i] * BALL_START_DISTANCE_M
        st.qpos[i, a + 3 : a + 7] = (1.0, 0.0, 0.0, 0.0)
        st.qvel[i, v : v + 3] = direction_w[i] * speed[i]


def _horizontal_dirs(rng: np.random.Generator, k: int) -> np.ndarray:
    phi = rng.uniform(-np.pi, np.pi, size=k)
    return np.stack([np.cos(phi), np.sin(phi), np.zeros(k)], axis=1)


def _yawed(nominal: NominalState, yaw: np.ndarray) -> np.ndarray:
    return quat_mul(axis_angle_quat(np.array([0.0, 0.0, 1.0]), yaw), np.tile(nominal.quat_wxyz, (len(yaw), 1)))


# --- evaluation scenarios -----------------------------------------------------------


def sample_stage(kin: Kinematics, rng: np.random.Generator, k: int) -> InitialStates:
    """Standing on the hind feet at the stage edge (x = 0), tipping over it.

    Random heading; the robot is tilted 0.1-0.3 rad towards the drop and turns
    towards it at 0.5-1.5 rad/s about its hind feet, which stand 0-3 cm from the edge.
    """
    yaw = rng.uniform(-np.pi, np.pi, size=k)
    tilt = rng.uniform(0.1, 0.3, size=k)
    quat = quat_mul(axis_angle_quat(np.array([0.0, 1.0, 0.0]), tilt), _yawed(STANDING, yaw))
    st = _base_states(kin.model, k, STANDING.q, quat)
    _rest_on(kin, st, STAGE_HEIGHT_M, 0.001)
    omega_w = np.zeros((k, 3))
    omega_w[:, 1] = rng.uniform(0.5, 1.5, size=k)
    edge_gap = rng.uniform(0.0, 0.03, size=k)
    for i in range(k):
        feet = kin.hind_feet_mid(st.qpos[i])
        st.qpos[i, 0] += -edge_gap[i] - feet[0]
        st.qpos[i, 1] -= feet[1]
        pivot = kin.hind_feet_mid(st.qpos[i])
        st.qvel[i, 0:3] = np.cross(omega_w[i], st.qpos[i, 0:3] - pivot)
    st.qvel[:, 3:6] = quat_rotate_inverse(st.qpos[:, 3:7], omega_w)  # free joint: body frame
    return st


def sample_ball(kin: Kinematics, rng: np.random.Generator, k: int) -> InitialStates:
    """Standing on the hind feet; a 10 kg ball at 1-5 m/s from a random horizontal direction."""
    st = _base_states(kin.model, k, STANDING.q, _yawed(STANDING, rng.uniform(-np.pi, np.pi, size=k)))
    _rest_on(kin, st, 0.0, 0.001)
    _launch_ball(kin, st, rng.uniform(1.0, 5.0, size=k), _horizontal_dirs(rng, k))
    return st


def sample_drop(kin: Kinematics, rng: np.random.Generator, k: int) -> InitialStates:
    """Uniformly random orientation, regular joint pose, at rest, lowest point 0.1 m up."""
    st = _base_states(kin.model, k, REGULAR.q, uniform_quat(rng, k))
    _rest_on(kin, st, 0.0, DROP_CLEARANCE_M)
    return st


# --- training distributions (paper, "Training setup") --------------------------------


def sample_train_air(kin: Kinematics, rng: np.random.Generator, k: int) -> InitialStates:
    """Random in the air: random orientation and joints, 0.1-0.6 m up, small random velocity."""
    q = rng.uniform(c.JOINT_LOWER_RAD, c.JOINT_UPPER_RAD, size=(k, 12))
    st = _base_states(kin.model, k, q, uniform_quat(rng, k))
    for i, h in enumerate(rng.uniform(0.1, 0.6, size=k)):
        st.qpos[i, 2] = 0.0
        st.qpos[i, 2] = h - kin.lowest_point(st.qpos[i])
    st.qvel[:, 0:3] = rng.uniform(-1.0, 1.0, size=(k, 3))
    st.qvel[:, 3:6] = rng.uniform(-2.0, 2.0, size=(k, 3))
    return st


def _near_mode(kin: Kinematics, rng: np.random.Generator, k: int, nominal: NominalState, ball: bool) -> InitialStates:
    yaw = rng.uniform(-np.pi, np.pi, size=k)
    tilt_axis = _horizontal_dirs(rng, k)
    tilt = rng.uniform(0.0, 0.3, size=k)
    quat = quat_mul(axis_angle_quat(tilt_axis, tilt), _yawed(nominal, yaw))
    q = np.clip(nominal.q + rng.uniform(-0.2, 0.2, size=(k, 12)), c.JOINT_LOWER_RAD, c.JOINT_UPPER_RAD)
    st = _base_states(kin.model, k, q, quat)
    _rest_on(kin, st, 0.0, 0.01)
    if ball:
        # From the side: along the robot's lateral axis, signed speed in -5..5 m/s.
        side_w = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros(k)], axis=1)
        speed = rng.uniform(-5.0, 5.0, size=k)
        _launch_ball(kin, st, np.abs(speed), side_w * np.sign(speed)[:, None])
    return st


def sample_train_regular(kin, rng, k):
    """Near the regular mode, struck from the side by the 10 kg ball at -5..5 m/s."""
    return _near_mode(kin, rng, k, REGULAR, ball=True)


def sample_train_reversed(kin, rng, k):
    """Near the reversed mode, struck from the side by the 10 kg ball at -5..5 m/s."""
    return _near_mode(kin, rng, k, REVERSED, ball=True)


def _mixture(kin, rng, k, ball: bool) -> InitialStates:
    """Half in the air, a quarter near each flat mode (paper, "Training setup")."""
    kind = rng.choice(3, size=k, p=[0.5, 0.25, 0.25])
    parts = [
        (kind == 0, lambda m: sample_train_air(kin, rng, m)),
        (kind == 1, lambda m: _near_mode(kin, rng, m, REGULAR, ball=ball)),
        (kind == 2, lambda m: _near_mode(kin, rng, m, REVERSED, ball=ball)),
    ]
    out = _base_states(kin.model, k, REGULAR.q, np.tile(REGULAR.quat_wxyz, (k, 1)))
    for mask, draw in parts:
        if mask.any():
            st = draw(int(mask.sum()))
            out.qpos[mask], out.qvel[mask], out.q_target[mask] = st.qpos, st.qvel, st.q_target
    return out


def sample_train(kin, rng, k):
    """The transition controller's training mix: half in the air, a quarter near each flat mode with ball strikes."""
    return _mixture(kin, rng, k, ball=True)


def sample_train_noball(kin, rng, k):
    """The ablation's training mix: the same starts, no ball strikes near the modes."""
    return _mixture(kin, rng, k, ball=False)


@dataclass(frozen=True)
class Scenario:
    name: str
    sample: Callable[[Kinematics, np.random.Generator, int], InitialStates]
    scene: SceneCfg
    handover: Literal["start", "ball_contact"] = "start"
    horizon_s: float = EVAL_HORIZON_S

    @property
    def description(self) -> str:
        return (self.sample.__doc__ or "").strip().splitlines()[0]


_BALL = SceneCfg(ball=True)
SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("stage", sample_stage, SceneCfg(stage=True)),
        Scenario("ball", sample_ball, _BALL, handover="ball_contact"),
        Scenario("drop", sample_drop, SceneCfg()),
        Scenario("train_air", sample_train_air, _BALL),
        Scenario("train_regular", sample_train_regular, _BALL),
        Scenario("train_reversed", sample_train_reversed, _BALL),
        Scenario("train", sample_train, _BALL),
        Scenario("train_noball", sample_train_noball, _BALL),
    )
}
EVAL_SCENARIOS = ("stage", "ball", "drop")


def get_scenario(name: str) -> Scenario:
    if name not in SCENARIOS:
        raise KeyError(f"unknown scenario {name!r} (choose from {', '.join(SCENARIOS)})")
    return SCENARIOS[name]

