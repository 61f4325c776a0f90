"""Seeded initial-state samplers: the starts of the paper's scenarios, the training mixes and fixed poses.

Every sampler draws ``k`` initial states (qpos, qvel, the PD target the delayed first substeps
hold) from a ``numpy`` generator, so a seed fixes a run; ``scenarios.py`` pairs each with what
happens after it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from gyf.robot import go1_constants as c
from gyf.robot.go1_model import STAGE_HEIGHT_M
from gyf.tasks.kinematics import Kinematics, axis_angle_quat, pitched_up_quat, quat_mul, tilted_quat, uniform_quat
from gyf.tasks.modes import REGULAR, REVERSED, STANDING, STANDING_STRAIGHT, NominalState

BALL_START_DISTANCE_M = 0.40  # horizontal distance of the ball centre from the robot's CoM at launch
DROP_CLEARANCE_M = 0.10  # [PAPER] lowest point 0.1 m above the ground
EVAL_HORIZON_S = 3.0
STANDUP_HORIZON_S = 12.0
WORKING_S = 1.0  # the working policy stands this long before the ball
STAGE_PUSH_M_S = (0.5, 1.5)  # speed towards the drop at the start of `stage`
# Each horizontal axis of a nudged standing start's velocity: up to 7 cm of capture-point offset
# on the stance's 0.5 m pendulum (0.3 / sqrt(9.81 / 0.5)), either way.
NUDGE_M_S = 0.3
# Planner data (paper, "Data collection"): the working policy rises (the standing task counts a
# rise within 2 s as a success) and then stands 2 s before the ball; 6 s more leave time for the
# fall, settling and the recovery. A fifth of the rollouts get no ball, so standing is not
# always followed by a fall.
PLANNER_WORKING_S = 4.0
PLANNER_HORIZON_S = 6.0
PLANNER_BALL_PROBABILITY = 0.8


@dataclass
class InitialStates:
    """qpos (k, nq), qvel (k, nv), q_target (k, 12); strike (k,) bool: the scenario's ball
    strike reaches this start (None: every start)."""

    qpos: np.ndarray
    qvel: np.ndarray
    q_target: np.ndarray
    strike: np.ndarray | None = None


def base_states(model: mujoco.MjModel, k: int, q: np.ndarray, quat: np.ndarray) -> InitialStates:
    qpos = np.tile(model.qpos0, (k, 1))
    qpos[:, 3:7] = quat
    qpos[:, 7:19] = q
    return InitialStates(qpos=qpos, qvel=np.zeros((k, model.nv)), q_target=np.broadcast_to(q, (k, 12)).copy())


def rest_on(kin: Kinematics, st: InitialStates, ground_z: float, clearance: float | np.ndarray) -> None:
    """Shift each robot vertically so its lowest point is ``clearance`` (one for all, or (k,) one per
    robot) above ``ground_z`` (a level stage top), or, for ``ground_z`` 0, above the floor, along its
    normal if the floor is tilted."""
    normal = np.array(kin.scene.floor_normal) if ground_z == 0.0 and kin.scene.floor_slope_deg else None
    clear = np.broadcast_to(clearance, (len(st.qpos),))
    for i in range(len(st.qpos)):
        st.qpos[i, 2] = 0.0
        if normal is None:
            st.qpos[i, 2] = ground_z + clear[i] - kin.lowest_point(st.qpos[i])
        else:
            st.qpos[i, 2] = (clear[i] - kin.lowest_point(st.qpos[i], normal)) / normal[2]


def ball_launch(
    kin: Kinematics, qpos: np.ndarray, speed: np.ndarray, direction_w: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Ball start (k, 3) BALL_START_DISTANCE_M from each robot's CoM and velocity (k, 3) flying at it.

    qpos (k, nq) robot states, speed (k,) m/s, direction_w (k, 3) unit horizontal. The ball
    is gravity-compensated, so it flies straight at the CoM.
    """
    com = np.stack([kin.robot_com(q) for q in qpos])
    return com - direction_w * BALL_START_DISTANCE_M, direction_w * speed[:, None]


def _launch_ball(kin: Kinematics, st: InitialStates, speed: np.ndarray, direction_w: np.ndarray) -> None:
    """Ball launched at each start's robot from BALL_START_DISTANCE_M away."""
    a = kin.model.joint("ball_free").qposadr[0]
    v = kin.model.joint("ball_free").dofadr[0]
    pos, vel = ball_launch(kin, st.qpos, speed, direction_w)
    st.qpos[:, a : a + 3] = pos
    st.qpos[:, a + 3 : a + 7] = (1.0, 0.0, 0.0, 0.0)
    st.qvel[:, v : v + 3] = vel


def horizontal_dirs(rng: np.random.Generator, k: int) -> np.ndarray:
    phi = rng.uniform(-np.pi, np.pi, size=k)
    return np.stack([np.cos(phi), np.sin(phi), np.zeros(k)], axis=1)


def _yawed(nominal: NominalState, yaw: np.ndarray) -> np.ndarray:
    return quat_mul(axis_angle_quat(np.array([0.0, 0.0, 1.0]), yaw), np.tile(nominal.quat_wxyz, (len(yaw), 1)))


# --- evaluation scenarios -----------------------------------------------------------


def sample_stage(kin: Kinematics, rng: np.random.Generator, k: int) -> InitialStates:
    """On the hind feet at the edge (x = 0) of the 0.4 m stage, pushed over it at 0.5-1.5 m/s from the start.

    Standing pose with small joint and tilt noise, facing the drop or away from it
    (heading 0 or pi, +-0.2 rad), so that both hind feet stand on the stage, the
    nearer one 0-3 cm from the edge; the whole robot moves towards the drop (+x) at
    STAGE_PUSH_M_S. The push comes at the start, not after a working phase: the working
    policy's own stance differs from the nominal pose, and settling into it walks the
    robot off the edge within a second (docs/simulation.md).
    """
    st = _near_standing(kin, rng, k, ground_z=kin.scene.stage_height_m)
    heading = rng.choice([0.0, np.pi], size=k) + rng.uniform(-0.2, 0.2, size=k)
    turn = axis_angle_quat(np.array([0.0, 0.0, 1.0]), heading)
    st.qpos[:, 3:7] = quat_mul(turn, st.qpos[:, 3:7])
    edge_gap = rng.uniform(0.0, 0.03, size=k)
    for i in range(k):
        feet = kin.hind_feet_pos(st.qpos[i])
        st.qpos[i, 0] += -edge_gap[i] - feet[:, 0].max()
        st.qpos[i, 1] -= feet[:, 1].mean()
    rest_on(kin, st, kin.scene.stage_height_m, 0.001)
    st.qvel[:, 0] = rng.uniform(*STAGE_PUSH_M_S, size=k)
    return st


def sample_ball(kin: Kinematics, rng: np.random.Generator, k: int) -> InitialStates:
    """On the hind feet; after standing 1 s, a 10 kg ball at 1-5 m/s from a random horizontal direction."""
    return _near_standing(kin, rng, k, ground_z=0.0)


def _near_standing(kin: Kinematics, rng: np.random.Generator, k: int, ground_z: float) -> InitialStates:
    """Standing pose, random heading, tilt <= 0.05 rad, joints +-0.05 rad, 1 mm above the ground."""
    st = _near_mode(kin, rng, k, STANDING, ball=False, max_tilt_rad=0.05, joint_noise_rad=0.05, clearance_m=0.001)
    rest_on(kin, st, ground_z, 0.001)
    return st


def sample_drop(kin: Kinematics, rng: np.random.Generator, k: int) -> InitialStates:
    """Uniformly random orientation, regular joint pose, at rest, lowest point 0.1 m up."""
    st = base_states(kin.model, k, REGULAR.q, uniform_quat(rng, k))
    rest_on(kin, st, 0.0, DROP_CLEARANCE_M)
    return st


# --- training distributions (paper, "Training setup") --------------------------------


def sample_train_air(kin: Kinematics, rng: np.random.Generator, k: int) -> InitialStates:
    """Random in the air: random orientation and joints, 0.1-0.6 m up, small random velocity."""
    q = rng.uniform(c.JOINT_LOWER_RAD, c.JOINT_UPPER_RAD, size=(k, 12))
    st = base_states(kin.model, k, q, uniform_quat(rng, k))
    for i, h in enumerate(rng.uniform(0.1, 0.6, size=k)):
        st.qpos[i, 2] = 0.0
        st.qpos[i, 2] = h - kin.lowest_point(st.qpos[i])
    st.qvel[:, 0:3] = rng.uniform(-1.0, 1.0, size=(k, 3))
    st.qvel[:, 3:6] = rng.uniform(-2.0, 2.0, size=(k, 3))
    return st


def _near_mode(
    kin: Kinematics,
    rng: np.random.Generator,
    k: int,
    nominal: NominalState,
    ball: bool,
    max_tilt_rad: float = 0.3,
    joint_noise_rad: float = 0.2,
    clearance_m: float = 0.01,
) -> InitialStates:
    """Nominal pose with random heading, tilt and joint offsets, resting just above the ground."""
    yaw = rng.uniform(-np.pi, np.pi, size=k)
    tilt_axis = horizontal_dirs(rng, k)
    tilt = rng.uniform(0.0, max_tilt_rad, size=k)
    quat = quat_mul(axis_angle_quat(tilt_axis, tilt), _yawed(nominal, yaw))
    noise = rng.uniform(-joint_noise_rad, joint_noise_rad, size=(k, 12))
    q = np.clip(nominal.q + noise, c.JOINT_LOWER_RAD, c.JOINT_UPPER_RAD)
    st = base_states(kin.model, k, q, quat)
    rest_on(kin, st, 0.0, clearance_m)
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


def mixture(kin, rng, k, parts: list[tuple[float, Callable[[int], InitialStates]]]) -> InitialStates:
    """k starts, each drawn from one of ``parts`` (probability, sampler of m starts)."""
    kind = rng.choice(len(parts), size=k, p=[p for p, _ in parts])
    out = base_states(kin.model, k, REGULAR.q, np.tile(REGULAR.quat_wxyz, (k, 1)))
    strike = np.ones(k, dtype=bool)
    for i, (_, draw) in enumerate(parts):
        mask = kind == i
        if mask.any():
            st = draw(int(mask.sum()))
            out.qpos[mask], out.qvel[mask], out.q_target[mask] = st.qpos, st.qvel, st.q_target
            if st.strike is not None:
                strike[mask] = st.strike
    out.strike = None if strike.all() else strike
    return out


def _transition_mix(kin, rng, k, ball: bool) -> InitialStates:
    """Half in the air, a quarter near each flat mode (paper, "Training setup")."""
    return mixture(
        kin,
        rng,
        k,
        [
            (0.5, lambda m: sample_train_air(kin, rng, m)),
            (0.25, lambda m: _near_mode(kin, rng, m, REGULAR, ball=ball)),
            (0.25, lambda m: _near_mode(kin, rng, m, REVERSED, ball=ball)),
        ],
    )


def sample_standing_pushed(kin, rng, k) -> InitialStates:
    """On the hind feet, lowest point 0-0.4 m up, moving at the stage's push speed (0.5-1.5 m/s) in a
    random horizontal direction: the robot as it leaves the stage's edge."""
    st = sample_near_standing(kin, rng, k)
    st.qpos[:, 2] += rng.uniform(0.0, STAGE_HEIGHT_M, size=k)
    st.qvel[:, 0:3] = horizontal_dirs(rng, k) * rng.uniform(*STAGE_PUSH_M_S, size=(k, 1))
    return st


def _standing_struck(kin, rng, k, ball: bool) -> InitialStates:
    """On the hind feet on the ground; with ``ball``, the 10 kg ball comes at 1-5 m/s from a random
    horizontal direction (the ball scenario's blow)."""
    st = _near_standing(kin, rng, k, ground_z=0.0)
    if ball:
        _launch_ball(kin, st, rng.uniform(1.0, 5.0, size=k), horizontal_dirs(rng, k))
    return st


def _transition_plus_mix(kin, rng, k, ball: bool, standing_share: float = 0.2) -> InitialStates:
    """The paper's mix plus falls from the standing mode (``standing_share``, half pushed off a ledge, half struck)."""
    return mixture(
        kin,
        rng,
        k,
        [
            (1.0 - standing_share, lambda m: _transition_mix(kin, rng, m, ball)),
            (standing_share / 2, lambda m: sample_standing_pushed(kin, rng, m)),
            (standing_share / 2, lambda m: _standing_struck(kin, rng, m, ball)),
        ],
    )


def sample_train(kin, rng, k):
    """The transition controller's training mix: half in the air, a quarter near each flat mode with ball strikes."""
    return _transition_mix(kin, rng, k, ball=True)


def sample_train_noball(kin, rng, k):
    """The ablation's training mix: the same starts, no ball strikes near the modes."""
    return _transition_mix(kin, rng, k, ball=False)


def sample_train_plus(kin, rng, k):
    """The training mix plus falls from standing: 4/5 as ``train``, 1/10 pushed off a ledge on the hind feet, 1/10 struck standing."""
    return _transition_plus_mix(kin, rng, k, ball=True)


def sample_train_plus_noball(kin, rng, k):
    """The ablation's ``train_plus``: the same starts, no ball strikes."""
    return _transition_plus_mix(kin, rng, k, ball=False)


def sample_train_standing_falls(kin, rng, k):
    """Falls from standing first: 1/2 as ``train``, 1/4 pushed off a ledge on the hind feet, 1/4 struck standing."""
    return _transition_plus_mix(kin, rng, k, ball=True, standing_share=0.5)


def sample_standup(kin, rng, k):
    """Near the regular mode (tilt <= 0.15 rad, joints +-0.1 rad), undisturbed: the working policy's rise."""
    return _near_mode(kin, rng, k, REGULAR, ball=False, max_tilt_rad=0.15, joint_noise_rad=0.1)


def sample_near_standing(kin, rng, k, stance: NominalState = STANDING, nudge_m_s: float = 0.0):
    """Already on the hind feet (tilt <= 0.1 rad, joints +-0.1 rad): the working policy's balance;
    moving at up to ``nudge_m_s`` along each horizontal axis."""
    st = _near_mode(kin, rng, k, stance, ball=False, max_tilt_rad=0.1, joint_noise_rad=0.1, clearance_m=0.001)
    if nudge_m_s > 0:
        st.qvel[:, 0:2] = rng.uniform(-nudge_m_s, nudge_m_s, size=(k, 2))
    return st


def sample_rising(kin, rng, k, stance: NominalState = STANDING):
    """Part-way up: pitched nose-up by 0-90 deg, joints the same fraction of the way from regular to ``stance``.

    Resting on the ground (lowest point 1 mm up), at rest, random heading. These starts spread
    the working policy's training over the whole rise instead of only its two ends.
    """
    frac = rng.uniform(0.0, 1.0, size=k)
    yaw = rng.uniform(-np.pi, np.pi, size=k)
    pitch = axis_angle_quat(np.array([0.0, 1.0, 0.0]), -frac * np.pi / 2)
    quat = quat_mul(axis_angle_quat(np.array([0.0, 0.0, 1.0]), yaw), pitch)
    q = REGULAR.q + frac[:, None] * (stance.q - REGULAR.q) + rng.uniform(-0.1, 0.1, size=(k, 12))
    st = base_states(kin.model, k, np.clip(q, c.JOINT_LOWER_RAD, c.JOINT_UPPER_RAD), quat)
    rest_on(kin, st, 0.0, 0.001)
    return st


def sample_train_standing(kin, rng, k, stance: NominalState = STANDING, nudge_m_s: float = 0.0):
    """The working policy's training mix: 2/5 near the regular mode, 1/5 part-way up, 2/5 already standing
    (in ``stance``, moving at up to ``nudge_m_s`` per horizontal axis)."""
    return mixture(
        kin,
        rng,
        k,
        [
            (0.4, lambda m: sample_standup(kin, rng, m)),
            (0.2, lambda m: sample_rising(kin, rng, m, stance)),
            (0.4, lambda m: sample_near_standing(kin, rng, m, stance, nudge_m_s)),
        ],
    )


def sample_train_standing_straight(kin, rng, k):
    """``train_standing`` rising to and standing in the straight stance (calves 3.5 cm clear of the
    ground) instead of the crouch (2.5 cm), for ``--task.stance straight``: the crouch's starts put
    the calves where sitting on them is a step away."""
    return sample_train_standing(kin, rng, k, STANDING_STRAIGHT)


def sample_train_standing_nudged(kin, rng, k):
    """``train_standing_straight`` with its standing starts moving: each horizontal axis of the whole
    robot's velocity uniform in +-NUDGE_M_S, so that the policy meets the CoM drifting behind its
    feet as often as ahead (the official standing task starts at up to 0.5 m/s per axis, sheet 5.2)."""
    return sample_train_standing(kin, rng, k, STANDING_STRAIGHT, nudge_m_s=NUDGE_M_S)


def sample_train_standing_balance(kin, rng, k):
    """Only ``train_standing_straight``'s standing starts: the balance on the hind feet without the rise,
    so that every episode's reward hangs on holding the stance (a first stage before the mix)."""
    return sample_near_standing(kin, rng, k, STANDING_STRAIGHT)


def sample_reversed(kin, rng, k):
    """Near the reversed mode (tilt <= 0.3 rad, joints +-0.2 rad), at rest: where recovery starts."""
    return _near_mode(kin, rng, k, REVERSED, ball=False)


def sample_rolling(kin, rng, k):
    """Part-way over: the reversed pose (joints +-0.3 rad) rolled 0-120 deg to either side, at rest on the ground.

    Spreads the recovery controller's training over the roll from the back towards the belly.
    """
    yaw = rng.uniform(-np.pi, np.pi, size=k)
    roll = np.pi - rng.choice([-1.0, 1.0], size=k) * rng.uniform(0.0, 2 * np.pi / 3, size=k)
    quat = quat_mul(axis_angle_quat(np.array([0.0, 0.0, 1.0]), yaw), axis_angle_quat(np.array([1.0, 0.0, 0.0]), roll))
    q = np.clip(REVERSED.q + rng.uniform(-0.3, 0.3, size=(k, 12)), c.JOINT_LOWER_RAD, c.JOINT_UPPER_RAD)
    st = base_states(kin.model, k, q, quat)
    rest_on(kin, st, 0.0, 0.001)
    return st


def sample_train_recovery(kin, rng, k):
    """The recovery controller's starts: 1/2 near the reversed mode (tilt <= 0.5 rad, joints +-0.3 rad), 1/2 part-way over."""
    return mixture(
        kin,
        rng,
        k,
        [
            (0.5, lambda m: _near_mode(kin, rng, m, REVERSED, ball=False, max_tilt_rad=0.5, joint_noise_rad=0.3)),
            (0.5, lambda m: sample_rolling(kin, rng, m)),
        ],
    )


def sample_planner(kin, rng, k):
    """Planner data: near the regular mode as ``standup``; the working policy rises, then the ball may come."""
    return sample_standup(kin, rng, k)


def fixed_pose_sampler(quat_wxyz: np.ndarray, q: np.ndarray, clearance_m: float, doc: str):
    """A sampler of k copies of one state: trunk orientation quat_wxyz (4,), joints q (12,), at rest,
    lowest point ``clearance_m`` above the ground; the PD targets of the first, delayed substeps hold q.

    Rollouts from it differ only by domain randomization and observation noise (the phase plane,
    the released robot of Table II). ``doc`` is the sampler's one-line description.
    """

    def sample(kin: Kinematics, rng: np.random.Generator, k: int) -> InitialStates:
        st = base_states(kin.model, k, q, np.tile(quat_wxyz, (k, 1)))
        rest_on(kin, st, 0.0, clearance_m)
        return st

    sample.__doc__ = doc
    return sample


# Table II (paper, "Real World Experiment"): joints locked in the standing pose, the robot held
# pitched nose-up by this angle from the regular mode, then released to the controller.
RELEASE_PITCHES_DEG = (45, 75, 105, 135)
RELEASE_CLEARANCE_M = 0.001  # resting on the ground, as held by hand on the floor


def release_sampler(pitch_deg: float):
    """Standing joint pose, nose-up by pitch_deg, at rest on the ground: the real-world release."""
    return fixed_pose_sampler(
        pitched_up_quat(pitch_deg),
        STANDING.q,
        RELEASE_CLEARANCE_M,
        f"Joints in the standing pose (held by PD until the controller's first command), pitched {pitch_deg} deg "
        "nose-up from the regular mode, at rest on the ground, then released",
    )


# Phase-plane starts (the report's phase plane): label -> (scenario name, fixed start). Drop-like
# ones hold the regular joint pose 0.1 m up (as ``drop``) at fixed orientations spread over g_z;
# "standing" rests in the standing mode.
PHASE_STARTS = {
    "standing": (
        "phase_standing",
        fixed_pose_sampler(STANDING.quat_wxyz, STANDING.q, RELEASE_CLEARANCE_M, "In the standing mode"),
    ),
    **{
        label: (
            f"phase_{name}",
            fixed_pose_sampler(quat, REGULAR.q, DROP_CLEARANCE_M, f"{label}, regular joint pose, 0.1 m up"),
        )
        for label, name, quat in (
            ("nose down 60°", "nosedown60", tilted_quat(pitch_deg=60)),
            ("on its side (roll 90°)", "roll90", tilted_quat(roll_deg=90)),
            ("tail down 120°", "taildown120", tilted_quat(pitch_deg=-120)),
            ("roll 135°", "roll135", tilted_quat(roll_deg=135)),
            ("upside down", "roll180", tilted_quat(roll_deg=180)),
        )
    },
}
