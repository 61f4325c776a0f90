"""``gyf reproduce``: the paper's experiments ("Experimental Results") in one resumable command.

Writes ``DIR/report.md`` with, each next to the paper's numbers:

* **Table I**: GYF, Standing and Damping on stage, ball and drop (contact force, jerk, net force)
  and GYF's reduction against each baseline;
* **phase plane**: g_z against the mean hip-thigh angle from fixed starts, GYF and Standing;
* **contact force and torque magnitude over time**, ball at 3 m/s, GYF against the baselines;
* **ablation** "GYF w/o transition" (transition controller trained on ``train_noball``), ball at
  3 m/s after the ball has left;
* **Table II**: the real-world release protocol (standing pose, pitched 45-135 deg) in simulation.

Methods: GYF = ``gyf`` (planner, shipped standing/transition/recovery policies); Standing =
``standing`` (the working policy keeps running while the robot falls); Damping = ``gyf-damping``
(the paper's baseline: the same Guardian with damping in the transition and recovery slots, so
once the planner detects the fall the robot stays in damping); with ``plain_damping`` also
``damping`` (the built-in controller taking over at the scenario's handover, the baseline of
``gyf suite``).

Every (controller, scenario) pair is a cell, run once by ``run_rollouts`` into
``DIR/cells/<scenario>/<controller>/``: ``summary.json`` and ``reduced.npz``, what the report's
figures need already averaged over the rollouts (``reduce_cell``), so that a 5000-rollout report
with its cells stays small enough to commit and resume from; ``cell.json`` is written last. A
cell whose ``cell.json`` matches this run's key (rollouts, seed, envs, what is recorded, the
sha256 of every policy file the cell loads) is read back, not rerun; after a code change delete
``DIR/cells`` to rerun.
"""

from __future__ import annotations

import csv
import hashlib
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from rich.progress import Progress

from gyf.policy_store import shipped_policy_path
from gyf.controllers.handover import needs_stand_in
from gyf.controllers.registry import policies_used
from gyf.errors import UserError
from gyf.evaluation import plots
from gyf.evaluation.runner import EvalResult, rollout_progress, run_rollouts
from gyf.evaluation.suite import PAPER_TABLE_I, PAPER_TABLE_II
from gyf.robot.go1_model import PHYSICS_DT_S, SceneCfg
from gyf.sim.batch_sim import CONTROL_DT_S, SUBSTEPS
from gyf.tasks.fall_env import EnvCfg
from gyf.tasks.modes import REGULAR, REVERSED, STANDING, ModeThresholds
from gyf.tasks.registry import SHIPPED_POLICIES
from gyf.tasks.observations import projected_gravity
from gyf.tasks.scenarios import (
    DROP_CLEARANCE_M,
    EVAL_SCENARIOS,
    RELEASE_CLEARANCE_M,
    RELEASE_PITCHES_DEG,
    Scenario,
    axis_angle_quat,
    fixed_pose_sampler,
    get_scenario,
    quat_mul,
)

CELL_FORMAT = 2  # raised when what a cell stores changes, so old caches rerun
REQUIRED_POLICIES = ("standing", "transition", "recovery", "planner")
ABLATION_POLICY = "transition_noball"
# How each policy file is made (the first thing a user sees when one is missing).
PRODUCED_BY = {**SHIPPED_POLICIES, "planner": "gyf train planner --ship"}

METRICS_I = (
    ("peak_contact_force_n", "contact force [N]"),
    ("peak_base_jerk_m_s3", "jerk [m/s³]"),
    ("peak_base_net_force_n", "net force [N]"),
)
METRICS_II = (("peak_base_acc_m_s2", "peak acc [m/s²]"), ("peak_base_jerk_m_s3", "peak jerk [m/s³]"))
# Our controller -> (label in the report, the paper's row it is compared with).
METHODS = {
    "gyf": ("GYF", "gyf"),
    "standing": ("Standing", "standing"),
    "gyf-damping": ("Damping", "damping"),
    "damping": ("Damping from the handover", "damping"),
    "gyf-noball": ("GYF w/o transition", None),
    "gyf-damping-kd40": ("Damping, Kd 40 (code)", "damping"),
}
TABLE_I_EXTRA = ("gyf-damping-kd40",)  # Table I rows only: the official code's Damping (Kp 0, Kd 40)
# Table I's scenarios; the official code's near-upright falls are compared with the paper's drop row.
TABLE_I_SCENARIOS = (*EVAL_SCENARIOS, "drop_code")
PAPER_SCENARIO = {"drop_code": "drop"}
PROTOCOLS = ("physics", "paper")
THIGH_JOINTS = np.array([1, 4, 7, 10])  # thigh of FR, FL, RR, RL in the 12 joints
# Phase-plane attraction regions: the classifier's g_z bands (``ModeThresholds``) times the mode's
# nominal mean thigh angle +- this; drawn to read the plot, not computed basins of attraction.
REGION_THIGH_HALF_WIDTH_RAD = 0.5
BALL3 = "ball3"
ABLATION_WINDOW_S = 2.0  # after the ball has left the scene


@dataclass(frozen=True)
class PolicyFiles:
    """Policy files; each left out is the shipped one (gyf/policies/<name>.pt)."""

    standing: Path | None = None
    """The working policy (GYF's working slot and the Standing baseline)."""
    transition: Path | None = None
    recovery: Path | None = None
    planner: Path | None = None
    transition_noball: Path | None = None
    """The ablation's transition controller (trained on train_noball); when missing its section says so."""


@dataclass(frozen=True)
class ReproduceCfg:
    """The paper's tables and figures: DIR/report.md with PNGs and CSVs; finished cells are reused."""

    rollouts: int = 5000
    """Rollouts per cell (the paper: 5000 per value and per curve)."""
    seed: int = 0
    out: Path = Path("runs/reproduce")
    envs: int = 250
    """Environments stepped together (the seed stream depends on it, so it is part of each cell's key)."""
    threads: int = 2
    """MuJoCo threads."""
    torch_threads: int = 1
    """Policy inference threads: on (envs, 138) batches one thread is fastest and leaves the cores to MuJoCo."""
    policies: PolicyFiles = field(default_factory=PolicyFiles)
    plain_damping: bool = True
    """Also run the built-in damping controller taking over at the scenario's handover (a second Damping row)."""


def _phase_start(name: str, quat_wxyz: np.ndarray, q: np.ndarray, clearance_m: float, doc: str) -> Scenario:
    return Scenario(f"phase_{name}", fixed_pose_sampler(quat_wxyz, q, clearance_m, doc), SceneCfg())


def _tilted(roll_deg: float = 0.0, pitch_deg: float = 0.0) -> np.ndarray:
    """(4,) wxyz: the regular orientation rolled about x or pitched about y (positive = nose down)."""
    roll = axis_angle_quat(np.array([1.0, 0.0, 0.0]), np.array([np.deg2rad(roll_deg)]))
    pitch = axis_angle_quat(np.array([0.0, 1.0, 0.0]), np.array([np.deg2rad(pitch_deg)]))
    return quat_mul(roll, pitch)[0]


# Phase-plane starts: label -> fixed start. Drop-like ones hold the regular joint pose 0.1 m up
# (as ``drop``) at fixed orientations spread over g_z; "standing" rests in the standing mode.
PHASE_STARTS = {
    "standing": _phase_start("standing", STANDING.quat_wxyz, STANDING.q, RELEASE_CLEARANCE_M, "In the standing mode"),
    **{
        label: _phase_start(name, quat, REGULAR.q, DROP_CLEARANCE_M, f"{label}, regular joint pose, 0.1 m up")
        for label, name, quat in (
            ("nose down 60°", "nosedown60", _tilted(pitch_deg=60)),
            ("on its side (roll 90°)", "roll90", _tilted(roll_deg=90)),
            ("tail down 120°", "taildown120", _tilted(pitch_deg=-120)),
            ("roll 135°", "roll135", _tilted(roll_deg=135)),
            ("upside down", "roll180", _tilted(roll_deg=180)),
        )
    },
}
PHASE_CONTROLLERS = ("gyf", "standing")


def phase_regions(th: ModeThresholds = ModeThresholds()) -> list[plots.Region]:
    """The three attraction regions as (label, g_z range, mean-thigh range rad), the paper's A, B, C."""
    w = REGION_THIGH_HALF_WIDTH_RAD

    def thigh(nominal) -> tuple[float, float]:
        m = float(nominal.q[THIGH_JOINTS].mean())
        return (m - w, m + w)

    return [
        ("A regular", (-1.0, -th.gz_flat), thigh(REGULAR)),
        ("B standing", (-th.gz_upright, th.gz_upright), thigh(STANDING)),
        ("C reversed", (th.gz_flat, 1.0), thigh(REVERSED)),
    ]


# --- pure analysis (tests/test_reproduce.py checks these by hand) --------------------------


def reduction_pct(ours: float, baseline: float) -> float | None:
    """How much lower ``ours`` is than ``baseline``, in percent of the baseline (negative = lower);
    None for a zero baseline (nothing counted, e.g. a guardian that chose recovery at once)."""
    return None if baseline == 0 else 100.0 * (ours - baseline) / baseline


def clearly_lower(a: dict, b: dict) -> bool:
    """Whether mean a is below mean b by more than 1.96 standard errors of the difference.

    a, b: {"mean", "std", "n"}. Unpaired, so conservative: every method sees the same seeded
    starts, and a paired test would find smaller differences significant.
    """
    se = np.sqrt(a["std"] ** 2 / a["n"] + b["std"] ** 2 / b["n"])
    return bool(b["mean"] - a["mean"] > 1.96 * se)


def phase_coordinates(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """qpos (..., 19) -> projected gravity z in the body frame (...,) and mean thigh angle (...,) rad."""
    quat = qpos[..., 3:7].reshape(-1, 4).astype(np.float64)
    gz = projected_gravity(quat)[:, 2].reshape(qpos.shape[:-1])
    return gz, qpos[..., 7 + THIGH_JOINTS].mean(axis=-1)


def mean_trajectory(gravity_z: np.ndarray, thigh_rad: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Average over the ``ok`` (N,) rollouts of (N, T) g_z and thigh angle -> (T, 2) = (thigh, g_z); NaN if none."""
    if not ok.any():
        return np.full((gravity_z.shape[1], 2), np.nan)
    return np.stack([thigh_rad[ok].mean(axis=0), gravity_z[ok].mean(axis=0)], axis=1)


def mean_std(series: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std over the ``ok`` (N,) rows of (N, T), ignoring NaN padding; NaN where no value."""
    x = series[ok].astype(np.float64)
    finite = np.isfinite(x)
    n = finite.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(finite, x, 0.0).sum(axis=0) / n
        var = np.where(finite, (x - mean) ** 2, 0.0).sum(axis=0) / n
    return mean, np.sqrt(var)


def ball_gone_substep(ball_present: np.ndarray) -> np.ndarray:
    """(N, K + 1) control-rate presence -> (N,) first physics substep after the ball left the scene, -1 if never."""
    left = ball_present[:, :-1] & ~ball_present[:, 1:]  # (N, K): the ball left during step k + 1
    k = np.argmax(left, axis=1) + 1
    return np.where(left.any(axis=1), k * SUBSTEPS, -1)


def align_from(series: np.ndarray, start: np.ndarray, length: int) -> np.ndarray:
    """Rows of (N, T) from start (N,) on, (N, length), NaN past each row's end or where start < 0."""
    out = np.full((len(series), length), np.nan)
    for i, s in enumerate(start):
        if s >= 0:
            seg = series[i, s : s + length]
            out[i, : len(seg)] = seg
    return out


# --- policies and cells ----------------------------------------------------------------


def resolve_policies(files: PolicyFiles) -> tuple[dict[str, Path], list[str]]:
    """Policy name -> file for every file that exists, and a one-line note if the ablation policy is missing.

    A missing required policy is a ``UserError`` naming the file and the command that makes it.
    """
    paths = {name: getattr(files, name) or shipped_policy_path(name) for name in (*REQUIRED_POLICIES, ABLATION_POLICY)}
    missing = [n for n in REQUIRED_POLICIES if not Path(paths[n]).is_file()]
    if missing:
        raise UserError(
            "missing policy file(s): " + "; ".join(f"{shown_path(paths[n])} (made by: {PRODUCED_BY[n]})" for n in missing)
        )
    notes = []
    if not Path(paths[ABLATION_POLICY]).is_file():
        notes.append(f"policy file {shown_path(paths[ABLATION_POLICY])} not found (made by: {PRODUCED_BY[ABLATION_POLICY]})")
        del paths[ABLATION_POLICY]
    return {n: Path(p) for n, p in paths.items()}, notes


def shown_path(path: Path) -> str:
    """``path`` relative to the working directory where it lies below it (reports stay machine-independent)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass(frozen=True)
class Cell:
    """One controller on one scenario; ``record_states`` also stores phase-plane coordinates and the ball."""

    controller: str
    scenario: Scenario
    record_states: bool = False
    paper_protocol: bool = False
    """A Table I cell: its summary must hold the paper protocol's peaks (older caches lack them)."""

    @property
    def policies(self) -> tuple[str, ...]:
        """Policy files the cell loads: the controller's, and the working stand-in's before a handover."""
        stand_in = needs_stand_in(self.controller, self.scenario.handover)
        return tuple(sorted({*policies_used(self.controller), *(policies_used("standing") if stand_in else ())}))

    def dir(self, out: Path) -> Path:
        return out / "cells" / self.scenario.name / self.controller


def plan_cells(cfg: ReproduceCfg, ablation: bool) -> list[Cell]:
    """Every cell the report needs, each once (the ball-3 GYF cell serves two figures)."""
    baselines = ("standing", "gyf-damping", *(("damping",) if cfg.plain_damping else ()))
    cells = [Cell(c, get_scenario(sc), paper_protocol=True) for sc in TABLE_I_SCENARIOS for c in ("gyf", *baselines, *TABLE_I_EXTRA)]
    cells += [Cell(c, start, True) for start in PHASE_STARTS.values() for c in PHASE_CONTROLLERS]
    cells += [Cell(c, get_scenario(BALL3), True) for c in ("gyf", *baselines, *(("gyf-noball",) if ablation else ()))]
    cells += [Cell(c, get_scenario(f"release{a}")) for a in RELEASE_PITCHES_DEG for c in ("gyf", *baselines)]
    return cells


def cell_key(cell: Cell, cfg: ReproduceCfg, hashes: dict[str, str]) -> dict:
    key = {
        "format": CELL_FORMAT,
        "controller": cell.controller,
        "scenario": cell.scenario.name,
        "rollouts": cfg.rollouts,
        "seed": cfg.seed,
        "envs": cfg.envs,
        "record_states": cell.record_states,
        "policies": {n: hashes[n] for n in cell.policies},
    }
    if cell.paper_protocol:
        key["paper_protocol"] = True
    return key


def is_cached(d: Path, key: dict) -> bool:
    try:
        return json.loads((d / "cell.json").read_text()) == key and (d / "summary.json").is_file()
    except (OSError, json.JSONDecodeError):
        return False


def reduce_cell(cell: Cell, result: EvalResult) -> dict[str, np.ndarray]:
    """The cell's figure data, reduced over its stable rollouts.

    With recorded states: ``phase`` (K + 1, 2) the mean (thigh, g_z) trajectory. On ``ball3``
    also, from the ball's launch, ``launch_{contact,torque}_{mean,std}`` (T,) and
    ``launch_torque_avg`` (); and from the substep the ball left the scene, over the rollouts
    where it did, ``after_{contact,torque}_{mean,std}`` (L,), ``after_peak_{mean,std}`` () of each
    rollout's peak and ``after_rollouts`` ().
    """
    out: dict[str, np.ndarray] = {}
    ok = ~result.unstable
    if result.states is not None:
        gz, thigh = phase_coordinates(result.states.qpos)
        out["phase"] = mean_trajectory(gz, thigh, ok)
    if cell.scenario.name == BALL3:
        launch = int(round(cell.scenario.working_s / CONTROL_DT_S)) * SUBSTEPS  # first substep of the ball's flight
        contact, torque = result.contact_series_n, result.torque_series_nm
        out["launch_contact_mean"], out["launch_contact_std"] = mean_std(contact[:, launch:], ok)
        out["launch_torque_mean"], out["launch_torque_std"] = mean_std(torque[:, launch:], ok)
        out["launch_torque_avg"] = np.array(float(torque[ok, launch:].mean()) if ok.any() else np.nan)
        start = ball_gone_substep(result.states.ball_present)
        after = ok & (start >= 0)
        length = int(round(ABLATION_WINDOW_S / PHYSICS_DT_S))
        cf = align_from(contact, start, length)  # (N, length), NaN past the rollout's end
        out["after_contact_mean"], out["after_contact_std"] = mean_std(cf, after)
        out["after_torque_mean"], out["after_torque_std"] = mean_std(align_from(torque, start, length), after)
        peaks = np.where(np.isfinite(cf), cf, -np.inf)[after].max(axis=1) if after.any() else np.array([np.nan])
        out["after_peak_mean"], out["after_peak_std"] = np.array(peaks.mean()), np.array(peaks.std())
        out["after_rollouts"] = np.array(int(after.sum()))
    return out


def run_cell(cell: Cell, cfg: ReproduceCfg, files: dict[str, Path], key: dict, progress: Progress) -> None:
    """Run the cell's rollouts and write its folder; cell.json last, so an interrupted cell reruns."""
    d = cell.dir(cfg.out)
    (d / "cell.json").unlink(missing_ok=True)
    before = set(progress.task_ids)
    env_cfg = EnvCfg(num_envs=cfg.envs, nthread=cfg.threads)
    result = run_rollouts(
        cell.controller, cell.scenario, cfg.rollouts, cfg.seed, env_cfg,
        policies=files, record_states=cell.record_states, progress=progress,
    )
    for task in set(progress.task_ids) - before:
        progress.remove_task(task)
    d.mkdir(parents=True, exist_ok=True)
    (d / "summary.json").write_text(json.dumps(result.summary, indent=2) + "\n")
    np.savez_compressed(d / "reduced.npz", **reduce_cell(cell, result))
    (d / "cell.json").write_text(json.dumps(key, indent=2) + "\n")


# --- report sections: each returns markdown and writes its CSV / PNG --------------------


def _summary(cfg: ReproduceCfg, controller: str, scenario: str) -> dict:
    return json.loads((cfg.out / "cells" / scenario / controller / "summary.json").read_text())


def _stat(m: dict) -> str:
    """A {mean, std} as "mean ± std"."""
    return "-" if m["mean"] is None else f"{m['mean']:.0f} ± {m['std']:.0f}"


def _modes(s: dict) -> str:
    f = s["final_mode_fraction"]
    return " / ".join(f"{100 * f[k]:.0f}%" for k in ("regular", "reversed", "standing", "none"))


def _sample(s: dict, key: str, protocol: str = "physics") -> dict:
    """A cell's metric as {"mean", "std", "n"}, n its stable rollouts."""
    m = _metric(s, key, protocol)
    return {"mean": m["mean"], "std": m["std"], "n": s["rollouts"] - s["unstable_resets"]}


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{v:+.0f} %"


def _md_table(header: list[str], rows: list[list]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    return lines + ["| " + " | ".join(map(str, r)) + " |" for r in rows]


def _write_csv(path: Path, header: list[str], rows: list[list]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


MODES_HEAD = "final mode reg / rev / stand / none"


def _metric(s: dict, key: str, protocol: str) -> dict:
    """A summary's {mean, std} of ``key`` under ``protocol`` ("physics" or "paper")."""
    return s[key] if protocol == "physics" else s["paper_protocol"][key]


def _reductions(cfg: ReproduceCfg, methods: tuple[str, ...], protocol: str) -> list[tuple]:
    """(scenario, baseline, metric index, ours %, paper %, clearly lower) for GYF against each baseline."""
    out = []
    for sc in TABLE_I_SCENARIOS:
        gyf = _summary(cfg, "gyf", sc)
        for c in methods[1:]:
            base, paper_row = _summary(cfg, c, sc), METHODS[c][1]
            paper_sc = PAPER_SCENARIO.get(sc, sc)
            for i, (key, _) in enumerate(METRICS_I):
                m, mb = _metric(gyf, key, protocol)["mean"], _metric(base, key, protocol)["mean"]
                ours = None if m is None or mb is None else reduction_pct(m, mb)
                paper = reduction_pct(PAPER_TABLE_I[(paper_sc, "gyf")][i][0], PAPER_TABLE_I[(paper_sc, paper_row)][i][0])
                clear = ours is not None and clearly_lower(_sample(gyf, key, protocol), _sample(base, key, protocol))
                out.append((sc, c, i, ours, paper, clear))
    return out


def _table_i_protocol(cfg: ReproduceCfg, methods: tuple[str, ...], protocol: str) -> tuple[list[str], list[str]]:
    """One protocol's Table I and reductions as markdown lines (CSV rows appended to the report's CSVs)."""
    head = ["scenario", "method", "controller", "rollouts"]
    for _, label in METRICS_I:
        head += [f"ours {label}", f"paper {label}"]
    md_rows = []
    for sc in TABLE_I_SCENARIOS:
        for c in methods:
            s, (label, paper_row) = _summary(cfg, c, sc), METHODS[c]
            md = [sc, label, f"`{c}`", s["rollouts"]]
            for (key, _), (pm, psd) in zip(METRICS_I, PAPER_TABLE_I[(PAPER_SCENARIO.get(sc, sc), paper_row)]):
                md += [_stat(_metric(s, key, protocol)), f"{pm:.0f} ± {psd:.0f}"]
            md_rows.append(md + [_modes(s), s["unstable_resets"]])
    red_head = ["scenario", "GYF vs"] + [f"{w} {label}" for _, label in METRICS_I for w in ("ours", "paper")]
    red_md: dict[tuple[str, str], list] = {}
    short = []
    by_pair: dict[tuple[str, str], dict[str, list[str]]] = {}
    for sc, c, i, ours, paper, clear in _reductions(cfg, methods, protocol):
        row = red_md.setdefault((sc, c), [sc, METHODS[c][0]])
        row += [_pct(ours) + ("" if clear or ours is None or ours >= 0 else " (n.s.)"), _pct(paper)]
        what = f"{METRICS_I[i][1].split(' [')[0]} {_pct(ours)} (paper {_pct(paper)})"
        kinds = by_pair.setdefault((sc, c), {"worse": [], "unclear": [], "weaker": []})
        if ours is not None and ours >= 0:
            kinds["worse"].append(what)
        elif ours is not None and not clear:
            kinds["unclear"].append(what)
        elif ours is not None and ours > paper / 2:
            kinds["weaker"].append(what)
    for (sc, c), kinds in by_pair.items():
        label, tag = METHODS[c][0], f"{protocol} protocol, {sc}"
        if kinds["worse"]:
            short.append(f"{tag}: GYF is not lower than {label} in " + ", ".join(kinds["worse"]))
        if kinds["unclear"]:
            short.append(
                f"{tag}: GYF is lower than {label}, but by less than 1.96 standard errors of the difference, in "
                + ", ".join(kinds["unclear"])
            )
        if kinds["weaker"]:
            short.append(f"{tag}: GYF's reduction against {label} is under half the paper's in " + ", ".join(kinds["weaker"]))
    md = [
        *_md_table(head + [MODES_HEAD, "unstable"], md_rows),
        "",
        "GYF's change against each baseline (negative = GYF lower), ours and the paper's; (n.s.): lower by less "
        "than 1.96 standard errors of the difference of the means (unpaired, so conservative):",
        "",
        *_md_table(red_head, list(red_md.values())),
    ]
    return md, short


def gap_closed(physics: float | None, paper_protocol: float | None, paper: float) -> float | None:
    """Share (%) of the gap between our physics-protocol reduction and the paper's that the paper's
    protocol closes: 0 = no change, 100 = the paper's reduction reached, negative = the gap widens.
    None when either of ours is missing or there is no gap."""
    if physics is None or paper_protocol is None or paper == physics:
        return None
    return 100.0 * (paper_protocol - physics) / (paper - physics)


def table_i(cfg: ReproduceCfg, methods: tuple[str, ...]) -> tuple[str, list[str]]:
    """Table I and GYF's reductions under both protocols, each next to the paper's, and how much of the gap
    to the paper's reductions its protocol closes; returns markdown and where we fall short."""
    csv_head = ["protocol", "scenario", "method", "controller", "rollouts"]
    for key, _ in METRICS_I:
        csv_head += [f"{key}_mean", f"{key}_std", f"paper_{key}_mean", f"paper_{key}_std"]
    csv_rows, red_rows, sections, short = [], [], [], []
    for protocol in PROTOCOLS:
        for sc in TABLE_I_SCENARIOS:
            for c in methods:
                s, (label, paper_row) = _summary(cfg, c, sc), METHODS[c]
                row = [protocol, sc, label, c, s["rollouts"]]
                for (key, _), (pm, psd) in zip(METRICS_I, PAPER_TABLE_I[(PAPER_SCENARIO.get(sc, sc), paper_row)]):
                    m = _metric(s, key, protocol)
                    row += [m["mean"], m["std"], pm, psd]
                csv_rows.append(row + [s["unstable_resets"]])
        red_rows += [[protocol, sc, METHODS[c][0], c, METRICS_I[i][0], ours, paper, clear]
                     for sc, c, i, ours, paper, clear in _reductions(cfg, methods, protocol)]
        md, sh = _table_i_protocol(cfg, methods, protocol)
        sections.append((protocol, md))
        short += sh
    _write_csv(cfg.out / "table_i.csv", csv_head + ["unstable_resets"], csv_rows)
    _write_csv(
        cfg.out / "table_i_reductions.csv",
        ["protocol", "scenario", "baseline", "controller", "metric", "ours_pct", "paper_pct", "clearly_lower"],
        red_rows,
    )
    phys = {(sc, c, i): (o, p) for sc, c, i, o, p, _ in _reductions(cfg, methods, "physics")}
    gap_md = []
    for sc, c, i, ours, paper, _ in _reductions(cfg, methods, "paper"):
        o_phys = phys[(sc, c, i)][0]
        closed = gap_closed(o_phys, ours, paper)
        gap_md.append([sc, METHODS[c][0], METRICS_I[i][1].split(" [")[0], _pct(paper), _pct(o_phys), _pct(ours),
                       "-" if closed is None else f"{closed:.0f} %"])
    md = [
        "## Table I: simulation, GYF against the baselines",
        "",
        f"Peaks from the scenario's handover to the end, mean ± std over the stable rollouts of {cfg.rollouts} "
        "(paper: 5000), under two protocols (`docs/simulation.md`, 'Metrics'). **Physics protocol** (ours): maxima "
        "over the 5 ms physics steps of 3-D magnitudes, ground contacts only. **Paper protocol** (its official "
        "code's, facts sheet 8.2): one sample per 20 ms control step, vertical components only, every contact on "
        "the 13 non-foot bodies counted (the ball's too), the trunk's acceleration and jerk as 20 ms differences of "
        "its vertical velocity, net force 5.204 kg × |a_z|. Paper values are its Table I; every Damping row is "
        "compared with its Damping row, and `drop_code` (the official code's near-upright falls) with its `drop` row.",
        "",
    ]
    for protocol, lines in sections:
        md += [f"### {protocol.capitalize()} protocol", "", *lines, ""]
    md += [
        "### How much of the gap to the paper's reductions its protocol closes",
        "",
        "Per cell: the paper's reduction, ours under each protocol, and the share of the gap between our "
        "physics-protocol reduction and the paper's that measuring like the paper closes (100 %: the paper's "
        "reduction reached; negative: the gap widens).",
        "",
        *_md_table(["scenario", "GYF vs", "metric", "paper", "ours, physics", "ours, paper protocol", "gap closed"], gap_md),
        "",
        "CSV: `table_i.csv`, `table_i_reductions.csv` (a `protocol` column each).",
    ]
    return "\n".join(md) + "\n", short


def phase_plane(cfg: ReproduceCfg) -> str:
    panels: dict[str, dict[str, np.ndarray]] = {}
    csv_rows, ends = [], []
    for c in PHASE_CONTROLLERS:
        label = METHODS[c][0]
        panels[label] = {}
        for start, sc in PHASE_STARTS.items():
            curve = _reduced(cfg.out / "cells" / sc.name / c)["phase"]  # (T, 2)
            panels[label][start] = curve
            t = np.arange(len(curve)) * CONTROL_DT_S
            csv_rows += [[c, start, f"{ti:.2f}", f"{x:.4f}", f"{y:.4f}"] for ti, (x, y) in zip(t, curve)]
            (x0, y0), (x1, y1) = curve[0], curve[-1]
            modes = _modes(_summary(cfg, c, sc.name))
            ends.append([label, start, f"{y0:+.2f}, {x0:.2f}", f"{y1:+.2f}, {x1:.2f}", modes])
    _write_csv(cfg.out / "phase_plane.csv", ["controller", "start", "t_s", "mean_thigh_rad", "gravity_z"], csv_rows)
    regions = phase_regions()
    plots.phase_plane_figure(
        panels, regions, cfg.out / "phase_plane.png",
        f"mean of {cfg.rollouts} rollouts per start, 3 s; red dot: start, triangle: end",
    )
    region_txt = "; ".join(
        f"{lab}: g_z {g[0]:+.1f}…{g[1]:+.1f}, thigh {q[0]:.2f}…{q[1]:.2f} rad" for lab, g, q in regions
    )
    md = [
        "## Phase plane: stable-mode transitions",
        "",
        "![phase plane](phase_plane.png)",
        "",
        "g_z is the z component of the unit gravity vector in the trunk frame (-1 regular, +1 reversed, 0 standing); "
        "the x axis is the mean of the four thigh joints. Each curve is the mean over the stable rollouts of "
        f"{cfg.rollouts} from one fixed start (domain randomization and observation noise make them differ), 3 s. "
        "Drop-like starts hold the regular joint pose 0.1 m above the ground; `standing` rests in the standing mode. "
        "Averaging mixes rollouts that end in different modes, so a curve can end between regions; the final-mode "
        "shares below say how they split.",
        "",
        "Shaded regions (the paper's A, B, C) are the mode classifier's g_z bands times the nominal pose's mean thigh "
        f"angle ± {REGION_THIGH_HALF_WIDTH_RAD} rad, drawn to read the plot, not computed basins: {region_txt}.",
        "",
        *_md_table(["method", "start", "start g_z, thigh", "end g_z, thigh", MODES_HEAD], ends),
        "",
        "The paper's figure shows GYF moving between regions and the Standing policy never reaching C (reversed). "
        "CSV: `phase_plane.csv`.",
    ]
    return "\n".join(md) + "\n"


def _reduced(d: Path) -> dict[str, np.ndarray]:
    with np.load(d / "reduced.npz") as f:
        return {k: f[k] for k in f.files}


Band = tuple[np.ndarray, np.ndarray]  # mean (T,), std (T,)


def _curves(
    cfg: ReproduceCfg, name: str, t_s: np.ndarray, contact: dict[str, Band], torque: dict[str, Band], title: str,
    xlabel: str,
) -> None:
    """``name``.csv and ``name``.png (two panels) from controller -> contact and torque bands."""
    header = ["t_s"]
    for c in contact:
        header += [f"{c}_contact_n_mean", f"{c}_contact_n_std", f"{c}_torque_nm_mean", f"{c}_torque_nm_std"]
    cols = [v for c in contact for v in (*contact[c], *torque[c])]  # in the header's order
    rows = [[f"{ti:.3f}"] + [f"{v[i]:.3f}" for v in cols] for i, ti in enumerate(t_s)]
    _write_csv(cfg.out / f"{name}.csv", header, rows)
    panels = {
        "non-foot contact force [N]": {METHODS[c][0]: band for c, band in contact.items()},
        "joint torque magnitude |τ| [N·m]": {METHODS[c][0]: band for c, band in torque.items()},
    }
    plots.band_figure(t_s, panels, cfg.out / f"{name}.png", title, xlabel)


def contact_torque(cfg: ReproduceCfg, methods: tuple[str, ...]) -> str:
    contact, torque, rows = {}, {}, []
    for c in methods:
        r, label = _reduced(cfg.out / "cells" / BALL3 / c), METHODS[c][0]
        contact[c] = r["launch_contact_mean"], r["launch_contact_std"]
        torque[c] = r["launch_torque_mean"], r["launch_torque_std"]
        summ = _summary(cfg, c, BALL3)
        peak = _stat(summ["peak_contact_force_n"])
        rows.append([label, peak, f"{np.nanmax(contact[c][0]):.0f}", f"{float(r['launch_torque_avg']):.1f}", _modes(summ)])
    t = np.arange(len(next(iter(contact.values()))[0])) * PHYSICS_DT_S
    _curves(
        cfg, "contact_torque_ball3", t, contact, torque, f"ball at 3 m/s, mean ± std of {cfg.rollouts} rollouts",
        "time since the ball's launch [s]",
    )
    md = [
        "## Contact force and torque over time, ball at 3 m/s",
        "",
        "![contact force and torque](contact_torque_ball3.png)",
        "",
        "Scenario `ball3`: standing 1 s (the working policy), then the 10 kg ball at 3 m/s from a random direction; "
        "curves at physics rate (200 Hz) from the launch, mean ± std over the stable rollouts. The torque magnitude "
        "is the 2-norm over the 12 joints.",
        "",
        *_md_table(
            ["method", "peak contact force [N] (per rollout)", "peak of the mean curve [N]",
             "mean torque magnitude [N·m]", MODES_HEAD],
            rows,
        ),
        "",
        "The paper (Fig. 'Comparison based on contact forces and torques') gives no numbers: GYF's contact force "
        "mean and variance well below both baselines, Damping's torque below GYF's, the Standing policy's torque "
        "high early on. CSV: `contact_torque_ball3.csv`.",
    ]
    return "\n".join(md) + "\n"


def ablation(cfg: ReproduceCfg, notes: list[str]) -> tuple[str, list[str]]:
    """The ablation's section; returns markdown and, where GYF is not clearly below GYF w/o transition, that."""
    head = ["## Ablation: GYF w/o transition, ball at 3 m/s", ""]
    if notes:
        missing = "**Not run**: " + "; ".join(notes) + ". Nothing in this section is estimated or substituted."
        return "\n".join(head + [missing, ""]) + "\n", []
    length = int(round(ABLATION_WINDOW_S / PHYSICS_DT_S))
    contact, torque, rows, peaks, curve_peaks = {}, {}, [], {}, {}
    for c in ("gyf", "gyf-noball"):
        r, label = _reduced(cfg.out / "cells" / BALL3 / c), METHODS[c][0]
        contact[c] = r["after_contact_mean"], r["after_contact_std"]
        torque[c] = r["after_torque_mean"], r["after_torque_std"]
        peaks[c] = {"mean": float(r["after_peak_mean"]), "std": float(r["after_peak_std"]), "n": int(r["after_rollouts"])}
        curve_peaks[c] = float(np.nanmax(contact[c][0]))
        peak = f"{peaks[c]['mean']:.0f} ± {peaks[c]['std']:.0f}"
        rows.append([label, peaks[c]["n"], peak, f"{curve_peaks[c]:.0f}"])
    change = peaks["gyf"]["mean"] / peaks["gyf-noball"]["mean"] - 1.0
    curve_change = curve_peaks["gyf"] / curve_peaks["gyf-noball"] - 1.0
    if clearly_lower(peaks["gyf"], peaks["gyf-noball"]):
        verdict, short = "lower, beyond 1.96 standard errors", []
    elif clearly_lower(peaks["gyf-noball"], peaks["gyf"]):
        verdict = "higher, beyond 1.96 standard errors"
        short = [f"ablation: GYF's peak contact force after the ball left is {change:+.0%} against GYF w/o transition's"]
    else:
        verdict = "within 1.96 standard errors (n.s.)"
        short = [f"ablation: GYF's peak contact force after the ball left is not clearly below GYF w/o transition's ({change:+.0%}, n.s.)"]
    _curves(
        cfg, "ablation_ball3", np.arange(length) * PHYSICS_DT_S, contact, torque,
        f"ball at 3 m/s, after the ball has left; mean ± std of {cfg.rollouts} rollouts",
        "time since the ball left the scene [s]",
    )
    md = head + [
        "![ablation](ablation_ball3.png)",
        "",
        "GYF w/o transition (`gyf-noball`) is the Guardian whose transition controller was trained on "
        "`train_noball` (no ball strikes near the stable modes), everything else as GYF. As in the paper, the "
        "curves start when the ball leaves the scene (it is taken away once it no longer touches the robot, or "
        f"1 s after launch if it missed), so the strike itself is not in them; {ABLATION_WINDOW_S:.0f} s from there.",
        "",
        *_md_table(
            ["method", "rollouts", "peak contact force after the ball left [N]", "peak of the mean curve [N]"], rows
        ),
        "",
        f"GYF's per-rollout peak is {change:+.0%} against GYF w/o transition's ({verdict}); the peak of its mean "
        f"curve {curve_change:+.0%}.",
        "",
        "The paper: GYF w/o transition's contact force has two distinct peaks, GYF's curve is relatively flat, "
        "and GYF does not use larger torques. CSV: `ablation_ball3.csv`.",
    ]
    return "\n".join(md) + "\n", short


def table_ii(cfg: ReproduceCfg, methods: tuple[str, ...]) -> tuple[str, list[str]]:
    """Table II next to the paper's; returns markdown and where GYF is not the lowest (the paper's finding)."""
    head, csv_head = ["pitch", "method", "controller"], ["pitch_deg", "method", "controller"]
    for key, label in METRICS_II:
        head += [f"ours {label}", f"paper {label}"]
        csv_head += [f"{key}_mean", f"{key}_std", f"paper_{key}"]
    md_rows, csv_rows, short = [], [], []
    for a in RELEASE_PITCHES_DEG:
        means = {}
        for c in methods:
            s, (label, paper_row) = _summary(cfg, c, f"release{a}"), METHODS[c]
            md, row = [f"{a}°", label, f"`{c}`"], [a, label, c]
            for (key, _), p in zip(METRICS_II, PAPER_TABLE_II[(a, paper_row)]):
                md += [_stat(s[key]), f"{p:.1f}"]
                row += [s[key]["mean"], s[key]["std"], p]
            means[c] = [s[key]["mean"] for key, _ in METRICS_II]
            md_rows.append(md + [_modes(s)])
            csv_rows.append(row)
        for i, (_, mlabel) in enumerate(METRICS_II):
            g = means["gyf"][i]
            lower = [METHODS[c][0] for c in methods[1:] if None not in (g, means[c][i]) and means[c][i] <= g]
            if lower:
                short.append(f"release at {a}°, {mlabel}: GYF is not the lowest ({', '.join(lower)} at or below it)")
    _write_csv(cfg.out / "table_ii.csv", csv_head, csv_rows)
    md = [
        "## Table II: the real-world release protocol, in simulation",
        "",
        "The paper locks the robot's joints in the standing pose, holds it pitched nose-up from the regular mode, "
        "starts the controller and lets go. Here (scenarios `release45` … `release135`): the standing joint pose, "
        "pitched nose-up by the angle (90° is the standing mode's pitch; beyond it the robot leans backwards), at "
        "rest with its lowest point 1 mm above the ground. The joints are held by PD to the standing pose (Kp 20) "
        "until the controller's first command arrives after the 20 ms action delay; from the first step on the "
        f"controller under test drives. Peaks over the 3 s from the release, mean ± std over {cfg.rollouts} rollouts "
        "(domain randomization and observation noise on). The paper's numbers are the real robot's (GYF: mean of 3 "
        "runs, baselines: 1 run each; its IMU saturates, so the baselines' true peaks may be higher).",
        "",
        *_md_table(head + [MODES_HEAD], md_rows),
        "",
        "CSV: `table_ii.csv`.",
    ]
    return "\n".join(md) + "\n", short


def _method_notes(cfg: ReproduceCfg) -> str:
    lines = [
        "## Methods",
        "",
        "* **GYF** (`gyf`): the Guardian (planner + working, transition, recovery policies) drives from the first "
        "step.",
        "* **Standing** (`standing`): the working policy drives throughout and keeps running while the robot falls.",
        "* **Damping** (`gyf-damping`), the paper's baseline: the same Guardian and planner with the damping "
        "controller (Kp 0, Kd 0.5) in the transition and the recovery slot, so once the planner detects the fall "
        "the robot stays in damping mode.",
        "* **Damping, Kd 40 (code)** (`gyf-damping-kd40`), Table I only: the same with Kp 0, Kd 40, the damping "
        "mode of the paper's official code (facts sheet 8.3), to show which the paper's Damping numbers resemble.",
    ]
    if cfg.plain_damping:
        lines.append(
            "* **Damping from the handover** (`damping`): the built-in damping controller taking over at the "
            "scenario's handover (the ball's first contact, or the start), the working policy standing "
            "before it: `gyf suite`'s Damping."
        )
    lines += [
        "",
        "Every cell uses the same seed, so all methods see the same starts, randomization draws and noise. Under "
        "the physics protocol peak jerk is differenced at the 5 ms physics step, which makes it several times the "
        "paper's for every method; the paper protocol's 20 ms differences are what the paper's values mean "
        "(`docs/simulation.md`, 'Metrics').",
        "",
    ]
    return "\n".join(lines)


def write_report(
    cfg: ReproduceCfg, command: str, cells: list[Cell], files: dict[str, Path], hashes: dict[str, str],
    notes: list[str], wall_s: float, ran: int,
) -> Path:
    methods = ("gyf", "standing", "gyf-damping", *(("damping",) if cfg.plain_damping else ()))
    t1, short_i = table_i(cfg, (*methods, *TABLE_I_EXTRA))
    t2, short_ii = table_ii(cfg, methods)
    abl, short_abl = ablation(cfg, notes)
    sections = [t1, phase_plane(cfg), contact_torque(cfg, methods), abl, t2]
    cell_s = sum(_summary(cfg, c.controller, c.scenario.name)["wall_s"] for c in cells)
    short = [f"* {s}" for s in short_i + short_ii + short_abl] + [f"* ablation not run: {n}" for n in notes]
    head = [
        "# Guardians as You Fall: the paper's experiments in simulation",
        "",
        f"`{command}`",
        "",
        f"* rollouts per cell: **{cfg.rollouts}**, seed {cfg.seed}, {cfg.envs} environments per batch, "
        f"MuJoCo threads {cfg.threads}",
        f"* wall-clock of this invocation: {wall_s:.0f} s ({ran} cells run, {len(cells) - ran} read from `cells/`); "
        f"the cells' own run times add up to {cell_s:.0f} s",
        "",
        *_md_table(["policy", "file", "sha256"], [[n, f"`{shown_path(files[n])}`", f"`{hashes[n][:12]}`"] for n in files]),
        "",
        _method_notes(cfg),
        "## Where we fall short of the paper",
        "",
        *(short or ["* nowhere in Table I's reductions or Table II's ordering"]),
        "",
    ]
    out = cfg.out / "report.md"
    out.write_text("\n".join(head) + "\n" + "\n".join(sections))
    return out


def reproduce(cfg: ReproduceCfg, command: str, show_progress: bool = True) -> Path:
    """Run (or read back) every cell, then write the report; returns DIR/report.md."""
    for name in ("rollouts", "envs", "threads", "torch_threads"):
        if getattr(cfg, name) <= 0:
            raise UserError(f"--{name.replace('_', '-')} must be positive, got {getattr(cfg, name)}")
    files, notes = resolve_policies(cfg.policies)
    for n in notes:
        print(f"gyf reproduce: ablation not run: {n}", file=sys.stderr)
    hashes = {n: sha256(p) for n, p in files.items()}
    torch.set_num_threads(cfg.torch_threads)
    cells = plan_cells(cfg, ablation=ABLATION_POLICY in files)
    t0 = time.perf_counter()
    keys = [cell_key(c, cfg, hashes) for c in cells]
    todo = [(c, k) for c, k in zip(cells, keys) if not is_cached(c.dir(cfg.out), k)]
    if show_progress:
        print(f"{len(cells)} cells, {len(cells) - len(todo)} already in {cfg.out / 'cells'}, {len(todo)} to run")
    with rollout_progress(show_progress) as progress:
        overall = progress.add_task(f"cells 0/{len(todo)}", total=cfg.rollouts * len(todo))
        for i, (cell, key) in enumerate(todo):
            run_cell(cell, cfg, files, key, progress)
            progress.update(overall, advance=cfg.rollouts, description=f"cells {i + 1}/{len(todo)}")
    return write_report(cfg, command, cells, files, hashes, notes, time.perf_counter() - t0, len(todo))
