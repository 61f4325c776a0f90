"""``gyf reproduce``: the paper's experiments ("Experimental Results") in one resumable command.

Writes ``DIR/report.md`` with, each next to the paper's numbers:

* **Table I**: GYF, Standing and Damping on stage, ball and drop (contact force, jerk, net force)
  and GYF's reduction against each baseline;
* **phase plane**: g_z against the mean hip-thigh angle from fixed starts, GYF and Standing;
* **contact force and torque magnitude over time**, ball at 3 m/s, GYF against the baselines;
* **ablation** "GYF w/o transition" (transition controller trained without ball strikes), ball at
  3 m/s after the ball has left;
* **Table II**: the real-world release protocol (standing pose, pitched 45-135 deg) in simulation.

Methods: GYF = ``gyf`` (planner, shipped standing/transition/recovery policies); Standing =
``standing`` (the working policy keeps running while the robot falls); Damping = ``gyf-damping``
(the paper's baseline: the same Guardian with damping in the transition and recovery slots, so
once the planner detects the fall the robot stays in damping); with ``plain_damping`` also
``damping`` (the built-in controller taking over at the scenario's handover, the baseline of
``gyf suite``).

Every (controller, scenario) pair is a cell (``cells.py``), run once by ``run_rollouts`` into
``DIR/cells/<scenario>/<controller>/``: ``summary.json`` and ``reduced.npz``, what the report's
figures need already averaged over the rollouts (``reduce_cell``), so that a 5000-rollout report
with its cells stays small enough to commit and resume from; ``cell.json`` is written last. A
cell whose ``cell.json`` matches this run's key (rollouts, seed, envs, what is recorded, the
sha256 of every policy file the cell loads) is read back, not rerun; after a code change delete
``DIR/cells`` to rerun.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import torch

from gyf.errors import UserError
from gyf.evaluation.report.cells import (
    ABLATION_POLICY,
    SECTIONS,
    Cell,
    ReproduceCfg,
    cells_run_s,
    model_name,
    plan_cells,
    policy_table,
    resolve_policies,
    run_cells,
)
from gyf.evaluation.report.curves import ablation, contact_torque
from gyf.evaluation.report.paper import TABLE_I_EXTRA
from gyf.evaluation.report.phase_plane import phase_plane
from gyf.evaluation.report.table_i import table_i
from gyf.evaluation.report.table_ii import table_ii
from gyf.files import sha256_file

__all__ = ["ReproduceCfg", "reproduce", "resolve_policies"]

# What each section compares with the paper, for the shortfalls' summary.
COMPARED = {"table_i": "Table I's reductions", "ablation": "the ablation", "table_ii": "Table II's ordering"}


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
    cfg: ReproduceCfg,
    command: str,
    cells: list[Cell],
    files: dict[str, Path],
    hashes: dict[str, str],
    notes: list[str],
    wall_s: float,
    ran: int,
) -> Path:
    methods = ("gyf", "standing", "gyf-damping", *(("damping",) if cfg.plain_damping else ()))
    writers = {
        "table_i": lambda: table_i(cfg, (*methods, *TABLE_I_EXTRA)),
        "phase_plane": lambda: (phase_plane(cfg), []),
        "contact_torque": lambda: (contact_torque(cfg, methods), []),
        "ablation": lambda: ablation(cfg, notes, files.get(ABLATION_POLICY)),
        "table_ii": lambda: table_ii(cfg, methods),
    }
    written = {name: writers[name]() for name in SECTIONS if name in cfg.sections}  # (markdown, shortfalls)
    sections = [md for md, _ in written.values()]
    cell_s = cells_run_s(cfg, cells)
    short = [f"* {s}" for _, shortfalls in written.values() for s in shortfalls]
    short += [f"* ablation not run: {n}" for n in notes]  # empty unless the ablation section is written
    only = [] if set(cfg.sections) == set(SECTIONS) else [f"* sections: {', '.join(written)} (of {len(SECTIONS)})"]
    head = [
        "# Guardians as You Fall: the paper's experiments in simulation",
        "",
        f"`{command}`",
        "",
        f"* rollouts per cell: **{cfg.rollouts}**, seed {cfg.seed}, {cfg.envs} environments per batch, "
        f"MuJoCo threads {cfg.threads}",
        *only,
        *([f"* robot model: {model_name(cfg.model)}, not gyf's"] if cfg.model else []),
        f"* wall-clock of this invocation: {wall_s:.0f} s ({ran} cells run, {len(cells) - ran} read from `cells/`); "
        f"the cells' own run times add up to {cell_s:.0f} s",
        "",
        *policy_table(files, hashes),
        "",
        _method_notes(cfg),
        "## Where we fall short of the paper",
        "",
        *(short or [f"* nowhere in {' or '.join(COMPARED[n] for n in written if n in COMPARED) or 'these sections'}"]),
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
    unknown = [s for s in cfg.sections if s not in SECTIONS]
    if unknown or not cfg.sections:
        given = f"unknown section {unknown[0]!r}" if unknown else "no section given"
        raise UserError(f"--sections: {given} (choose from {', '.join(SECTIONS)})")
    files, notes = resolve_policies(cfg.policies)
    if "ablation" not in cfg.sections:
        notes = []
    for n in notes:
        print(f"gyf reproduce: ablation not run: {n}", file=sys.stderr)
    hashes = {n: sha256_file(p) for n, p in files.items()}
    torch.set_num_threads(cfg.torch_threads)
    cells = plan_cells(cfg, ablation=ABLATION_POLICY in files)
    t0 = time.perf_counter()
    ran = run_cells(cells, cfg, files, hashes, show_progress)
    return write_report(cfg, command, cells, files, hashes, notes, time.perf_counter() - t0, ran)
