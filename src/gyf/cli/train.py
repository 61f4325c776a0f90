"""Training commands: gyf train TASK, gyf train planner, ship and curves."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from gyf.cli.checks import check_checkpoint, check_model_file, check_names, check_writable_dir, learned
from gyf.cli.parsing import apply_config
from gyf.errors import UserError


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


def train_tasks() -> tuple[str, ...]:
    from gyf.tasks.registry import TASKS

    return tuple(TASKS)


def run_train(cfg) -> None:
    from gyf.tasks.scenarios import SCENARIOS
    from gyf.training.checkpoints import check_init_from, check_resume_model
    from gyf.training.trainer import train

    if cfg.max_iterations <= 0 or cfg.num_steps_per_env <= 0:
        raise UserError("--max-iterations and --num-steps-per-env must be positive")
    if cfg.task.scenario not in SCENARIOS:
        raise UserError(f"unknown scenario {cfg.task.scenario!r} (choose from {', '.join(SCENARIOS)})")
    if cfg.resume is not None and not Path(cfg.resume).is_file():
        raise UserError(f"checkpoint {str(cfg.resume)!r} not found")
    check_model_file(cfg.task.model_file)
    if cfg.resume is not None:
        check_resume_model(Path(cfg.resume), cfg.task.model_file)
    if cfg.init_from is not None:
        if cfg.resume is not None:
            raise UserError("--init-from starts a new run and --resume continues one: give one of them")
        check_init_from(Path(cfg.init_from), cfg.init_std, cfg.critic_warmup_iterations)
    if cfg.init_std is not None and cfg.init_std <= 0:
        raise UserError(f"--init-std must be positive, got {cfg.init_std}")
    if cfg.critic_warmup_iterations < 0 or not cfg.critic_warmup_lr > 0:
        raise UserError(
            "--critic-warmup-iterations must be non-negative and --critic-warmup-lr positive, got "
            f"{cfg.critic_warmup_iterations} and {cfg.critic_warmup_lr}"
        )
    check_writable_dir(Path(cfg.log_dir))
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
        check_model_file(c.model_file)
        for controller, checkpoint in (
            (c.working, c.working_checkpoint),
            (c.transition, c.transition_checkpoint),
            (c.recovery, c.recovery_checkpoint),
        ):
            check_names(controller, "planner")
            check_checkpoint(controller, checkpoint)
    check_writable_dir(Path(cfg.log_dir))
    report = train_planner(cfg, command)
    held = report.metrics["held_out"]
    print(
        f"held-out rollouts {report.metrics['held_out_rollouts']} ({held['steps']:,} steps): "
        f"accuracy {100 * held['accuracy']:.2f} %, CoM height error {1000 * held['height_mae_m']:.1f} mm; "
        f"confusion (rows target, columns chosen; working, transition, recovery) {held['confusion']}"
    )
    if "false_alarm_fraction" in report.metrics:
        print(
            f"false alarms: the Guardian left the working policy before the ball in "
            f"{100 * report.metrics['false_alarm_fraction']:.1f} % of {cfg.false_alarm_rollouts} ball starts"
        )
    print(f"wrote {report.planner_file} and metrics.json, report.md in {cfg.log_dir}")
    if report.shipped_file is not None:
        print(f"shipped {report.shipped_file}")


def teacher_task_cfg(teacher: Path, task: str):
    """The task config a teacher checkpoint of task ``task`` was trained with."""
    from gyf.training.checkpoints import saved_train_cfg
    from gyf.training.config import TRAIN_CFGS

    return apply_config(TRAIN_CFGS[task](), saved_train_cfg(teacher), f"teacher {str(teacher)!r}", "").task


def run_train_distill(cfg, command: str) -> None:
    """``gyf train distill``: DAgger from a teacher checkpoint onto a student (gyf/training/distill.py)."""
    from gyf.tasks.registry import TASKS
    from gyf.training.checkpoints import check_training_checkpoint
    from gyf.training.distill import distill

    if cfg.task not in TASKS:
        raise UserError(f"unknown task {cfg.task!r} (choose from {', '.join(TASKS)})")
    for what, path in (("teacher", cfg.teacher), ("student", cfg.resume)):
        if path is not None and not Path(path).is_file():
            raise UserError(f"{what} {str(path)!r} not found")
    check_training_checkpoint(Path(cfg.teacher))
    teacher_task = teacher_task_cfg(Path(cfg.teacher), cfg.task)
    check_model_file(teacher_task.model_file)
    check_writable_dir(Path(cfg.log_dir))
    report = distill(cfg, teacher_task, command)
    print(
        f"{report.iterations} iterations, {report.env_steps:,} env steps, {report.wall_s / 60:.1f} min in all "
        f"segments; student {report.student}"
    )


def train_default(task: str, argv: list[str]):
    """The task's TrainCfg defaults, or the resumed checkpoint's config; returns (cls, default, argv without --resume)."""
    from gyf.training.checkpoints import saved_train_cfg
    from gyf.training.config import TRAIN_CFGS

    cls = TRAIN_CFGS[task]
    if "--resume" not in argv:
        return cls, cls(), argv
    i = argv.index("--resume")
    if i + 1 >= len(argv):
        raise UserError("--resume needs a checkpoint path")
    path = Path(argv[i + 1])
    base = apply_config(cls(), saved_train_cfg(path), f"checkpoint {str(path)!r}", "")
    return cls, dataclasses.replace(base, resume=path), argv[:i] + argv[i + 2 :]


def run_ship(cmd: ShipCmd) -> None:
    from gyf.training.checkpoints import ship

    learned(cmd.controller)
    out, data = ship(cmd.checkpoint, cmd.controller, cmd.command)
    print(f"shipped {cmd.checkpoint} as {out} ({data['env_steps']:,} env steps, {data['wall_s'] / 3600:.2f} h)")


def run_curves(cmd: CurvesCmd) -> None:
    from gyf.training.curves import plot_curves

    for p in cmd.progress:
        if not p.is_file():
            raise UserError(f"progress file {str(p)!r} not found")
    if cmd.labels and len(cmd.labels) != len(cmd.progress):
        raise UserError(f"--labels gives {len(cmd.labels)} name(s) for {len(cmd.progress)} progress file(s)")
    check_writable_dir(cmd.out.parent)
    try:
        out = plot_curves(cmd.progress, cmd.out, cmd.title, cmd.labels, cmd.x, cmd.max_steps)
    except ValueError as e:
        raise UserError(f"malformed progress file {e}") from None
    print(f"wrote {out}")
