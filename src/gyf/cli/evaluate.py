"""Evaluation commands: gyf eval, suite, bench, render, model and reproduce."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import tyro

from gyf.cli.checks import check_checkpoint, check_model_file, check_names, check_writable_dir
from gyf.errors import ConfigError, UserError
from gyf.sim.batch_sim import Backend, SimCfg
from gyf.tasks.fall_env import EnvCfg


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
    env: EnvCfg = field(default_factory=lambda: EnvCfg(sim=SimCfg(num_envs=250)))
    """The environments: --env.sim.num-envs stepped together (results depend on it only through the seed
    stream), --env.sim.impratio (the report's 100; training's 10), --env.sim.action-delay-s,
    --env.noise.* and --env.randomization.* (their ranges, or --env.noise.no-enabled)."""
    policy: Annotated[tuple[str, ...], tyro.conf.UseAppendAction] = ()
    """NAME=FILE replaces a shipped policy wherever the controller loads it, e.g. transition=runs/train/transition/model_latest.pt inside gyf; repeat the flag for several."""
    model: Path | None = None
    """Another Go1's MJCF (joints named FR_hip_joint ... RL_calf_joint) to simulate instead of gyf's model."""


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
    model: Path | None = None
    """Another Go1's MJCF (joints named FR_hip_joint ... RL_calf_joint) to simulate instead of gyf's model
    (its sha256 is part of each cell's key)."""


@dataclass(frozen=True)
class BenchCmd:
    """Environment vs raw MuJoCo throughput on the same model; last line is the ratio."""

    envs: int = 64
    seed: int = 0
    threads: int = 2
    repeats: int = 3
    model: Path | None = None
    """Another Go1's MJCF (joints named FR_hip_joint ... RL_calf_joint) to simulate instead of gyf's model."""
    backend: Backend = "mujoco"
    """An MJX backend (mjx-warp, mjx-jax) instead: its physics and PPO training throughput against the
    CPU backend's in the same run (--envs 4096 as in training)."""
    device: str = "cpu"
    """Where the MJX backend runs: cpu or cuda[:N]."""
    iterations: int = 2
    """PPO iterations per training measurement (with an MJX backend); the last one is timed."""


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
    model: Path | None = None
    """Another Go1's MJCF (joints named FR_hip_joint ... RL_calf_joint) to simulate instead of gyf's model."""


@dataclass(frozen=True)
class ModelCmd:
    """Write the generated Go1 MJCF (with optional stage and ball) to a file, or compare another Go1 model with it."""

    out: Path = Path("go1.xml")
    stage: bool = False
    ball: bool = False
    compare: Path | None = None
    """An MJCF of a Go1: print how its masses, inertias, joint ranges, link lengths and effort limits differ from gyf's."""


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


def run_eval(cmd: EvalCmd) -> None:
    from rich.console import Console
    from rich.table import Table

    from gyf.controllers.planner_rules import FALL_ACC_M_S2
    from gyf.evaluation.runner import METRIC_KEYS, STANDING_WINDOW_S, STANDUP_WITHIN_S, run_rollouts, write_results
    from gyf.tasks.scenarios import get_scenario

    check_names(cmd.controller, cmd.scenario)
    check_names(cmd.working, cmd.scenario)
    check_checkpoint(cmd.controller, cmd.checkpoint)
    policies = _policy_overrides(cmd.policy, cmd.controller, cmd.working)
    if cmd.rollouts <= 0:
        raise UserError(f"--rollouts must be positive, got {cmd.rollouts}")
    check_model_file(cmd.model)
    check_writable_dir(cmd.out)
    result = run_rollouts(
        cmd.controller,
        get_scenario(cmd.scenario, cmd.model),
        cmd.rollouts,
        cmd.seed,
        cmd.env,
        checkpoint=cmd.checkpoint,
        working=cmd.working,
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
        table.add_row(
            "on the hind feet when the disturbance came", f"{100 * s['standing_at_disturbance_fraction']:.1f} %", ""
        )
    if "stance_non_foot_contact_n" in s:
        table.add_row("non-foot ground contact, last second (mean)", f"{s['stance_non_foot_contact_n']:.1f} N", "")
    if "standing_success_fraction" in s:
        table.add_row(
            "standing success (up within 2 s, up at the end)", f"{100 * s['standing_success_fraction']:.1f} %", ""
        )
        table.add_row(
            "... on the hind legs at the end, a foot may be mid-step",
            f"{100 * s['upright_on_hind_feet_fraction']:.1f} %",
            "",
        )
        table.add_row(
            f"... in the standing mode at some step of the last {STANDING_WINDOW_S:g} s",
            f"{100 * s['standing_in_last_window_fraction']:.1f} %",
            "",
        )
        table.add_row(
            f"... time in the standing mode after {STANDUP_WITHIN_S:g} s",
            f"{100 * s['standing_time_fraction']:.1f} %",
            "",
        )
        table.add_row(
            f"trunk |a| past the planner's fall rule ({FALL_ACC_M_S2:g} m/s²) after {STANDUP_WITHIN_S:g} s",
            f"{100 * s['fall_rule_spike_fraction']:.1f} %",
            "",
        )
        missed = {k: v["only_miss"] for k, v in s["standing_conditions_at_end"].items() if v["only_miss"] > 0}
        if missed:
            table.add_row(
                "... short of the mode at the end by one condition",
                ", ".join(f"{k} {100 * v:.1f} %" for k, v in missed.items()),
                "",
            )
    table.add_row("unstable resets", str(s["unstable_resets"]), "")
    console = Console()
    if not console.is_terminal:  # a log file: wide enough that the rows' labels keep to one line
        console = Console(width=120)
    console.print(table)
    print(f"wrote {cmd.out}/rollouts.csv, summary.json, series.npz in {s['wall_s']:.1f} s")


def run_suite(cmd: SuiteCmd) -> None:
    from gyf.evaluation.report.cells import ReproduceCfg
    from gyf.evaluation.suite import suite

    for c in cmd.controllers:
        for sc in cmd.scenarios:
            check_names(c, sc)
    if cmd.rollouts <= 0 or cmd.envs <= 0 or cmd.threads <= 0:
        raise UserError("--rollouts, --envs and --threads must be positive")
    check_model_file(cmd.model)
    check_writable_dir(cmd.out)
    cfg = ReproduceCfg(
        rollouts=cmd.rollouts, seed=cmd.seed, out=cmd.out, envs=cmd.envs, threads=cmd.threads, model=cmd.model
    )
    out = suite(cfg, cmd.controllers, cmd.scenarios)
    print(out.read_text())
    print(f"wrote {out} and the cells in {cmd.out / 'cells'}")


def run_bench(cmd: BenchCmd) -> None:
    from gyf.evaluation.bench import backend_bench, bench

    if cmd.envs <= 0 or cmd.threads <= 0 or cmd.repeats <= 0 or cmd.iterations <= 0:
        raise UserError("--envs, --threads, --repeats and --iterations must be positive")
    check_model_file(cmd.model)
    if cmd.backend != "mujoco":
        try:  # a bad pair is refused before anything runs
            SimCfg(backend=cmd.backend, device=cmd.device)
        except ConfigError as e:
            raise UserError(f"--{e.field} {e.message}") from None
        r = backend_bench(cmd.backend, cmd.device, cmd.envs, cmd.seed, cmd.threads, cmd.iterations, cmd.model)
        print(f"envs {cmd.envs}: {cmd.backend} on {cmd.device} against mujoco on {cmd.threads} CPU threads")
        print(
            f"physics:  {r.physics_substeps_per_s:,.0f} physics substeps/s "
            f"(mujoco {r.cpu_physics_substeps_per_s:,.0f}; ratio {r.physics_substeps_per_s / r.cpu_physics_substeps_per_s:.3g})"
        )
        print(
            f"training: {r.train_samples_per_s:,.0f} samples/s end to end "
            f"(mujoco {r.cpu_train_samples_per_s:,.0f}; ratio {r.train_samples_per_s / r.cpu_train_samples_per_s:.3g})"
        )
        return
    r = bench(cmd.envs, cmd.seed, cmd.threads, cmd.repeats, cmd.model)
    print(f"envs {cmd.envs}, threads {cmd.threads}, best of {cmd.repeats}")
    print(f"raw MuJoCo:  {r.raw_substeps_per_s:,.0f} physics substeps/s")
    print(f"environment: {r.env_substeps_per_s:,.0f} physics substeps/s")
    print(
        f"(alternative: thread pool over MjData, raw physics + recording: {r.threadpool_substeps_per_s:,.0f} substeps/s)"
    )
    print(f"throughput ratio env/raw: {r.ratio:.2f}")


def run_reproduce(cfg, command: str) -> None:
    """``gyf reproduce``: the paper's tables and figures (gyf/evaluation/report/)."""
    from gyf.evaluation.report import reproduce, resolve_policies

    resolve_policies(cfg.policies)  # a missing policy fails before anything is written
    check_model_file(cfg.model)
    check_writable_dir(Path(cfg.out))
    report = reproduce(cfg, command)
    print(f"wrote {report} with its figures and CSVs in {cfg.out}")


def run_robustness(cfg) -> None:
    """``gyf robustness``: the sweep (gyf/evaluation/robustness.py)."""
    from gyf.evaluation.report import resolve_policies
    from gyf.evaluation.robustness import robustness

    if cfg.rollouts <= 0 or cfg.envs <= 0 or cfg.threads <= 0:
        raise UserError("--rollouts, --envs and --threads must be positive")
    resolve_policies(cfg.policies)
    check_model_file(cfg.model)
    check_writable_dir(Path(cfg.out))
    print(f"wrote {robustness(cfg)} with its figures and CSV in {cfg.out}")


def run_render(cmd: RenderCmd) -> None:
    from gyf.evaluation.video import render_rollout
    from gyf.tasks.scenarios import get_scenario

    check_names(cmd.controller, cmd.scenario)
    check_names(cmd.working, cmd.scenario)
    check_checkpoint(cmd.controller, cmd.checkpoint)
    if cmd.out.suffix.lower() != ".mp4":
        raise UserError(f"--out must end in .mp4, got {str(cmd.out)!r}")
    if cmd.width <= 0 or cmd.height <= 0:
        raise UserError("--width and --height must be positive")
    check_model_file(cmd.model)
    check_writable_dir(cmd.out.parent)
    if cmd.strip is not None and cmd.strip.suffix.lower() != ".png":
        raise UserError(f"--strip must end in .png, got {str(cmd.strip)!r}")
    frames = render_rollout(
        cmd.controller,
        get_scenario(cmd.scenario, cmd.model),
        cmd.seed,
        cmd.out,
        cmd.width,
        cmd.height,
        checkpoint=cmd.checkpoint,
        strip=cmd.strip,
        working=cmd.working,
    )
    print(f"wrote {cmd.out} ({frames} frames at 50 fps)")


def run_model(cmd: ModelCmd) -> None:
    from gyf.robot.go1_model import SceneCfg, build_model, go1_xml

    if cmd.compare is not None:
        from rich.console import Console
        from rich.table import Table

        from gyf.robot.model_file import compare, load_mjcf

        rows = compare(build_model(), load_mjcf(cmd.compare), f"model file {str(cmd.compare)!r}")
        table = Table(title=f"{cmd.compare} against gyf's Go1")
        for col, just in (("quantity", "left"), ("gyf", "right"), ("file", "right"), ("change", "right")):
            table.add_column(col, justify=just)
        for key, ours, theirs, rel in rows:
            change = "-" if rel != rel else ("same" if abs(rel) < 5e-4 else f"{100 * rel:+.1f} %")
            table.add_row(key, f"{ours:.4g}", f"{theirs:.4g}", change)
        Console(width=100).print(table)
        return
    check_writable_dir(cmd.out.parent if str(cmd.out.parent) else Path("."))
    cmd.out.write_text(go1_xml(SceneCfg(stage=cmd.stage, ball=cmd.ball)))
    print(f"wrote {cmd.out}")
