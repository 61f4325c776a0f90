"""``gyf robustness``: where GYF stops beating Damping, one condition at a time.

Each axis moves one condition of the world (action delay, ball mass and speed, stage height,
friction, motor strength, PD gains, trunk mass, observation noise, an IMU dropout, a slope)
through at least four values, everything else at its nominal value; every (value, scenario,
method) is a cell of the report's kind (``report/cells.py``), cached and resumable.
``DIR/robustness.md`` has a figure per axis (each metric against the condition, per method, with
95 % intervals), the first condition on each axis and scenario at which GYF is no longer below
Damping, and CSVs. A point whose simulations went unstable reports its count.

Each axis also says the range of its condition that GYF's transition policy was trained on, read
from the training config its file records (``Trained``): inside it, GYF should be below Damping at
every point, and the report's "Inside the training's ranges" lists each point where it is not.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from gyf.errors import ConfigError
from gyf.evaluation import plots
from gyf.evaluation.report.cells import (
    Cell,
    PolicyFiles,
    ReproduceCfg,
    cells_run_s,
    model_name,
    policy_table,
    resolve_policies,
    run_cells,
    shown_path,
    summary,
)
from gyf.evaluation.report.markdown import md_table, write_csv
from gyf.evaluation.report.paper import METHODS
from gyf.evaluation.report.stats import clearly_lower
from gyf.files import sha256_file
from gyf.policy_store import read_torch_file, recorded_task
from gyf.robot.go1_model import SceneCfg
from gyf.sim.batch_sim import SimCfg
from gyf.sim.randomization import NOMINAL_FRICTION, RandomizationCfg
from gyf.tasks import scenarios
from gyf.tasks.fall_env import EnvCfg
from gyf.tasks.observations import NoiseCfg
from gyf.tasks.rl_task import TaskCfg
from gyf.tasks.scenarios import Scenario, get_scenario
from gyf.training.checkpoints import migrate_task_cfg

CONTROLLERS = ("gyf", "gyf-damping", "standing")  # labelled as in the report (``report.paper.METHODS``)
SCENARIOS = ("drop", "stage", "ball")
METRICS = (
    ("peak_contact_force_n", "peak contact force [N]"),
    ("peak_base_jerk_m_s3", "peak jerk [m/s³]"),
    ("peak_base_net_force_n", "peak net force [N]"),
)


def _sim(env: EnvCfg, **kw) -> EnvCfg:
    return replace(env, sim=replace(env.sim, **kw))


def _rand(env: EnvCfg, **kw) -> EnvCfg:
    return replace(env, randomization=replace(env.randomization, **kw))


def _noise_times(env: EnvCfg, k: float) -> EnvCfg:
    n = env.noise
    return replace(
        env,
        noise=replace(
            n,
            ang_vel_rad_s=k * n.ang_vel_rad_s,
            joint_pos_rad=k * n.joint_pos_rad,
            joint_vel_rad_s=k * n.joint_vel_rad_s,
            gravity=k * n.gravity,
        ),
    )


def _scene(sc: Scenario, **kw) -> Scenario:
    return replace(sc, scene=replace(sc.scene, **kw))


Apply = Callable[[Scenario, EnvCfg, float], tuple[Scenario, EnvCfg]]
Range = tuple[float, float]


@dataclass(frozen=True)
class Trained:
    """The world a policy was trained in, as its file's ``train_cfg`` records it: the environment
    (a field an older file lacks at its dataclass default, as that training used) and the training
    scenario's scene (None for a scenario gyf no longer has)."""

    env: EnvCfg
    scene: SceneCfg | None


def _from_record(cls: type, record: dict):
    """``cls`` built from a recorded dict: its recorded fields (lists back to tuples), defaults for the rest."""
    known = {f.name for f in fields(cls)}
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in record.items() if k in known})


def trained_world(policy: Path) -> Trained:
    """The world policy file ``policy`` was trained in."""
    task = migrate_task_cfg(recorded_task(read_torch_file(policy, "policy")))
    env = task["env"]
    scenario = task.get("scenario", TaskCfg.scenario)
    return Trained(
        EnvCfg(
            sim=_from_record(SimCfg, env.get("sim", {})),
            noise=_from_record(NoiseCfg, env.get("noise", {})),
            randomization=_from_record(RandomizationCfg, env.get("randomization", {})),
        ),
        scenarios.SCENARIOS[scenario].scene if scenario in scenarios.SCENARIOS else None,
    )


def _span(lo: float, hi: float, k: float = 1.0) -> Range:
    # Rounded, so that a range scaled to the axis's units (0.9 x 100) holds its sweep point (90).
    return round(lo * k, 9), round(hi * k, 9)


def _randomized(t: Trained, name: str, off: float) -> Range:
    """A randomized quantity's training range; ``off`` (its nominal value) with randomization off."""
    r = t.env.randomization
    return getattr(r, name) if r.enabled else (off, off)


def _gains(t: Trained) -> Range:
    # The sweep sets Kp and Kd to one scale, which training drew from both ranges independently.
    kp, kd = _randomized(t, "kp_scale", 1.0), _randomized(t, "kd_scale", 1.0)
    return _span(max(kp[0], kd[0]), min(kp[1], kd[1]), 100)


def _noise(t: Trained) -> Range:
    """Uniform noise of half-width h draws every size from 0 to h, so training covers x0 to the smallest
    ratio of its half-widths to the nominal ones (x1 at the defaults)."""
    n, nominal = t.env.noise, NoiseCfg()
    if not n.enabled:
        return 0.0, 0.0
    names = ("ang_vel_rad_s", "joint_pos_rad", "joint_vel_rad_s", "gravity")
    return _span(0.0, min(getattr(n, k) / getattr(nominal, k) for k in names))


def _not_recorded(t: Trained) -> None:
    """A condition the training config does not hold: the ball's speed is drawn inside the training
    starts (``tasks/starts.py``), and training has no stage."""
    return None


@dataclass(frozen=True)
class Axis:
    """One condition swept: its values, the nominal one, the scenarios it bears on, how it is set, and
    the range of it, in the axis's units, that a policy trained in ``Trained`` saw (None: not recorded)."""

    name: str
    label: str
    values: tuple[float, ...]
    nominal: float
    apply: Apply
    scenarios: tuple[str, ...] = SCENARIOS
    trained: Callable[[Trained], Range | None] = field(kw_only=True)


AXES: tuple[Axis, ...] = (
    Axis(
        "delay_ms",
        "action delay [ms]",
        (0, 20, 40, 60),
        20,
        lambda s, e, v: (s, _sim(e, action_delay_s=v / 1000)),
        trained=lambda t: _span(t.env.sim.action_delay_s, t.env.sim.action_delay_s, 1000),
    ),  # fmt: skip
    Axis(
        "ball_mass_kg",
        "ball mass [kg]",
        (5, 10, 15, 20),
        10,
        lambda s, e, v: (_scene(s, ball_mass_kg=v), e),
        ("ball",),
        trained=lambda t: _span(t.scene.ball_mass_kg, t.scene.ball_mass_kg) if t.scene and t.scene.ball else None,
    ),  # fmt: skip
    Axis(
        "ball_speed_m_s",
        "ball speed [m/s]",
        (1, 3, 5, 8),
        3,
        lambda s, e, v: (replace(s, ball_speed_m_s=(v, v)), e),
        ("ball",),
        trained=_not_recorded,
    ),  # fmt: skip
    Axis(
        "stage_height_m",
        "stage height [m]",
        (0.2, 0.4, 0.7, 1.0),
        0.4,
        lambda s, e, v: (_scene(s, stage_height_m=v), e),
        ("stage",),
        trained=_not_recorded,
    ),  # fmt: skip
    Axis(
        "friction",
        "ground friction",
        (0.2, 0.5, 1.0, 1.5),
        0.7,
        lambda s, e, v: (s, _rand(e, friction=(v, v))),
        trained=lambda t: _span(*_randomized(t, "friction", NOMINAL_FRICTION)),
    ),  # fmt: skip
    Axis(
        "effort_pct",
        "motor strength [% of the effort limits]",
        (60, 80, 100, 110),
        100,
        lambda s, e, v: (s, _sim(e, effort_scale=v / 100)),
        trained=lambda t: _span(t.env.sim.effort_scale, t.env.sim.effort_scale, 100),
    ),  # fmt: skip
    Axis(
        "gains_pct",
        "Kp and Kd [% of nominal]",
        (60, 80, 100, 120, 140),
        100,
        lambda s, e, v: (s, _rand(e, kp_scale=(v / 100,) * 2, kd_scale=(v / 100,) * 2)),
        trained=_gains,
    ),  # fmt: skip
    Axis(
        "trunk_mass_kg",
        "trunk mass change [kg]",
        (-2, -1, 0, 1, 2),
        0,
        lambda s, e, v: (s, _rand(e, trunk_mass_delta_kg=(v, v))),
        trained=lambda t: _span(*_randomized(t, "trunk_mass_delta_kg", 0.0)),
    ),  # fmt: skip
    Axis(
        "noise_x",
        "observation noise [× nominal]",
        (0, 1, 2, 4),
        1,
        lambda s, e, v: (s, _noise_times(e, v)),
        trained=_noise,
    ),  # fmt: skip
    Axis(
        "imu_dropout_ms",
        "IMU dropout from the fall's start [ms]",
        (0, 40, 60, 100),
        0,
        lambda s, e, v: (s, replace(e, noise=replace(e.noise, imu_dropout_s=v / 1000))),
        trained=lambda t: _span(t.env.noise.imu_dropout_s, t.env.noise.imu_dropout_s, 1000),
    ),  # fmt: skip
    Axis(
        "slope_deg",
        "slope under the drop [°]",
        (0, 5, 10, 20),
        0,
        lambda s, e, v: (_scene(s, floor_slope_deg=v), e),
        ("drop",),
        trained=lambda t: _span(t.scene.floor_slope_deg, t.scene.floor_slope_deg) if t.scene else None,
    ),  # fmt: skip
)


@dataclass(frozen=True)
class RobustnessCfg:
    """The sweep: every axis (or those named), at ``rollouts`` per point; finished cells are reused."""

    rollouts: int = 1000
    seed: int = 0
    out: Path = Path("runs/robustness")
    axes: tuple[str, ...] = ()
    """Axes to sweep (default: all)."""
    envs: int = 250
    threads: int = 2
    policies: PolicyFiles = field(default_factory=PolicyFiles)
    model: Path | None = None
    """Another Go1's MJCF to simulate instead of gyf's model (its sha256 is part of each cell's key)."""

    def __post_init__(self):
        known = [a.name for a in AXES]
        unknown = [a for a in self.axes if a not in known]
        if unknown:
            raise ConfigError(
                RobustnessCfg, "axes", f"has an unknown axis {unknown[0]!r} (choose from {', '.join(known)})"
            )


def plan(cfg: RobustnessCfg) -> list[tuple[Axis, Cell]]:
    """Every (axis, cell) of the sweep."""
    known = {a.name: a for a in AXES}
    out = []
    for axis in (known[a] for a in cfg.axes) if cfg.axes else AXES:
        for v in axis.values:
            for name in axis.scenarios:
                sc, env = axis.apply(get_scenario(name, cfg.model), EnvCfg(), float(v))
                for c in CONTROLLERS:
                    out.append((axis, Cell(c, sc, condition=(axis.name, float(v)), env=env)))
    return out


def _below(gyf: dict, damp: dict) -> bool:
    """Whether GYF's sample is clearly below Damping's; not where either has no stable rollout."""
    return gyf["n"] > 0 and damp["n"] > 0 and clearly_lower(gyf, damp)


def _first_failure(points: list[tuple[float, dict, dict]]) -> str:
    """The first value (in sweep order) at which GYF is not clearly below Damping, or "none"."""
    for v, gyf, damp in points:
        if not _below(gyf, damp):
            return f"{v:g}"
    return "none"


def _holds(trained: Range, v: float) -> bool:
    return trained[0] <= v <= trained[1]


def points_inside(values, trained: Range) -> list[float]:
    """The sweep values that lie in the trained range."""
    return [float(v) for v in values if _holds(trained, v)]


def in_range_misses(values, gyf: list[dict], damp: list[dict], trained: Range) -> list[tuple[float, list[str]]]:
    """Each sweep value inside ``trained`` at which GYF is not clearly below Damping, with the metrics
    (short labels) where it is not; [] where it wins everywhere inside.

    gyf, damp: the points' summaries (``cells.summary``: per metric key {"mean", "std"}, "rollouts",
    "unstable_resets"), in ``values``' order."""
    misses = []
    for v, g, d in zip(values, gyf, damp):
        if _holds(trained, v):
            lost = [_short(label) for key, label in METRICS if not _below(_sample(g, key), _sample(d, key))]
            if lost:
                misses.append((float(v), lost))
    return misses


def _short(label: str) -> str:
    return label.split(" [")[0]


def _range_text(trained: Range | None) -> str:
    if trained is None:
        return "not read from the training config"
    lo, hi = trained
    return f"{lo:g}" if lo == hi else f"[{lo:g}, {hi:g}]"


def _misses_text(misses: list[tuple[float, list[str]]]) -> str:
    return "; ".join(f"{v:g} ({', '.join(lost)})" for v, lost in misses) or "none"


def robustness(cfg: RobustnessCfg, show_progress: bool = True) -> Path:
    """Run (or read back) the sweep's cells and write ``DIR/robustness.md`` with its figures and CSVs."""
    rcfg = ReproduceCfg(rollouts=cfg.rollouts, seed=cfg.seed, out=cfg.out, envs=cfg.envs, threads=cfg.threads,
                        policies=cfg.policies, model=cfg.model)  # fmt: skip
    files, _ = resolve_policies(cfg.policies)
    world = trained_world(files["transition"])
    planned = plan(cfg)
    hashes = {n: sha256_file(p) for n, p in files.items()}
    run_cells([c for _, c in planned], rcfg, files, hashes, show_progress)
    cell_s = cells_run_s(rcfg, [c for _, c in planned])
    rows, fail_rows, range_rows = [], [], []
    n_inside = n_lost = 0
    md = [
        "# Robustness: where GYF stops beating Damping",
        "",
        f"{cfg.rollouts} rollouts per point, seed {cfg.seed}; one condition moved at a time, the rest nominal "
        "(dotted line). Grey: the condition's range in the transition policy's training (a band at a single "
        "trained value). Means with 95 % intervals (1.96 standard errors) under the physics protocol; a point's "
        "unstable rollouts are left out of its means and counted in `robustness.csv`.",
        "",
        *([f"Robot model: {model_name(cfg.model)}, not gyf's.", ""] if cfg.model else []),
        f"{len(planned)} cells (controller, scenario, condition); their own run times add up to {cell_s / 60:.0f} min.",
        "",
        *policy_table(files, hashes),
        "",
    ]
    for axis in dict.fromkeys(a for a, _ in planned):
        trained = axis.trained(world)
        grid: dict[str, dict[str, dict]] = {label: {} for _, label in METRICS}
        for name in axis.scenarios:
            at = {c: [summary(rcfg, c, name, (axis.name, float(v))) for v in axis.values] for c in CONTROLLERS}
            for c, stats in at.items():
                for v, s in zip(axis.values, stats):
                    rows.append([axis.name, v, name, c, *[s[k]["mean"] for k, _ in METRICS], s["unstable_resets"]])
            for key, label in METRICS:
                grid[label][name] = {METHODS[c][0]: _curve(axis.values, stats, key) for c, stats in at.items()}
            fails = []
            for key, _ in METRICS:
                points = [
                    (float(v), _sample(g, key), _sample(d, key))
                    for v, g, d in zip(axis.values, at["gyf"], at["gyf-damping"])
                ]
                fails.append(_first_failure(points))
            fail_rows.append([axis.label, name, *fails])
            if trained is None:
                range_rows.append([axis.label, name, _range_text(trained), "–", "–"])
                continue
            points_in = points_inside(axis.values, trained)
            misses = in_range_misses(axis.values, at["gyf"], at["gyf-damping"], trained)
            n_inside, n_lost = n_inside + len(points_in), n_lost + len(misses)
            shown = ", ".join(f"{v:g}" for v in points_in) or "no sweep point"
            range_rows.append([axis.label, name, _range_text(trained), shown, _misses_text(misses)])
        png = cfg.out / f"robustness_{axis.name}.png"
        plots.sweep_figure(grid, axis.label, png, nominal=axis.nominal, trained=trained)
        md += [f"## {axis.label}", "", f"![{axis.name}]({png.name})", ""]
    write_csv(
        cfg.out / "robustness.csv",
        ["axis", "value", "scenario", "controller", *[f"{k}_mean" for k, _ in METRICS], "unstable"],
        rows,
    )
    md += [
        "## First condition at which GYF is no longer below Damping",
        "",
        "GYF (`gyf`) against Damping (`gyf-damping`), in the sweep's order, not lower by more than 1.96 standard "
        'errors of the difference; "none": below Damping at every point.',
        "",
        *md_table(["axis", "scenario", *[_short(label) for _, label in METRICS]], fail_rows),
        "",
        "## Inside the training's ranges",
        "",
        f"Each condition's range in the training config of the transition policy "
        f"(`{shown_path(files['transition'])}`; a field an older file lacks at its default, as its training used), "
        "in the axis's units. Observation noise is uniform, so training at ×1 covers every size from ×0 to ×1; "
        "a flat training floor is a 0° slope; the ball's speed is drawn inside the training starts and training "
        "has no stage, so neither is read from the config. Inside its ranges GYF should be clearly below "
        "Damping (the rule above) on all three metrics at every point; the last column lists each point "
        "where it is not, with the metrics.",
        "",
        f"GYF is below Damping at {n_inside - n_lost} of {n_inside} in-range points.",
        "",
        *md_table(["axis", "scenario", "trained range", "sweep points inside", "GYF not below Damping"], range_rows),
        "",
        "CSV: `robustness.csv`.",
    ]
    out = cfg.out / "robustness.md"
    out.write_text("\n".join(md) + "\n")
    return out


def _curve(values, stats: list[dict], key: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, mean, 95 % half-width) over a method's points."""
    mean = np.array([np.nan if s[key]["mean"] is None else s[key]["mean"] for s in stats])
    n = np.array([max(s["rollouts"] - s["unstable_resets"], 1) for s in stats])
    half = 1.96 * np.array([s[key]["std"] or 0.0 for s in stats]) / np.sqrt(n)
    return np.array(values, dtype=float), mean, half


def _sample(s: dict, key: str) -> dict:
    """One metric of a point's summary as ``clearly_lower`` takes it (its stable rollouts)."""
    return {"mean": s[key]["mean"], "std": s[key]["std"], "n": s["rollouts"] - s["unstable_resets"]}
