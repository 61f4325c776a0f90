"""The scenarios: a start distribution (``starts.py``) plus what happens after it, by name.

The controller under test takes over at ``handover``: at the start, or (``ball``) at the ball's
first contact, before which the working policy drives.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np

from gyf.robot.go1_model import CODE_BALL_RADIUS_M, SceneCfg
from gyf.tasks import starts as st
from gyf.tasks import starts_code as code
from gyf.tasks.kinematics import Kinematics
from gyf.tasks.starts import (
    EVAL_HORIZON_S,
    PHASE_STARTS,
    RELEASE_PITCHES_DEG,
    STANDUP_HORIZON_S,
    WORKING_S,
    InitialStates,
)


@dataclass(frozen=True)
class Scenario:
    """A start distribution plus what happens after it.

    For ``working_s`` the working policy drives; then the disturbance (a ball
    launched at the robot) comes, and ``horizon_s`` more seconds are
    simulated. The controller under test takes over at ``handover``: at the start
    or at the ball's first contact. Metrics cover the steps
    from the handover on. ``disturbance_probability`` is the share of rollouts the
    disturbance reaches (the others keep standing; the handover still happens).
    """

    name: str
    sample: Callable[[Kinematics, np.random.Generator, int], InitialStates]
    scene: SceneCfg
    handover: Literal["start", "ball_contact"] = "start"
    horizon_s: float = EVAL_HORIZON_S
    working_s: float = 0.0
    disturbance: Literal["none", "ball"] = "none"
    ball_speed_m_s: tuple[float, float] = (1.0, 5.0)
    disturbance_probability: float = 1.0
    ball_aim: Literal["com", "code"] = "com"
    """"com": at ``ball_speed_m_s`` from a random horizontal direction at the robot's CoM;
    "code": the official code's launch, each horizontal component U(1, 5) m/s with random signs,
    aimed to reach the trunk's position 0.2 s later (sheet 1.8)."""

    def ball_launch(self, kin: Kinematics, rng: np.random.Generator, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where the ball starts and how fast it flies, (k, 3) each, at robots in state qpos (k, nq)."""
        if self.ball_aim == "code":
            return code.code_ball_launch(rng, qpos[:, 0:3])
        speed = rng.uniform(*self.ball_speed_m_s, size=len(qpos))
        return st.ball_launch(kin, qpos, speed, st.horizontal_dirs(rng, len(qpos)))


_BALL = SceneCfg(ball=True)


def _code_training(name: str, sample) -> Scenario:
    """The official recipe's training set-up: its ball, launched at 1 s at the struck starts, 5 s episodes."""
    return Scenario(
        name,
        sample,
        SceneCfg(ball=True, ball_radius_m=CODE_BALL_RADIUS_M),
        working_s=WORKING_S,
        horizon_s=4.0,
        disturbance="ball",
        ball_aim="code",
    )


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("stage", st.sample_stage, SceneCfg(stage=True)),
        Scenario("ball", st.sample_ball, _BALL, "ball_contact", working_s=WORKING_S, disturbance="ball"),
        # The paper's fixed-speed ball (contact-force curves, ablation).
        Scenario(
            "ball3",
            st.sample_ball,
            _BALL,
            "ball_contact",
            working_s=WORKING_S,
            disturbance="ball",
            ball_speed_m_s=(3.0, 3.0),
        ),
        Scenario("drop", st.sample_drop, SceneCfg()),
        Scenario("drop_code", code.sample_drop_code, SceneCfg()),
        _code_training("train_code", code.sample_train_code),
        _code_training("train_code_plus", code.sample_train_code_plus),
        _code_training("train_code_noball", code.sample_train_code_noball),
        _code_training("train_code_drops", code.sample_train_code_drops),
        _code_training("train_code_drops_noball", code.sample_train_code_drops_noball),
        Scenario("train_air", st.sample_train_air, _BALL),
        Scenario("train_regular", st.sample_train_regular, _BALL),
        Scenario("train_reversed", st.sample_train_reversed, _BALL),
        Scenario("train", st.sample_train, _BALL),
        Scenario("train_noball", st.sample_train_noball, _BALL),
        Scenario("train_plus", st.sample_train_plus, _BALL),
        Scenario("train_plus_noball", st.sample_train_plus_noball, _BALL),
        Scenario("train_standing_falls", st.sample_train_standing_falls, _BALL),
        Scenario("standup", st.sample_standup, SceneCfg(), horizon_s=STANDUP_HORIZON_S),
        Scenario("train_standing", st.sample_train_standing, SceneCfg()),
        Scenario("train_standing_straight", st.sample_train_standing_straight, SceneCfg()),
        Scenario("train_standing_balance", st.sample_train_standing_balance, SceneCfg()),
        Scenario("train_standing_nudged", st.sample_train_standing_nudged, SceneCfg()),
        Scenario(
            "planner",
            st.sample_planner,
            _BALL,
            horizon_s=st.PLANNER_HORIZON_S,
            working_s=st.PLANNER_WORKING_S,
            disturbance="ball",
            disturbance_probability=st.PLANNER_BALL_PROBABILITY,
        ),
        Scenario("reversed", st.sample_reversed, SceneCfg()),
        Scenario("train_recovery", st.sample_train_recovery, SceneCfg()),
        *(Scenario(f"release{a}", st.release_sampler(a), SceneCfg()) for a in RELEASE_PITCHES_DEG),
        # The report's phase-plane starts, so that any of its cells can be rerun with gyf eval.
        *(Scenario(name, sample, SceneCfg()) for name, sample in PHASE_STARTS.values()),
    )
}
EVAL_SCENARIOS = ("stage", "ball", "drop")


def get_scenario(name: str, model_file: Path | None = None) -> Scenario:
    """The scenario ``name``; with ``model_file``, simulating the Go1 of that MJCF instead of gyf's."""
    if name not in SCENARIOS:
        raise KeyError(f"unknown scenario {name!r} (choose from {', '.join(SCENARIOS)})")
    sc = SCENARIOS[name]
    return sc if model_file is None else replace(sc, scene=replace(sc.scene, model_file=model_file))
