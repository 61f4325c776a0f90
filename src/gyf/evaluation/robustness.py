"""``gyf robustness``: where GYF stops beating Damping, one condition at a time.

Each axis moves one condition of the world (action delay, ball mass and speed, stage height,
friction, motor strength, PD gains, trunk mass, observation noise, an IMU dropout, a slope)
through at least four values, everything else at its nominal value; every (value, scenario,
method) is a cell of the report's kind (``report/cells.py``), cached and resumable.
``DIR/robustness.md`` has a figure per axis (each metric against the condition, per method, with
95 % intervals), the first condition on each axis and scenario at which GYF is no longer below
Damping, and CSVs. A point whose simulations went unstable reports its count.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from gyf.errors import ConfigError
from gyf.evaluation import plots
from gyf.evaluation.report.cells import (
    Cell,
    PolicyFiles,
    ReproduceCfg,
    model_name,
    resolve_policies,
    run_cells,
    summary,
)
from gyf.evaluation.report.markdown import md_table, write_csv
from gyf.evaluation.report.paper import METHODS
from gyf.evaluation.report.stats import clearly_lower
from gyf.files import sha256_file
from gyf.tasks.fall_env import EnvCfg
from gyf.tasks.scenarios import Scenario, get_scenario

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


@dataclass(frozen=True)
class Axis:
    """One condition swept: its values, the nominal one, the scenarios it bears on, and how it is set."""

    name: str
    label: str
    values: tuple[float, ...]
    nominal: float
    apply: Apply
    scenarios: tuple[str, ...] = SCENARIOS


AXES: tuple[Axis, ...] = (
    Axis("delay_ms", "action delay [ms]", (0, 20, 40, 60), 20, lambda s, e, v: (s, _sim(e, action_delay_s=v / 1000))),
    Axis(
        "ball_mass_kg", "ball mass [kg]", (5, 10, 15, 20), 10, lambda s, e, v: (_scene(s, ball_mass_kg=v), e), ("ball",)
    ),
    Axis(
        "ball_speed_m_s",
        "ball speed [m/s]",
        (1, 3, 5, 8),
        3,
        lambda s, e, v: (replace(s, ball_speed_m_s=(v, v)), e),
        ("ball",),
    ),  # fmt: skip
    Axis(
        "stage_height_m",
        "stage height [m]",
        (0.2, 0.4, 0.7, 1.0),
        0.4,
        lambda s, e, v: (_scene(s, stage_height_m=v), e),
        ("stage",),
    ),  # fmt: skip
    Axis("friction", "ground friction", (0.2, 0.5, 1.0, 1.5), 0.7, lambda s, e, v: (s, _rand(e, friction=(v, v)))),
    Axis(
        "effort_pct",
        "motor strength [% of the effort limits]",
        (60, 80, 100, 110),
        100,
        lambda s, e, v: (s, _sim(e, effort_scale=v / 100)),
    ),  # fmt: skip
    Axis(
        "gains_pct",
        "Kp and Kd [% of nominal]",
        (60, 80, 100, 120, 140),
        100,
        lambda s, e, v: (s, _rand(e, kp_scale=(v / 100,) * 2, kd_scale=(v / 100,) * 2)),
    ),  # fmt: skip
    Axis(
        "trunk_mass_kg",
        "trunk mass change [kg]",
        (-2, -1, 0, 1, 2),
        0,
        lambda s, e, v: (s, _rand(e, trunk_mass_delta_kg=(v, v))),
    ),  # fmt: skip
    Axis("noise_x", "observation noise [× nominal]", (0, 1, 2, 4), 1, lambda s, e, v: (s, _noise_times(e, v))),
    Axis(
        "imu_dropout_ms",
        "IMU dropout from the fall's start [ms]",
        (0, 40, 60, 100),
        0,
        lambda s, e, v: (s, replace(e, noise=replace(e.noise, imu_dropout_s=v / 1000))),
    ),  # fmt: skip
    Axis(
        "slope_deg",
        "slope under the drop [°]",
        (0, 5, 10, 20),
        0,
        lambda s, e, v: (_scene(s, floor_slope_deg=v), e),
        ("drop",),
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


def _first_failure(points: list[tuple[float, dict, dict]]) -> str:
    """The first value (in sweep order) at which GYF is not clearly below Damping, or "none"."""
    for v, gyf, damp in points:
        if not clearly_lower(gyf, damp):
            return f"{v:g}"
    return "none"


def robustness(cfg: RobustnessCfg, show_progress: bool = True) -> Path:
    """Run (or read back) the sweep's cells and write ``DIR/robustness.md`` with its figures and CSVs."""
    rcfg = ReproduceCfg(rollouts=cfg.rollouts, seed=cfg.seed, out=cfg.out, envs=cfg.envs, threads=cfg.threads,
                        policies=cfg.policies, model=cfg.model)  # fmt: skip
    files, _ = resolve_policies(cfg.policies)
    planned = plan(cfg)
    run_cells([c for _, c in planned], rcfg, files, {n: sha256_file(p) for n, p in files.items()}, show_progress)
    rows, fail_rows = [], []
    md = [
        "# Robustness: where GYF stops beating Damping",
        "",
        f"{cfg.rollouts} rollouts per point, seed {cfg.seed}; one condition moved at a time, the rest nominal "
        "(dotted line). Means with 95 % intervals (1.96 standard errors) under the physics protocol; a point's "
        "unstable rollouts are left out of its means and counted in `robustness.csv`.",
        "",
        *([f"Robot model: {model_name(cfg.model)}, not gyf's.", ""] if cfg.model else []),
    ]
    for axis in dict.fromkeys(a for a, _ in planned):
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
        png = cfg.out / f"robustness_{axis.name}.png"
        plots.sweep_figure(grid, axis.label, png, nominal=axis.nominal)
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
        *md_table(["axis", "scenario", *[label.split(" [")[0] for _, label in METRICS]], fail_rows),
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
    return {"mean": s[key]["mean"], "std": s[key]["std"], "n": s["rollouts"] - s["unstable_resets"]}
