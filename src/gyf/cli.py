"""The ``gyf`` command: ``gyf SUBCOMMAND [--config FILE] [--options]``.

Each subcommand is a typed dataclass parsed by ``tyro``; ``--config FILE``
(TOML or JSON) sets its defaults, and command-line flags override the file.
Every user error ends in one line on stderr and exit status 2.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import re
import shlex
import sys
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import tyro

from gyf.errors import UserError


@dataclass(frozen=True)
class EvalCmd:
    """Run a controller on a scenario and write rollouts.csv, summary.json and series.npz."""

    controller: str = "damping"
    """Controller name (damping, hold, hold-regular, hold-reversed, transition, standing, recovery)."""
    checkpoint: Path | None = None
    """Policy file or training checkpoint for a learned controller (default: the shipped policy)."""
    scenario: str = "drop"
    """stage, ball, ball3, drop, standup, reversed, or a training distribution (train, train_air, ...)."""
    working: str = "standing"
    """Working policy that drives before the handover in stage and ball (the shipped standing policy; 'hold' holds the pose by PD)."""
    rollouts: int = 100
    seed: int = 0
    out: Path = Path("runs/eval")
    envs: int = 250
    """Environments stepped together (memory and speed; results depend on it only through the seed stream)."""
    randomize: bool = True
    """Domain randomization (friction, restitution, Kp/Kd, trunk mass and CoM)."""
    noise: bool = True
    """Observation noise."""
    action_delay_s: float = 0.02
    impratio: float = 100.0
    """Contact model's frictional/normal impedance ratio (the report's 100; training uses 10)."""
    policy: Annotated[tuple[str, ...], tyro.conf.UseAppendAction] = ()
    """NAME=FILE replaces a shipped policy wherever the controller loads it, e.g. transition=runs/train/transition/model_latest.pt inside gyf; repeat the flag for several."""
    threads: int = 2


@dataclass(frozen=True)
class SuiteCmd:
    """Every evaluation scenario with every listed controller; writes a markdown table."""

    controllers: tuple[str, ...] = ("damping", "standing", "transition", "gyf")
    scenarios: tuple[str, ...] = ("stage", "ball", "drop")
    rollouts: int = 5000
    seed: int = 0
    out: Path = Path("runs/suite")
    """Its cells go to OUT/cells (reused when rerun, as gyf reproduce's), the table to OUT/results.md."""
    envs: int = 250
    threads: int = 2


@dataclass(frozen=True)
class BenchCmd:
    """Environment vs raw MuJoCo throughput on the same model; last line is the ratio."""

    envs: int = 64
    seed: int = 0
    threads: int = 2
    repeats: int = 3


@dataclass(frozen=True)
class RenderCmd:
    """Render one rollout offscreen to an mp4."""

    controller: str = "damping"
    checkpoint: Path | None = None
    scenario: str = "drop"
    seed: int = 0
    out: Path = Path("runs/rollout.mp4")
    working: str = "standing"
    """Working policy that drives before the handover in stage and ball (the shipped standing policy; 'hold' holds the pose by PD)."""
    strip: Path | None = None
    """Also write 8 evenly spaced frames side by side to this PNG."""
    width: int = 640
    height: int = 480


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


@dataclass(frozen=True)
class ShipCmd:
    """Copy a training checkpoint's actor into the package as the shipped policy."""

    controller: str = "transition"
    checkpoint: Path = Path("runs/train/transition/model_latest.pt")
    command: str = ""
    """The command line that produced the checkpoint, stored with the policy."""


@dataclass(frozen=True)
class CurvesCmd:
    """Plot a training run's learning curve (progress.csv) to a PNG, or compare several runs."""

    progress: tuple[Path, ...] = (Path("runs/train/transition/progress.csv"),)
    out: Path = Path("docs/img/transition_learning_curve.png")
    title: str = "transition controller"
    labels: tuple[str, ...] = ()
    """One per progress file: draws the runs on shared axes with a legend."""
    x: Literal["steps", "wall"] = "steps"
    """Horizontal axis: environment steps, or wall-clock (to compare training speed)."""
    max_steps: float | None = None
    """Plot each run only up to this many environment steps."""


@dataclass(frozen=True)
class ModelCmd:
    """Write the generated Go1 MJCF (with optional stage and ball) to a file."""

    out: Path = Path("go1.xml")
    stage: bool = False
    ball: bool = False


def _env_cfg(cmd: EvalCmd):
    from gyf.sim.randomization import RandomizationCfg
    from gyf.tasks.fall_env import EnvCfg
    from gyf.tasks.observations import NoiseCfg

    return EnvCfg(
        num_envs=cmd.envs,
        action_delay_s=cmd.action_delay_s,
        nthread=cmd.threads,
        noise=NoiseCfg(enabled=cmd.noise),
        randomization=RandomizationCfg(enabled=cmd.randomize),
        impratio=cmd.impratio,
    )


def _policy_overrides(entries: tuple[str, ...], controller: str, working: str) -> dict[str, Path]:
    """``--policy NAME=FILE`` entries as {name: file}; each name must be a policy the controller
    (or the working policy that stands in before the handover) loads."""
    from gyf.controllers.registry import policies_used

    used = tuple(dict.fromkeys((*policies_used(controller), *policies_used(working))))
    out = {}
    for entry in entries:
        name, sep, file = entry.partition("=")
        if not sep or not file:
            raise UserError(f"--policy expects NAME=FILE, got {entry!r}")
        if name not in used:
            loads = ", ".join(used) if used else "none"
            raise UserError(f"controller {controller!r} loads no policy {name!r} (it loads: {loads})")
        if not Path(file).is_file():
            raise UserError(f"policy file {file!r} not found")
        out[name] = Path(file)
    return out


def _check_impratio(impratio: float, flag: str) -> None:
    if not (math.isfinite(impratio) and impratio > 0):
        raise UserError(f"{flag} must be a positive number, got {impratio}")


def _check_delay(delay_s: float) -> None:
    steps = delay_s / 0.005
    if delay_s < 0 or abs(steps - round(steps)) > 1e-9:
        raise UserError(f"action delay must be a non-negative multiple of the 5 ms physics step, got {delay_s} s")


def _check_names(controller: str, scenario: str) -> None:
    from gyf.controllers.registry import CONTROLLERS
    from gyf.tasks.scenarios import SCENARIOS

    if controller not in CONTROLLERS:
        raise UserError(f"unknown controller {controller!r} (choose from {', '.join(CONTROLLERS)})")
    if scenario not in SCENARIOS:
        raise UserError(f"unknown scenario {scenario!r} (choose from {', '.join(SCENARIOS)})")


def _check_checkpoint(controller: str, checkpoint: Path | None) -> None:
    from gyf.controllers.registry import LEARNED

    if checkpoint is not None and controller not in LEARNED:
        raise UserError(f"controller {controller!r} is not learned and takes no --checkpoint")


def _check_writable_dir(path: Path) -> None:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".gyf_write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise UserError(f"cannot write to {str(path)!r}: {e.strerror or e}") from None


def run_eval(cmd: EvalCmd) -> None:
    from rich.console import Console
    from rich.table import Table

    from gyf.evaluation.runner import METRIC_KEYS, run_rollouts, write_results

    _check_names(cmd.controller, cmd.scenario)
    _check_names(cmd.working, cmd.scenario)
    _check_checkpoint(cmd.controller, cmd.checkpoint)
    _check_delay(cmd.action_delay_s)
    _check_impratio(cmd.impratio, "--impratio")
    policies = _policy_overrides(cmd.policy, cmd.controller, cmd.working)
    for name in ("rollouts", "envs", "threads"):
        if getattr(cmd, name) <= 0:
            raise UserError(f"--{name} must be positive, got {getattr(cmd, name)}")
    _check_writable_dir(cmd.out)
    result = run_rollouts(
        cmd.controller, cmd.scenario, cmd.rollouts, cmd.seed, _env_cfg(cmd), checkpoint=cmd.checkpoint, working=cmd.working,
        policies=policies,
    )
    write_results(result, cmd.out)
    s = result.summary
    table = Table(title=f"{cmd.controller} on {cmd.scenario}: {cmd.rollouts} rollouts, seed {cmd.seed}")
    table.add_column("metric")
    table.add_column("mean", justify="right")
    table.add_column("std", justify="right")
    table.add_column("paper protocol mean", justify="right")
    table.add_column("std", justify="right")

    def num(v):
        return "-" if v is None else f"{v:.1f}"

    for k in METRIC_KEYS:
        p = s["paper_protocol"][k]
        table.add_row(k, num(s[k]["mean"]), num(s[k]["std"]), num(p["mean"]), num(p["std"]))
    for mode, frac in s["final_mode_fraction"].items():
        table.add_row(f"final mode {mode}", f"{100 * frac:.1f} %", "")
    top = list(s["peak_contact_body_fraction"].items())[:3]
    if top:
        table.add_row("peak contact borne by", ", ".join(f"{b} {100 * f:.0f} %" for b, f in top), "")
    if "standing_at_disturbance_fraction" in s:
        table.add_row("on the hind feet when the disturbance came", f"{100 * s['standing_at_disturbance_fraction']:.1f} %", "")
    if "standing_success_fraction" in s:
        table.add_row("standing success (up within 2 s, up at the end)", f"{100 * s['standing_success_fraction']:.1f} %", "")
    table.add_row("unstable resets", str(s["unstable_resets"]), "")
    Console().print(table)
    print(f"wrote {cmd.out}/rollouts.csv, summary.json, series.npz in {s['wall_s']:.1f} s")


def run_suite(cmd: SuiteCmd) -> None:
    from gyf.evaluation.report.cells import ReproduceCfg
    from gyf.evaluation.suite import suite

    for c in cmd.controllers:
        for sc in cmd.scenarios:
            _check_names(c, sc)
    if cmd.rollouts <= 0 or cmd.envs <= 0 or cmd.threads <= 0:
        raise UserError("--rollouts, --envs and --threads must be positive")
    _check_writable_dir(cmd.out)
    cfg = ReproduceCfg(rollouts=cmd.rollouts, seed=cmd.seed, out=cmd.out, envs=cmd.envs, threads=cmd.threads)
    out = suite(cfg, cmd.controllers, cmd.scenarios)
    print(out.read_text())
    print(f"wrote {out} and the cells in {cmd.out / 'cells'}")


def run_bench(cmd: BenchCmd) -> None:
    from gyf.evaluation.bench import bench

    if cmd.envs <= 0 or cmd.threads <= 0 or cmd.repeats <= 0:
        raise UserError("--envs, --threads and --repeats must be positive")
    r = bench(cmd.envs, cmd.seed, cmd.threads, cmd.repeats)
    print(f"envs {cmd.envs}, threads {cmd.threads}, best of {cmd.repeats}")
    print(f"raw MuJoCo:  {r.raw_substeps_per_s:,.0f} physics substeps/s")
    print(f"environment: {r.env_substeps_per_s:,.0f} physics substeps/s")
    print(f"(alternative: thread pool over MjData, raw physics + recording: {r.threadpool_substeps_per_s:,.0f} substeps/s)")
    print(f"throughput ratio env/raw: {r.ratio:.2f}")


def _train_tasks() -> tuple[str, ...]:
    from gyf.tasks.registry import TASKS

    return tuple(TASKS)


def run_train(cfg) -> None:
    from gyf.tasks.scenarios import SCENARIOS
    from gyf.training.trainer import train

    if cfg.task.num_envs <= 0 or cfg.max_iterations <= 0 or cfg.num_steps_per_env <= 0:
        raise UserError("--task.num-envs, --max-iterations and --num-steps-per-env must be positive")
    if cfg.task.scenario not in SCENARIOS:
        raise UserError(f"unknown scenario {cfg.task.scenario!r} (choose from {', '.join(SCENARIOS)})")
    _check_delay(cfg.task.action_delay_s)
    _check_impratio(cfg.task.impratio, "--task.impratio")
    if cfg.resume is not None and not Path(cfg.resume).is_file():
        raise UserError(f"checkpoint {str(cfg.resume)!r} not found")
    if cfg.init_from is not None:
        if cfg.resume is not None:
            raise UserError("--init-from starts a new run and --resume continues one: give one of them")
        _check_init_checkpoint(Path(cfg.init_from))
    if cfg.init_std is not None and cfg.init_std <= 0:
        raise UserError(f"--init-std must be positive, got {cfg.init_std}")
    _check_writable_dir(Path(cfg.log_dir))
    try:
        report = train(cfg)
    except RuntimeError as e:
        if "state_dict" in str(e) or "size mismatch" in str(e):
            first = str(e).strip().splitlines()
            path = cfg.resume if cfg.resume is not None else cfg.init_from
            raise UserError(f"checkpoint {str(path)!r} does not match the task: {first[-1].strip()}") from None
        raise
    print(
        f"{report.iterations} iterations, {report.env_steps:,} env steps, {report.wall_s / 60:.1f} min in all segments; "
        f"this segment {report.segment_samples_per_s:,.0f} samples/s end to end, "
        f"{100 * report.collect_fraction:.0f} % collection / {100 * (1 - report.collect_fraction):.0f} % update; "
        f"checkpoint {report.checkpoint}"
    )


def run_train_planner(cfg, command: str) -> None:
    """``gyf train planner``: supervised training of the high-level planner (gyf/training/planner_train.py)."""
    from gyf.training.planner_train import train_planner

    if cfg.data is None:
        c = cfg.collect
        for controller, checkpoint in (
            (c.working, c.working_checkpoint),
            (c.transition, c.transition_checkpoint),
            (c.recovery, c.recovery_checkpoint),
        ):
            _check_names(controller, "planner")
            _check_checkpoint(controller, checkpoint)
        _check_delay(c.action_delay_s)
    _check_writable_dir(Path(cfg.log_dir))
    report = train_planner(cfg, command)
    held = report.metrics["held_out"]
    print(
        f"held-out rollouts {report.metrics['held_out_rollouts']} ({held['steps']:,} steps): "
        f"accuracy {100 * held['accuracy']:.2f} %, CoM height error {1000 * held['height_mae_m']:.1f} mm; "
        f"confusion (rows target, columns chosen; working, transition, recovery) {held['confusion']}"
    )
    print(f"wrote {report.planner_file} and metrics.json, report.md in {cfg.log_dir}")
    if report.shipped_file is not None:
        print(f"shipped {report.shipped_file}")


def run_reproduce(cfg, command: str) -> None:
    """``gyf reproduce``: the paper's tables and figures (gyf/evaluation/report/)."""
    from gyf.evaluation.report import reproduce, resolve_policies

    resolve_policies(cfg.policies)  # a missing policy fails before anything is written
    _check_writable_dir(Path(cfg.out))
    report = reproduce(cfg, command)
    print(f"wrote {report} with its figures and CSVs in {cfg.out}")


def _check_init_checkpoint(path: Path) -> None:
    """--init-from needs an rsl-rl training checkpoint (actor and critic)."""
    if not path.is_file():
        raise UserError(f"checkpoint {str(path)!r} not found")
    import torch

    try:
        data = torch.load(path, weights_only=False, map_location="cpu")
    except Exception as e:  # noqa: BLE001 - any unreadable file is the user's to fix
        raise UserError(f"cannot read checkpoint {str(path)!r}: {e}") from None
    if not isinstance(data, dict) or "critic_state_dict" not in data:
        raise UserError(f"{str(path)!r} is not a training checkpoint (a shipped policy file has no critic)")


def _train_default(task: str, argv: list[str]):
    """The task's TrainCfg defaults, or the resumed checkpoint's config; returns (cls, default, argv without --resume)."""
    from gyf.training.config import TRAIN_CFGS

    cls = TRAIN_CFGS[task]
    if "--resume" not in argv:
        return cls, cls(), argv
    i = argv.index("--resume")
    if i + 1 >= len(argv):
        raise UserError("--resume needs a checkpoint path")
    path = Path(argv[i + 1])
    if not path.is_file():
        raise UserError(f"checkpoint {str(path)!r} not found")
    import torch

    from gyf.robot.go1_model import IMPRATIO

    try:
        saved = torch.load(path, weights_only=False, map_location="cpu")
        saved_cfg = saved["train_cfg"]
    except Exception as e:  # noqa: BLE001 - any unreadable file is the user's to fix
        raise UserError(f"cannot read checkpoint {str(path)!r}: {e}") from None
    saved_cfg = {k: v for k, v in saved_cfg.items() if k not in ("resume", "init_from", "init_std")}
    if "impratio" not in saved_cfg.get("task", {}):
        # Runs from before the field existed stepped the model's contact model: continue so.
        saved_cfg["task"] = {**saved_cfg.get("task", {}), "impratio": IMPRATIO}
    base = _apply(cls(), saved_cfg, f"checkpoint {str(path)!r}", "")
    return cls, dataclasses.replace(base, resume=path), argv[:i] + argv[i + 2 :]


def run_render(cmd: RenderCmd) -> None:
    from gyf.evaluation.video import render_rollout

    _check_names(cmd.controller, cmd.scenario)
    _check_names(cmd.working, cmd.scenario)
    _check_checkpoint(cmd.controller, cmd.checkpoint)
    if cmd.out.suffix.lower() != ".mp4":
        raise UserError(f"--out must end in .mp4, got {str(cmd.out)!r}")
    if cmd.width <= 0 or cmd.height <= 0:
        raise UserError("--width and --height must be positive")
    _check_writable_dir(cmd.out.parent)
    if cmd.strip is not None and cmd.strip.suffix.lower() != ".png":
        raise UserError(f"--strip must end in .png, got {str(cmd.strip)!r}")
    frames = render_rollout(
        cmd.controller, cmd.scenario, cmd.seed, cmd.out, cmd.width, cmd.height, checkpoint=cmd.checkpoint, strip=cmd.strip,
        working=cmd.working,
    )
    print(f"wrote {cmd.out} ({frames} frames at 50 fps)")


def _learned(name: str) -> None:
    from gyf.controllers.registry import LEARNED

    if name not in LEARNED:
        raise UserError(f"{name!r} is not a learned controller (choose from {', '.join(LEARNED)})")


def run_export(cmd: ExportCmd) -> None:
    from gyf.policy_store import shipped_policy_path
    from gyf.runtime.export import export_onnx

    if cmd.guardian:
        run_export_guardian(cmd)
        return
    _learned(cmd.controller)
    if cmd.out.suffix.lower() != ".onnx":
        raise UserError(f"--out must end in .onnx, got {str(cmd.out)!r}")
    _check_writable_dir(cmd.out.parent if str(cmd.out.parent) else Path("."))
    r = export_onnx(cmd.checkpoint or shipped_policy_path(cmd.controller), cmd.out)
    if r.max_abs_diff_rad > 1e-4:
        raise UserError(f"ONNX output differs from torch by {r.max_abs_diff_rad:.2e} rad on {r.samples} samples")
    print(f"wrote {r.path}; onnxruntime matches torch on {r.samples} observations (max |diff| {r.max_abs_diff_rad:.1e} rad)")


def run_export_guardian(cmd: ExportCmd) -> None:
    from gyf.runtime.guardian_export import export_guardian

    if cmd.checkpoint is not None:
        raise UserError("--guardian exports the shipped policies; --checkpoint does not apply")
    if cmd.out.suffix.lower() == ".onnx":
        raise UserError(f"--guardian writes a folder, got {str(cmd.out)!r}")
    _check_writable_dir(cmd.out)
    manifest, checks = export_guardian(cmd.out, "gyf" if cmd.controller == "transition" else cmd.controller)
    for ch in checks:
        if ch.max_abs_diff > 1e-4 or ch.choice_agreement not in (None, 1.0):
            raise UserError(f"{ch.file} differs from torch by {ch.max_abs_diff:.2e} on {ch.samples} recorded inputs")
        print(f"{ch.file}: onnxruntime matches torch on {ch.samples} recorded inputs (max |diff| {ch.max_abs_diff:.1e})")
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
        _check_names("gyf", cmd.scenario)
    _check_writable_dir(cmd.out)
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
    _check_writable_dir(out.parent if str(out.parent) else Path("."))
    print(f"wrote {plot_run(cmd.log, out)}")


DEPLOY_TOOLS: dict[str, tuple[type, Callable[[Any], None]]] = {
    "bench": (DeployBenchCmd, run_deploy_bench),
    "plot": (DeployPlotCmd, run_deploy_plot),
}


def run_ship(cmd: ShipCmd) -> None:
    import torch

    from gyf.controllers.policy import load_actor, policy_file_from_checkpoint
    from gyf.policy_store import shipped_policy_path

    _learned(cmd.controller)
    load_actor(cmd.checkpoint)  # validates existence and shapes
    data = policy_file_from_checkpoint(torch.load(cmd.checkpoint, weights_only=False, map_location="cpu"), cmd.command)
    out = shipped_policy_path(cmd.controller)
    torch.save(data, out)
    print(f"shipped {cmd.checkpoint} as {out} ({data['env_steps']:,} env steps, {data['wall_s'] / 3600:.2f} h)")


def run_curves(cmd: CurvesCmd) -> None:
    from gyf.training.curves import plot_curves

    for p in cmd.progress:
        if not p.is_file():
            raise UserError(f"progress file {str(p)!r} not found")
    if cmd.labels and len(cmd.labels) != len(cmd.progress):
        raise UserError(f"--labels gives {len(cmd.labels)} name(s) for {len(cmd.progress)} progress file(s)")
    _check_writable_dir(cmd.out.parent)
    try:
        out = plot_curves(cmd.progress, cmd.out, cmd.title, cmd.labels, cmd.x, cmd.max_steps)
    except ValueError as e:
        raise UserError(f"malformed progress file {e}") from None
    print(f"wrote {out}")


def run_model(cmd: ModelCmd) -> None:
    from gyf.robot.go1_model import SceneCfg, go1_xml

    _check_writable_dir(cmd.out.parent if str(cmd.out.parent) else Path("."))
    cmd.out.write_text(go1_xml(SceneCfg(stage=cmd.stage, ball=cmd.ball)))
    print(f"wrote {cmd.out}")


COMMANDS: dict[str, tuple[type, Callable[[Any], None]]] = {
    "eval": (EvalCmd, run_eval),
    "suite": (SuiteCmd, run_suite),
    "bench": (BenchCmd, run_bench),
    "render": (RenderCmd, run_render),
    "export": (ExportCmd, run_export),
    "ship": (ShipCmd, run_ship),
    "curves": (CurvesCmd, run_curves),
    "model": (ModelCmd, run_model),
    "deploy": (DeployCmd, run_deploy),
}


def load_config(cls: type, path: Path, base: Any = None) -> Any:
    """A ``cls`` instance with the defaults (or ``base``) overridden by a TOML or JSON file."""
    try:
        text = path.read_text()
    except OSError as e:
        raise UserError(f"cannot read config file {str(path)!r}: {e.strerror or e}") from None
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as e:
        raise UserError(f"malformed config file {str(path)!r}: {e}") from None
    if not isinstance(data, dict):
        raise UserError(f"malformed config file {str(path)!r}: expected a table of keys")
    return _apply(cls() if base is None else base, data, f"config file {str(path)!r}", "")


def _apply(base: Any, data: dict, where: str, prefix: str) -> Any:
    """``base`` with the values of ``data`` (nested tables for nested configs), type-checked."""
    fields = {f.name for f in dataclasses.fields(base)}
    unknown = sorted(set(data) - fields)
    if unknown:
        raise UserError(
            f"{where}: unknown key(s) {', '.join(prefix + k for k in unknown)} (valid: {', '.join(sorted(fields))})"
        )
    values = {}
    for key, value in data.items():
        default = getattr(base, key)
        if dataclasses.is_dataclass(default):
            if not isinstance(value, dict):
                raise UserError(f"{where}: key {prefix + key!r} must be a table")
            values[key] = _apply(default, value, where, f"{prefix}{key}.")
            continue
        if isinstance(default, Path) or (default is None and isinstance(value, str)):
            value = Path(value) if isinstance(value, str) else value
        elif isinstance(default, tuple) and isinstance(value, list):
            value = tuple(value)
        ok = default is None or (isinstance(default, bool) == isinstance(value, bool) and isinstance(value, type(default)))
        if not ok and isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value, ok = float(value), True
        if not ok:
            raise UserError(f"{where}: key {prefix + key!r} must be {type(default).__name__}, got {value!r}")
        values[key] = value
    return dataclasses.replace(base, **values)


def _tyro_error_line(text: str) -> str:
    """The first message line of tyro's boxed error output."""
    for line in text.splitlines():
        line = re.sub(r"[\u2500-\u257f|]", "", line).strip()
        if re.fullmatch(r"[-+ ]*", line) or re.fullmatch(r"[-+ ]*[A-Z][a-z ]+[-+ ]*", line):
            continue  # box borders and the box title
        if line:
            return line
    return "invalid arguments"


def _parse(name: str, cls: type, argv: list[str], default: Any = None) -> Any:
    default = cls() if default is None else default
    if "--config" in argv:
        i = argv.index("--config")
        if i + 1 >= len(argv):
            raise UserError("--config needs a file path")
        default = load_config(cls, Path(argv[i + 1]), default)
        argv = argv[:i] + argv[i + 2 :]
    if "-h" in argv or "--help" in argv:
        return tyro.cli(cls, args=argv, default=default, prog=f"gyf {name}")
    buf = io.StringIO()
    try:
        with contextlib.redirect_stderr(buf), contextlib.redirect_stdout(buf):
            return tyro.cli(cls, args=argv, default=default, prog=f"gyf {name}")
    except SystemExit as e:
        if e.code:
            raise UserError(_tyro_error_line(buf.getvalue())) from None
        raise


def _usage() -> str:
    lines = ["usage: gyf {" + ",".join(COMMANDS) + "} [--config FILE] [options]", ""]
    for name, (cls, _) in COMMANDS.items():
        lines.append(f"  {name:8s} {(cls.__doc__ or '').strip()}")
    lines.append(f"  {'train':8s} PPO training of a task: gyf train {{{','.join(_train_tasks())}}} [--resume CKPT] [options]")
    lines.append(f"  {'':8s} supervised training of the planner: gyf train planner [--data FILE] [--ship] [options]")
    lines.append(f"  {'reproduce':8s} the paper's tables and figures (resumable): gyf reproduce --rollouts N --out DIR")
    lines.append("\nRun 'gyf COMMAND --help' for a command's options.")
    return "\n".join(lines)


def _split_equals(argv: list[str]) -> list[str]:
    """'--resume=X' -> '--resume', 'X' for the flags read before tyro parses."""
    out = []
    for a in argv:
        if a.startswith(("--resume=", "--config=")):
            out.extend(a.split("=", 1))
        else:
            out.append(a)
    return out


def main(argv: list[str] | None = None) -> int:
    argv = _split_equals(list(sys.argv[1:] if argv is None else argv))
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    try:
        if name not in COMMANDS and name not in ("train", "reproduce"):
            raise UserError(f"unknown command {name!r} (choose from {', '.join(COMMANDS)})")
        if name == "reproduce":
            from gyf.evaluation.report import ReproduceCfg

            run_reproduce(_parse(name, ReproduceCfg, rest), "gyf reproduce " + shlex.join(rest))
            return 0
        if name == "train":
            if rest and rest[0] == "planner":
                from gyf.training.planner_train import PlannerTrainCfg

                run_train_planner(_parse("train planner", PlannerTrainCfg, rest[1:]), "gyf train " + shlex.join(rest))
                return 0
            if not rest or rest[0] not in _train_tasks():
                got = rest[0] if rest else "nothing"
                raise UserError(f"train needs a task ({', '.join((*_train_tasks(), 'planner'))}), got {got!r}")
            cls, default, argv_rest = _train_default(rest[0], rest[1:])
            run_train(_parse(f"train {rest[0]}", cls, argv_rest, default))
            return 0
        if name == "deploy" and rest and rest[0] in DEPLOY_TOOLS:
            cls, fn = DEPLOY_TOOLS[rest[0]]
            fn(_parse(f"deploy {rest[0]}", cls, rest[1:]))
            return 0
        cls, fn = COMMANDS[name]
        fn(_parse(name, cls, rest))
    except UserError as e:
        print(f"gyf {name}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gyf {name}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
