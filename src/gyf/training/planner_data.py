"""Planner training data, collected in simulation as in the paper's "Data collection".

Each rollout starts near the regular mode (scenario ``planner``) with cmd = 0 and the
working policy as target, which stands the robot up; after ``working_s`` a 10 kg ball at
1-5 m/s strikes it in a share ``ball_probability`` of the rollouts. The labels follow
``gyf.controllers.planner_rules.LabelStateMachine``, and at every step the controller the target names
drives, so the working policy never runs once the robot falls. A rollout ends once, after
a fall, it has settled in the regular mode, or after ``working_s + horizon_s``. Rollouts
whose simulation goes unstable are dropped (and counted).

Per step the dataset holds the planner's inputs (observation history, cmd, previous
height, previous target) and targets (skill, CoM height). The previous height input is the
true whole-body CoM height of the step before plus Gaussian noise of
``height_input_noise_m``: at run time the planner is fed its own estimate, which is off by
about its error, and the noise keeps it from trusting the input more than that. A rollout's
first step gets the Guardian's start value instead (``INITIAL_HEIGHT_M``, plus the noise), from
which the planner must find the true height itself.

Saved as one ``.npz`` (no pickles) with the collection config and summary statistics as
JSON strings inside (``config_json``, ``stats_json``); the seed fixes every number.
"""

from __future__ import annotations

import dataclasses
import json
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from gyf.controllers.guardian import dispatch
from gyf.controllers.planner_rules import INITIAL_HEIGHT_M, NUM_SKILLS, LabelStateMachine, Skill
from gyf.controllers.registry import make_controller
from gyf.errors import UserError
from gyf.files import sha256_file
from gyf.progress import LoggedProgress
from gyf.sim.batch_sim import CONTROL_DT_S, BatchSim, SimCfg
from gyf.sim.physics import kinematic_acc, peak_acc_magnitude
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.modes import Mode
from gyf.tasks.observations import OBS_HISTORY_DIM, history_tail
from gyf.tasks.scenarios import get_scenario
from gyf.tasks.starts import PLANNER_BALL_PROBABILITY, PLANNER_HORIZON_S, PLANNER_WORKING_S
from gyf.training.config import cfg_to_dict

DROP_SCENARIOS = ("drop", "drop_code")  # the scenarios that start a robot in the air, at rest

# Rollout ends (``PlannerDataset.rollout_end``).
END_TIME_CAP = 0
END_SETTLED_REGULAR = 1


@dataclass(frozen=True)
class PlannerDataCfg:
    """Planner data collection: how many rollouts, which low-level controllers, which noise."""

    rollouts: int = 1000
    env: EnvCfg = field(default_factory=lambda: EnvCfg(sim=SimCfg(num_envs=250)))
    """The environments (``env.sim.num_envs`` stepped together: a finished rollout's environment starts the next one)."""
    seed: int = 0
    working: str = "standing"
    working_checkpoint: Path | None = None
    """Policy file or training checkpoint for a learned working policy (default: the shipped one)."""
    transition: str = "transition"
    transition_checkpoint: Path | None = None
    recovery: str = "recovery"
    recovery_checkpoint: Path | None = None
    working_s: float = PLANNER_WORKING_S
    """The working policy rises and stands this long before the ball."""
    horizon_s: float = PLANNER_HORIZON_S
    """Time after the ball before a rollout is cut."""
    ball_probability: float = PLANNER_BALL_PROBABILITY
    drop_fraction: float = 0.2
    """Share of the rollouts that start as a drop scenario does (``drop_scenarios``), labelled falling
    from the first step. Ours, not the paper's: with falls from standing only, the planner kept the
    working policy through a drop until the impact."""
    drop_scenarios: tuple[str, ...] = ("drop",)
    """The scenarios the drop rollouts start as, in equal shares: ``drop`` (any orientation) and
    ``drop_code`` (near upright, which the planner can take for a robot standing on its hind feet)."""
    drop_prev_working: bool = False
    """In the drop rollouts, the previous-choice input reads "working" until a foot first touches
    down: a Guardian whose first step kept the working policy must still hand over in the air (with
    only the first step so labelled, the planner kept the working policy through near-upright drops)."""
    standing_fraction: float = 0.2
    """Share of the rollouts that start as the ``ball`` scenario does, already standing on the hind
    feet, struck after ``standing_working_s`` (in a share ``ball_probability``). Ours: the paper's
    rollouts all start near the regular mode, and a planner that had never seen a fresh
    environment standing took the ``stage`` and ``ball`` starts for falls and left the working
    policy at the first step."""
    ledge_fraction: float = 0.0
    """Share of the rollouts that start as the ``stage`` scenario does, on the hind feet at the edge,
    pushed over it (an experiment, off in the shipped planner: docs/training.md, "The planner")."""
    airborne_steps: int = 0
    """Steps with no foot on the ground that label a fall, besides the acceleration rule (0: off).
    Over an edge the trunk is in free fall until the impact, which the acceleration rule misses."""
    handover_lag_steps: int = 0
    """Per rollout, the working policy keeps driving for U{0..K} steps after the labels first name
    the transition controller (the labels still do, and the previous-choice input says what drove):
    the data then holds the states of a Guardian that handed over late, from which it must still
    hand over (0: off; ours, a step towards the official code's collection with the planner in the loop)."""
    standing_working_s: float = 2.0
    height_input_noise_m: float = 0.02
    """Std of the Gaussian noise on the previous-height input (about the planner's expected error)."""
    true_first_height: bool = False
    """Feed a rollout's first step the true CoM height as its previous-height input instead of the
    Guardian's start value (``INITIAL_HEIGHT_M``), as ``checkpoints/planner_final/`` was collected: that
    planner kept the working policy through the first steps of near-upright drops."""
    model_file: Path | None = None
    """Another Go1's MJCF (joints named FR_hip_joint ... RL_calf_joint) to collect on instead of gyf's model."""


STEP_FIELDS = ("obs_history", "cmd", "prev_height_m", "prev_sigma", "sigma", "height_m", "mode", "rollout", "step")
ROLLOUT_FIELDS = ("rollout_ball", "rollout_end")


@dataclass
class PlannerDataset:
    """N steps of R rollouts, stored rollout after rollout.

    Inputs: obs_history (N, 138) float32; cmd (N,) int8; prev_height_m (N,) float32;
    prev_sigma (N,) int8 (the previous step's target). Targets: sigma (N,) int8 (skill);
    height_m (N,) float32 (whole-body CoM height). Bookkeeping: mode (N,) int8
    (``FallEnv.modes()``), rollout (N,) int32 in 0..R-1, step (N,) int32 within the rollout,
    rollout_ball (R,) bool (a ball was launched), rollout_end (R,) int8 (``END_*``).
    """

    obs_history: np.ndarray
    cmd: np.ndarray
    prev_height_m: np.ndarray
    prev_sigma: np.ndarray
    sigma: np.ndarray
    height_m: np.ndarray
    mode: np.ndarray
    rollout: np.ndarray
    step: np.ndarray
    rollout_ball: np.ndarray
    rollout_end: np.ndarray
    config: dict
    stats: dict

    @property
    def num_rollouts(self) -> int:
        return len(self.rollout_ball)


def com_height_m(sim: BatchSim) -> np.ndarray:
    """Whole-body CoM height of every simulation at its current state, (n,) m.

    MuJoCo's ``subtree_com`` of the trunk (the robot's root body). After a step it lags the
    state by one substep, so the position stage is recomputed first; that reads the state and
    leaves the dynamics untouched (tests/test_planner.py checks both).
    """
    subtree_com = sim.batch.bind("subtree_com")  # (n, nbody, 3), refreshed by every batch call after this one
    sim.batch.forward(None, stage=mujoco.mjtStage.mjSTAGE_POS)
    return subtree_com[:, sim.trunk_id, 2].copy()


class _RolloutBuffer:
    """The current rollout of every environment, (n, T, ...)."""

    def __init__(self, n: int, steps: int):
        self.obs_history = np.zeros((n, steps, OBS_HISTORY_DIM), dtype=np.float32)
        self.cmd = np.zeros((n, steps), dtype=np.int8)
        self.prev_height_m = np.zeros((n, steps), dtype=np.float32)
        self.prev_sigma = np.zeros((n, steps), dtype=np.int8)
        self.sigma = np.zeros((n, steps), dtype=np.int8)
        self.height_m = np.zeros((n, steps), dtype=np.float32)
        self.mode = np.zeros((n, steps), dtype=np.int8)

    def write(self, ids: np.ndarray, t: np.ndarray, **values: np.ndarray) -> None:
        for name, v in values.items():
            getattr(self, name)[ids, t] = v[ids]

    def rollout(self, i: int, length: int) -> dict[str, np.ndarray]:
        return {name: getattr(self, name)[i, :length].copy() for name in vars(self)}


def collect(cfg: PlannerDataCfg, show_progress: bool = True) -> PlannerDataset:
    """Run ``cfg.rollouts`` labelled rollouts (see the module docstring)."""
    if cfg.rollouts <= 0:
        raise UserError("--collect.rollouts must be positive")
    if cfg.env.sim.backend != "mujoco":  # the CoM-height labels read the CPU engine's subtree CoM
        raise UserError(f"--collect.env.sim.backend must be mujoco for planner data, got {cfg.env.sim.backend}")
    if not 0.0 <= cfg.ball_probability <= 1.0:
        raise UserError(f"--collect.ball-probability must be in [0, 1], got {cfg.ball_probability}")
    if not 0.0 <= cfg.drop_fraction < 1.0:
        raise UserError(f"--collect.drop-fraction must be in [0, 1), got {cfg.drop_fraction}")
    if not cfg.drop_scenarios:
        raise UserError("--collect.drop-scenarios needs at least one scenario")
    for name in cfg.drop_scenarios:
        if name not in DROP_SCENARIOS:
            raise UserError(
                f"--collect.drop-scenarios: {name!r} is not a drop (choose from {', '.join(DROP_SCENARIOS)})"
            )
    if not 0.0 <= cfg.standing_fraction < 1.0 - cfg.drop_fraction:
        raise UserError(f"--collect.standing-fraction must be in [0, 1 - drop fraction), got {cfg.standing_fraction}")
    if cfg.handover_lag_steps < 0:
        raise UserError(f"--collect.handover-lag-steps must be 0 (off) or positive, got {cfg.handover_lag_steps}")
    if cfg.airborne_steps < 0:
        raise UserError(f"--collect.airborne-steps must be 0 (off) or positive, got {cfg.airborne_steps}")
    if not 0.0 <= cfg.ledge_fraction < 1.0 - cfg.drop_fraction - cfg.standing_fraction:
        raise UserError(
            f"--collect.ledge-fraction must be in [0, 1 - drop and standing fractions), got {cfg.ledge_fraction}"
        )
    sc = dataclasses.replace(
        get_scenario("planner", cfg.model_file),
        working_s=cfg.working_s,
        horizon_s=cfg.horizon_s,
        disturbance_probability=cfg.ball_probability,
    )
    drops = int(round(cfg.drop_fraction * cfg.rollouts))
    standing = int(round(cfg.standing_fraction * cfg.rollouts))
    ledges = int(round(cfg.ledge_fraction * cfg.rollouts))
    t0 = time.perf_counter()
    parts = [
        _collect_pass(
            cfg, sc, cfg.rollouts - drops - standing - ledges, cfg.seed, falling=False, show_progress=show_progress
        )
    ]
    ball_s = [cfg.working_s]  # when each part's ball comes
    if standing:
        standing_sc = dataclasses.replace(
            get_scenario("ball", cfg.model_file),
            handover="start",
            working_s=cfg.standing_working_s,
            horizon_s=cfg.horizon_s,
            disturbance_probability=cfg.ball_probability,
        )
        parts.append(
            _collect_pass(cfg, standing_sc, standing, cfg.seed + 2, falling=False, show_progress=show_progress)
        )
        ball_s.append(cfg.standing_working_s)
    shares = np.diff(np.round(np.linspace(0, drops, len(cfg.drop_scenarios) + 1)).astype(int))
    for i, (name, m) in enumerate(zip(cfg.drop_scenarios, shares)):
        if m:
            drop_sc = dataclasses.replace(get_scenario(name, cfg.model_file), horizon_s=cfg.horizon_s)
            seed = cfg.seed + 1 if i == 0 else cfg.seed + 10 + i  # the first keeps the single-drop seed
            parts.append(_collect_pass(cfg, drop_sc, int(m), seed, falling=True, show_progress=show_progress))
            ball_s.append(0.0)  # drops have no ball
    if ledges:
        ledge_sc = dataclasses.replace(get_scenario("stage", cfg.model_file), horizon_s=cfg.horizon_s)
        parts.append(_collect_pass(cfg, ledge_sc, ledges, cfg.seed + 3, falling=False, show_progress=show_progress))
        ball_s.append(0.0)  # no ball either
    rollouts = [r for p in parts for r in p[0]]
    ball = np.concatenate([p[1] for p in parts])
    end = np.concatenate([p[2] for p in parts]).astype(np.int8)
    discarded = sum(p[3] for p in parts)
    wall = time.perf_counter() - t0
    ball_step = np.concatenate([np.full(len(p[0]), int(round(t / CONTROL_DT_S))) for p, t in zip(parts, ball_s)])
    return _assemble(rollouts, ball, end, cfg, discarded, wall, ball_step)


def collection_controllers(cfg: PlannerDataCfg, n: int) -> tuple:
    """The (working, transition, recovery) controllers the collection drives, for ``n`` environments."""
    return (
        make_controller(cfg.working, n, cfg.working_checkpoint),
        make_controller(cfg.transition, n, cfg.transition_checkpoint),
        make_controller(cfg.recovery, n, cfg.recovery_checkpoint),
    )


def _collect_pass(cfg: PlannerDataCfg, sc, rollouts: int, seed: int, falling: bool, show_progress: bool):
    """``rollouts`` labelled rollouts of scenario ``sc``; returns (rollouts, ball (R,), end (R,), dropped)."""
    n = min(cfg.env.sim.num_envs, rollouts)
    controllers = collection_controllers(cfg, n)
    env_cfg = dataclasses.replace(cfg.env, sim=dataclasses.replace(cfg.env.sim, num_envs=n))
    env = FallEnv(sc, env_cfg.reading(max(c.history_steps for c in controllers)), seed)
    height_rng = np.random.default_rng([seed, 1])  # apart from the env's stream
    lag_rng = np.random.default_rng([seed, 2])
    max_steps = env.horizon_steps
    buf = _RolloutBuffer(n, max_steps)
    labels = LabelStateMachine(n, cfg.airborne_steps)
    everyone = np.arange(n)
    obs = env.reset()
    for c in controllers:
        c.reset(everyone)
    labels.reset(everyone, falling)
    t = np.zeros(n, dtype=np.int64)  # steps recorded in each environment's current rollout
    running = np.ones(n, dtype=bool)  # False once no more rollouts are needed from an environment
    fresh = np.ones(n, dtype=bool)
    stood = np.zeros(n, dtype=bool)
    peak_acc = np.zeros(n)
    prev_h = np.zeros(n)
    landed = np.zeros(n, dtype=bool)  # a foot has touched down in this rollout
    in_flight_working = falling and cfg.drop_prev_working
    lag = lag_rng.integers(0, cfg.handover_lag_steps + 1, size=n)
    since_fall = np.full(n, -1)  # steps since the labels first named the transition controller
    prev_drove = np.full(n, int(Skill.WORKING))  # the skill that drove the last step
    done_rollouts: list[dict[str, np.ndarray]] = []
    ball, end = [], []
    discarded = 0
    with LoggedProgress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("rollouts"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        disable=not show_progress,
    ) as progress:
        bar = progress.add_task("planner data" + (" (drops)" if falling else ""), total=rollouts)
        while len(done_rollouts) < rollouts:
            mode = env.modes()
            h = com_height_m(env.sim)
            prev_h = np.where(fresh, h, prev_h)
            fresh[:] = False
            stood |= mode == Mode.STANDING
            # A spike counts as a fall once the robot has stood up or the working phase is over,
            # not during the rise itself.
            armed = stood | (env.step_count >= env.disturbance_step)
            foot_down = env.foot_contact.any(axis=1)
            lab = labels.step(peak_acc, prev_h, mode, armed, ~foot_down)
            landed |= foot_down
            since_fall = np.where(since_fall >= 0, since_fall + 1, np.where(lab.sigma == Skill.TRANSITION, 0, -1))
            late = (lab.sigma == Skill.TRANSITION) & (since_fall < lag)
            drives = np.where(late, Skill.WORKING, lab.sigma)
            prev_in = np.where(in_flight_working & ~landed, Skill.WORKING, prev_drove)
            # A rollout's first input is what the Guardian starts from, not the true height: fed
            # the true height there, the planner never learns to correct a wrong start (a drop).
            first_h = prev_h if cfg.true_first_height else INITIAL_HEIGHT_M
            h_in = np.where(t == 0, first_h, prev_h) + height_rng.normal(0.0, cfg.height_input_noise_m, size=n)
            ids = np.flatnonzero(running)
            buf.write(
                ids,
                t[ids],
                obs_history=history_tail(obs, OBS_HISTORY_DIM),  # the planner reads 3 steps
                cmd=lab.cmd,
                prev_height_m=h_in,
                prev_sigma=prev_in,
                sigma=lab.sigma,
                height_m=h,
                mode=mode,
            )
            out = env.step(dispatch(drives, controllers, obs))
            prev_drove = drives
            obs = out.obs_history
            peak_acc = peak_acc_magnitude(kinematic_acc(out.record.base_acc_w))
            prev_h = h
            t += 1
            finished = running & ~out.unstable & (lab.done | (t >= max_steps))
            dropped = running & out.unstable  # already reset by the env
            discarded += int(dropped.sum())
            for i in np.flatnonzero(finished):
                if len(done_rollouts) < rollouts:
                    done_rollouts.append(buf.rollout(i, int(t[i])))
                    ball.append(bool(env.ball_launch_step[i] > 0))
                    end.append(END_SETTLED_REGULAR if lab.done[i] else END_TIME_CAP)
            progress.update(bar, completed=len(done_rollouts))
            free = np.flatnonzero(finished | dropped)
            if free.size:
                still_needed = rollouts - len(done_rollouts) - int((running & ~(finished | dropped)).sum())
                restart, stop = free[: max(still_needed, 0)], free[max(still_needed, 0) :]
                running[stop] = False
                if restart.size:
                    obs = env.reset(restart)
                    for c in controllers:
                        c.reset(restart)
                    labels.reset(restart, falling)
                    t[restart] = 0
                    fresh[restart] = True
                    stood[restart] = False
                    landed[restart] = False
                    peak_acc[restart] = 0.0
                    lag[restart] = lag_rng.integers(0, cfg.handover_lag_steps + 1, size=restart.size)
                    since_fall[restart] = -1
                    prev_drove[restart] = Skill.WORKING
    return done_rollouts, np.array(ball, dtype=bool), np.array(end, dtype=np.int8), discarded


def _assemble(
    rollouts, ball, end, cfg: PlannerDataCfg, discarded: int, wall_s: float, ball_step: np.ndarray
) -> PlannerDataset:
    """ball_step (R,): the step each rollout's ball was (or would have been) launched."""
    lengths = np.array([len(r["cmd"]) for r in rollouts])
    arrays = {k: np.concatenate([r[k] for r in rollouts]) for k in rollouts[0]}
    rollout = np.repeat(np.arange(len(rollouts), dtype=np.int32), lengths)
    step = np.concatenate([np.arange(m, dtype=np.int32) for m in lengths])
    sigma = arrays["sigma"]
    fell = np.array([bool((r["sigma"] >= Skill.TRANSITION).any()) for r in rollouts])
    first_fall = np.array([int(np.argmax(r["sigma"] >= Skill.TRANSITION)) for r in rollouts])
    stats = {
        "rollouts": len(rollouts),
        "steps": int(len(sigma)),
        "target_fraction": {s.name.lower(): float((sigma == s).mean()) for s in Skill},
        "rollouts_with_ball": int(ball.sum()),
        "rollouts_fallen": int(fell.sum()),
        "rollouts_fallen_without_ball": int((fell & ~ball).sum()),
        "rollouts_fallen_before_ball_step": int((fell & (first_fall < ball_step)).sum()),
        "rollouts_recovering": int(sum(bool((r["sigma"] == Skill.RECOVERY).any()) for r in rollouts)),
        "rollouts_settled_regular": int((end == END_SETTLED_REGULAR).sum()),
        "rollouts_dropped_unstable": discarded,
        "wall_s": round(wall_s, 2),
    }
    config = cfg_to_dict(cfg)
    if cfg.model_file is not None:  # which robot the labels belong to, as a training run records it
        config["model_sha256"] = sha256_file(cfg.model_file)
    return PlannerDataset(
        **arrays, rollout=rollout, step=step, rollout_ball=ball, rollout_end=end, config=config, stats=stats
    )


def save_dataset(ds: PlannerDataset, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: getattr(ds, k) for k in (*STEP_FIELDS, *ROLLOUT_FIELDS)}
    with open(path, "wb") as f:  # a file object, so numpy does not append .npz to other names
        np.savez(f, **arrays, config_json=np.array(json.dumps(ds.config)), stats_json=np.array(json.dumps(ds.stats)))


def load_dataset(path: Path) -> PlannerDataset:
    """A dataset written by ``save_dataset``; every problem is one ``UserError`` line."""
    if not path.is_file():
        raise UserError(f"planner data file {str(path)!r} not found")
    if not zipfile.is_zipfile(path):
        raise UserError(f"planner data file {str(path)!r} is not an .npz archive")
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except Exception as e:  # noqa: BLE001 - any unreadable file is the user's to fix
        raise UserError(f"cannot read planner data file {str(path)!r}: {e}") from None
    missing = [k for k in (*STEP_FIELDS, *ROLLOUT_FIELDS, "config_json", "stats_json") if k not in data]
    if missing:
        raise UserError(f"planner data file {str(path)!r} lacks {', '.join(missing)}")
    obs = data["obs_history"]
    if obs.ndim != 2 or obs.shape[1] != OBS_HISTORY_DIM:
        raise UserError(
            f"planner data file {str(path)!r}: obs_history has shape {obs.shape}, expected (N, {OBS_HISTORY_DIM})"
        )
    n = obs.shape[0]
    for k in STEP_FIELDS[1:]:
        if data[k].shape != (n,):
            raise UserError(f"planner data file {str(path)!r}: {k} has shape {data[k].shape}, expected ({n},)")
    rollouts = data["rollout_ball"].shape
    if (
        data["rollout_end"].shape != rollouts
        or n == 0
        or data["rollout"].max() >= rollouts[0]
        or data["rollout"].min() < 0
    ):
        raise UserError(f"planner data file {str(path)!r}: rollout indices do not match the {rollouts[0]} rollouts")
    for k in ("cmd", "prev_sigma", "sigma"):
        if data[k].min() < 0 or data[k].max() >= NUM_SKILLS:
            raise UserError(f"planner data file {str(path)!r}: {k} has values outside 0..{NUM_SKILLS - 1}")
    return PlannerDataset(
        **{k: data[k] for k in (*STEP_FIELDS, *ROLLOUT_FIELDS)},
        config=json.loads(str(data["config_json"])),
        stats=json.loads(str(data["stats_json"])),
    )
