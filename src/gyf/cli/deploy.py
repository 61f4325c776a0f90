"""Deployment commands: gyf export (one controller, or a whole guardian) and gyf deploy."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import tyro

from gyf.cli.checks import check_model_file, check_names, check_writable_dir, learned
from gyf.errors import UserError


@dataclass(frozen=True)
class ExportCmd:
    """Export a learned controller to ONNX (obs history -> joint targets) and check it against torch."""

    controller: str = "transition"
    out: Path = Path("transition.onnx")
    checkpoint: Path | None = None
    """Policy file or training checkpoint (default: the shipped policy)."""
    guardian: bool = False
    """Export a whole Guardian for ``gyf deploy``: --out is a folder (planner + 3 controllers as ONNX, manifest.json);
    --controller names the guardian (gyf, gyf-noball, gyf-damping; left at transition it means gyf)."""


def run_export(cmd: ExportCmd) -> None:
    from gyf.policy_store import shipped_policy_path
    from gyf.runtime.export import export_onnx

    if cmd.guardian:
        run_export_guardian(cmd)
        return
    learned(cmd.controller)
    if cmd.out.suffix.lower() != ".onnx":
        raise UserError(f"--out must end in .onnx, got {str(cmd.out)!r}")
    check_writable_dir(cmd.out.parent if str(cmd.out.parent) else Path("."))
    r = export_onnx(cmd.checkpoint or shipped_policy_path(cmd.controller), cmd.out)
    if r.max_abs_diff_rad > 1e-4:
        raise UserError(f"ONNX output differs from torch by {r.max_abs_diff_rad:.2e} rad on {r.samples} samples")
    print(
        f"wrote {r.path}; onnxruntime matches torch on {r.samples} observations (max |diff| {r.max_abs_diff_rad:.1e} rad)"
    )


def run_export_guardian(cmd: ExportCmd) -> None:
    from gyf.runtime.guardian_export import export_guardian

    if cmd.checkpoint is not None:
        raise UserError("--guardian exports the shipped policies; --checkpoint does not apply")
    if cmd.out.suffix.lower() == ".onnx":
        raise UserError(f"--guardian writes a folder, got {str(cmd.out)!r}")
    check_writable_dir(cmd.out)
    manifest, checks = export_guardian(cmd.out, "gyf" if cmd.controller == "transition" else cmd.controller)
    for ch in checks:
        if ch.max_abs_diff > 1e-4 or ch.choice_agreement not in (None, 1.0):
            raise UserError(f"{ch.file} differs from torch by {ch.max_abs_diff:.2e} on {ch.samples} recorded inputs")
        print(
            f"{ch.file}: onnxruntime matches torch on {ch.samples} recorded inputs (max |diff| {ch.max_abs_diff:.1e})"
        )
    print(f"wrote {manifest}")


@dataclass(frozen=True)
class DeployCmd:
    """Run an exported guardian in real time on a robot: the simulated Go1 (UDP, own process) or a Go1 (Unitree SDK)."""

    robot: Literal["sim", "go1"] = "sim"
    guardian: Path = Path("runs/guardian")
    """Folder written by gyf export --guardian."""
    scenario: str = "drop"
    """sim: the scenario each rollout starts from (drop, stage, ball, release45 ... release135, ...)."""
    rollouts: int = 1
    """sim: rollouts back to back (3-4 s of real time each)."""
    seed: int = 0
    out: Path = Path("runs/deploy")
    """Run log (run.gyflog) and, for sim, rollouts.csv and summary.json."""
    duration_s: float | None = None
    """Stop after this long (default: sim until the last rollout, go1 until SIGINT/SIGTERM)."""
    randomize: bool = True
    noise: bool = True
    inference_deadline_ms: float = 10.0
    foot_force_threshold: float | None = None
    """Foot contact above this force (default: the manifest's 1 N; the Go1's raw footForce needs its own, e.g. 20)."""
    stop_state_after_s: float | None = None
    """sim fault injection: the robot stops sending state after this long (the watchdog must catch it)."""
    model: Path | None = None
    """sim: another Go1's MJCF (joints named FR_hip_joint ... RL_calf_joint) to simulate instead of gyf's model."""


@dataclass(frozen=True)
class DeployBenchCmd:
    """Time the whole guardian on one core: loop period and inference, p50 / p99 / max."""

    guardian: Path = Path("runs/guardian")
    steps: int = 10_000
    core: int = 0
    """CPU core the loop is pinned to."""


@dataclass(frozen=True)
class DeployPlotCmd:
    """Draw a run log: g_z, the chosen skill, joint targets against positions, loop timing."""

    log: tyro.conf.Positional[Path] = Path("runs/deploy/run.gyflog")
    out: Path | None = None
    """PNG to write (default: the log's name with .png)."""


def run_deploy(cmd: DeployCmd) -> None:
    from gyf.runtime.deploy import run_deploy_cmd

    if cmd.rollouts <= 0:
        raise UserError(f"--rollouts must be positive, got {cmd.rollouts}")
    if cmd.robot == "sim":
        check_names("gyf", cmd.scenario)
    elif cmd.model is not None:
        raise UserError("--model is for the simulated robot (--robot sim)")
    check_model_file(cmd.model)
    check_writable_dir(cmd.out)
    print(run_deploy_cmd(cmd))


def run_deploy_bench(cmd: DeployBenchCmd) -> None:
    from gyf.runtime.bench import bench_guardian

    if cmd.steps <= 0:
        raise UserError(f"--steps must be positive, got {cmd.steps}")
    print(bench_guardian(cmd.guardian, cmd.steps, cmd.core).table())


def run_deploy_plot(cmd: DeployPlotCmd) -> None:
    from gyf.runtime.plot import plot_run

    if not cmd.log.is_file():
        raise UserError(f"run log {str(cmd.log)!r} not found")
    out = cmd.out or cmd.log.with_suffix(".png")
    check_writable_dir(out.parent if str(out.parent) else Path("."))
    print(f"wrote {plot_run(cmd.log, out)}")


DEPLOY_TOOLS: dict[str, tuple[type, Callable[[Any], None]]] = {
    "bench": (DeployBenchCmd, run_deploy_bench),
    "plot": (DeployPlotCmd, run_deploy_plot),
}
