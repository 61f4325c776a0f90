"""The report's cells: which (controller, scenario) runs it needs, their cache keys, and what each keeps.

Every pair is a cell, run once by ``run_rollouts`` into ``DIR/cells/<scenario>/<controller>/``:
``summary.json`` and ``reduced.npz``, what the report's figures need already averaged over the
rollouts (the cell's reducers), so that a 5000-rollout report with its cells stays small enough
to commit and resume from; ``cell.json`` is written last. A cell whose ``cell.json`` matches this
run's key (rollouts, seed, envs, what is recorded, the sha256 of every policy file the cell
loads and of a ``--model`` file) is read back, not rerun; after a code change delete ``DIR/cells`` to rerun.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gyf.controllers.handover import needs_stand_in
from gyf.controllers.registry import policies_used
from gyf.errors import UserError
from gyf.evaluation.report.markdown import md_table
from gyf.evaluation.report.paper import ABLATION_WINDOW_S, BALL3, PHASE_CONTROLLERS, TABLE_I_EXTRA, TABLE_I_SCENARIOS
from gyf.evaluation.report.stats import (
    align_from,
    ball_gone_substep,
    mean_std,
    mean_trajectory,
    phase_coordinates,
    phase_regions,
    region_visits,
)
from gyf.evaluation.runner import EvalResult, rollout_progress, run_rollouts
from gyf.files import sha256_file
from gyf.policy_store import shipped_policy_path
from gyf.progress import LoggedProgress
from gyf.robot.go1_model import PHYSICS_DT_S
from gyf.sim.batch_sim import CONTROL_DT_S, SUBSTEPS
from gyf.tasks.fall_env import EnvCfg
from gyf.tasks.registry import SHIPPED_POLICIES
from gyf.tasks.scenarios import Scenario, get_scenario
from gyf.tasks.starts import PHASE_STARTS, RELEASE_PITCHES_DEG

CELL_FORMAT = 3  # raised when what a cell stores changes, so old caches rerun
REQUIRED_POLICIES = ("standing", "transition", "recovery", "planner")
ABLATION_POLICY = "transition_noball"
# The report's sections, in its order.
SECTIONS = ("table_i", "phase_plane", "contact_torque", "ablation", "table_ii")
# How each policy file is made (the first thing a user sees when one is missing).
PRODUCED_BY = {**SHIPPED_POLICIES, "planner": "gyf train planner --ship"}


@dataclass(frozen=True)
class PolicyFiles:
    """Policy files; each left out is the shipped one (gyf/policies/<name>.pt)."""

    standing: Path | None = None
    """The working policy (GYF's working slot and the Standing baseline)."""
    transition: Path | None = None
    recovery: Path | None = None
    planner: Path | None = None
    transition_noball: Path | None = None
    """The ablation's transition controller (trained without ball strikes); when missing its section says so."""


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
    model: Path | None = None
    """Another Go1's MJCF to simulate instead of gyf's model (its sha256 is part of each cell's key)."""
    sections: tuple[str, ...] = SECTIONS
    """The sections to run and write (table_i, phase_plane, contact_torque, ablation, table_ii): a subset runs
    only their cells, e.g. ``--sections ablation`` for the ablation alone at another seed."""


def resolve_policies(files: PolicyFiles) -> tuple[dict[str, Path], list[str]]:
    """Policy name -> file for every file that exists, and a one-line note if the ablation policy is missing.

    A missing required policy is a ``UserError`` naming the file and the command that makes it.
    """
    paths = {name: getattr(files, name) or shipped_policy_path(name) for name in (*REQUIRED_POLICIES, ABLATION_POLICY)}
    missing = [n for n in REQUIRED_POLICIES if not Path(paths[n]).is_file()]
    if missing:
        raise UserError(
            "missing policy file(s): "
            + "; ".join(f"{shown_path(paths[n])} (made by: {PRODUCED_BY[n]})" for n in missing)
        )
    notes = []
    if not Path(paths[ABLATION_POLICY]).is_file():
        notes.append(
            f"policy file {shown_path(paths[ABLATION_POLICY])} not found (made by: {PRODUCED_BY[ABLATION_POLICY]})"
        )
        del paths[ABLATION_POLICY]
    return {n: Path(p) for n, p in paths.items()}, notes


def shown_path(path: Path) -> str:
    """``path`` relative to the working directory where it lies below it (reports stay machine-independent)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def model_name(model: Path) -> str:
    """A ``--model`` file as the reports name it: its path and the start of its sha256."""
    return f"`{shown_path(model)}` (sha256 `{sha256_file(model)[:12]}`)"


@dataclass(frozen=True)
class Cell:
    """One controller on one scenario; ``record_states`` also stores phase-plane coordinates and the ball."""

    controller: str
    scenario: Scenario
    record_states: bool = False
    paper_protocol: bool = False
    """A Table I cell: its summary must hold the paper protocol's peaks (older caches lack them)."""
    reducers: tuple[str, ...] = ()
    """What it keeps for the figures (``REDUCERS``)."""
    condition: tuple[str, float] | None = None
    """A robustness sweep's (axis, value): its own folder and key, and ``env`` instead of the nominal one."""
    env: EnvCfg | None = None

    @property
    def policies(self) -> tuple[str, ...]:
        """Policy files the cell loads: the controller's, and the working stand-in's before a handover."""
        stand_in = needs_stand_in(self.controller, self.scenario.handover)
        return tuple(sorted({*policies_used(self.controller), *(policies_used("standing") if stand_in else ())}))

    def dir(self, out: Path) -> Path:
        return cell_dir(out, self.controller, self.scenario.name, self.condition)


def cell_dir(out: Path, controller: str, scenario: str, condition: tuple[str, float] | None = None) -> Path:
    """Where a cell lives: ``out/cells[/axis=value]/scenario/controller``."""
    at = () if condition is None else (f"{condition[0]}={condition[1]:g}",)
    return out.joinpath("cells", *at, scenario, controller)


def plan_cells(cfg: ReproduceCfg, ablation: bool) -> list[Cell]:
    """Every cell that ``cfg.sections`` need, each once (the ball-3 GYF cell serves two figures)."""
    baselines = ("standing", "gyf-damping", *(("damping",) if cfg.plain_damping else ()))
    wanted = set(cfg.sections)

    def scenario(name: str) -> Scenario:
        return get_scenario(name, cfg.model)

    cells = []
    if "table_i" in wanted:
        cells += [
            Cell(c, scenario(sc), paper_protocol=True)
            for sc in TABLE_I_SCENARIOS
            for c in ("gyf", *baselines, *TABLE_I_EXTRA)
        ]
    if "phase_plane" in wanted:
        cells += [
            Cell(c, scenario(name), True, reducers=("phase",))
            for name, _ in PHASE_STARTS.values()
            for c in PHASE_CONTROLLERS
        ]
    ball3 = {
        **dict.fromkeys(("gyf", *baselines) if "contact_torque" in wanted else ()),
        **dict.fromkeys(("gyf", "gyf-noball") if ablation and "ablation" in wanted else ()),
    }
    cells += [Cell(c, scenario(BALL3), True, reducers=("phase", "ball3")) for c in ball3]
    if "table_ii" in wanted:
        cells += [Cell(c, scenario(f"release{a}")) for a in RELEASE_PITCHES_DEG for c in ("gyf", *baselines)]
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
    if cell.condition is not None:
        key["condition"] = list(cell.condition)
    if cell.scenario.scene.model_file is not None:  # cells of gyf's own model are not reused
        key["model"] = sha256_file(cell.scenario.scene.model_file)
    return key


def is_cached(d: Path, key: dict) -> bool:
    try:
        return json.loads((d / "cell.json").read_text()) == key and (d / "summary.json").is_file()
    except (OSError, json.JSONDecodeError):
        return False


def reduce_phase(cell: Cell, result: EvalResult) -> dict[str, np.ndarray]:
    """``phase`` (K + 1, 2): the mean (thigh, g_z) trajectory over the stable rollouts;
    ``region_visits`` (R,): the share of them whose trajectory enters each of ``phase_regions()``;
    ``regular_and_reversed`` (): the share that enters both A (regular) and C (reversed)."""
    gz, thigh = phase_coordinates(result.states.qpos)
    ok = ~result.unstable
    visits = region_visits(gz[ok], thigh[ok], phase_regions())  # (n, 3): A, B, C
    share = visits.mean(axis=0) if ok.any() else np.full(visits.shape[1], np.nan)
    both = float((visits[:, 0] & visits[:, 2]).mean()) if ok.any() else np.nan
    return {"phase": mean_trajectory(gz, thigh, ok), "region_visits": share, "regular_and_reversed": np.array(both)}


def reduce_ball3(cell: Cell, result: EvalResult) -> dict[str, np.ndarray]:
    """The ball-3 curves over the stable rollouts: from the ball's launch,
    ``launch_{contact,torque}_{mean,std}`` (T,) and ``launch_torque_avg`` (); from the substep the ball
    left the scene, over the rollouts where it did, ``after_{contact,torque}_{mean,std}`` (L,),
    ``after_peak_{mean,std}`` () of each rollout's peak and ``after_rollouts`` ()."""
    out: dict[str, np.ndarray] = {}
    ok = ~result.unstable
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


# What each cell keeps, by reducer name (``Cell.reducers``).
REDUCERS = {"phase": reduce_phase, "ball3": reduce_ball3}


def reduce_cell(cell: Cell, result: EvalResult) -> dict[str, np.ndarray]:
    """The cell's figure data: every one of its reducers' arrays."""
    return {k: v for name in cell.reducers for k, v in REDUCERS[name](cell, result).items()}


def run_cell(cell: Cell, cfg: ReproduceCfg, files: dict[str, Path], key: dict, progress: LoggedProgress) -> None:
    """Run the cell's rollouts and write its folder; cell.json last, so an interrupted cell reruns."""
    d = cell.dir(cfg.out)
    (d / "cell.json").unlink(missing_ok=True)
    before = set(progress.task_ids)
    env_cfg = cell.env or EnvCfg()
    env_cfg = dataclasses.replace(env_cfg, sim=dataclasses.replace(env_cfg.sim, num_envs=cfg.envs, nthread=cfg.threads))
    result = run_rollouts(
        cell.controller,
        cell.scenario,
        cfg.rollouts,
        cfg.seed,
        env_cfg,
        policies=files,
        record_states=cell.record_states,
        progress=progress,
    )
    for task in set(progress.task_ids) - before:
        progress.remove_task(task)
    d.mkdir(parents=True, exist_ok=True)
    (d / "summary.json").write_text(json.dumps(result.summary, indent=2) + "\n")
    np.savez_compressed(d / "reduced.npz", **reduce_cell(cell, result))
    (d / "cell.json").write_text(json.dumps(key, indent=2) + "\n")


def run_cells(
    cells: list[Cell], cfg: ReproduceCfg, files: dict[str, Path], hashes: dict[str, str], show_progress: bool
) -> int:
    """Run every cell not already in ``cfg.out / "cells"`` under its key; returns how many ran."""
    keys = [cell_key(c, cfg, hashes) for c in cells]
    todo = [(c, k) for c, k in zip(cells, keys) if not is_cached(c.dir(cfg.out), k)]
    if show_progress:
        print(f"{len(cells)} cells, {len(cells) - len(todo)} already in {cfg.out / 'cells'}, {len(todo)} to run")
    with rollout_progress(show_progress) as progress:
        overall = progress.add_task(f"cells 0/{len(todo)}", total=cfg.rollouts * len(todo))
        for i, (cell, key) in enumerate(todo):
            run_cell(cell, cfg, files, key, progress)
            progress.update(overall, advance=cfg.rollouts, description=f"cells {i + 1}/{len(todo)}")
    return len(todo)


def summary(cfg: ReproduceCfg, controller: str, scenario: str, condition: tuple[str, float] | None = None) -> dict:
    """A finished cell's summary (a sweep's with its ``condition``)."""
    return json.loads((cell_dir(cfg.out, controller, scenario, condition) / "summary.json").read_text())


def cells_run_s(cfg: ReproduceCfg, cells: list[Cell]) -> float:
    """The finished cells' own run times added up (s)."""
    return sum(summary(cfg, c.controller, c.scenario.name, c.condition)["wall_s"] for c in cells)


def policy_table(files: dict[str, Path], hashes: dict[str, str]) -> list[str]:
    """The markdown table of the policy files a report used, with the start of each sha256."""
    return md_table(
        ["policy", "file", "sha256"], [[n, f"`{shown_path(files[n])}`", f"`{hashes[n][:12]}`"] for n in files]
    )


def reduced(d: Path) -> dict[str, np.ndarray]:
    with np.load(d / "reduced.npz") as f:
        return {k: f[k] for k in f.files}
