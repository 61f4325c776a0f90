"""The ``gyf`` command: ``gyf SUBCOMMAND [--config FILE] [--options]``.

Each subcommand is a typed dataclass parsed by ``tyro``; ``--config FILE``
(TOML or JSON) sets its defaults, and command-line flags override the file.
Every user error ends in one line on stderr and exit status 2.
"""

from __future__ import annotations

import os
import shlex
import sys
from collections.abc import Callable
from typing import Any

from gyf.cli.deploy import DEPLOY_TOOLS, DeployCmd, ExportCmd, run_deploy, run_export
from gyf.cli.evaluate import (
    BenchCmd,
    EvalCmd,
    ModelCmd,
    RenderCmd,
    SuiteCmd,
    run_bench,
    run_eval,
    run_model,
    run_render,
    run_reproduce,
    run_robustness,
    run_suite,
)
from gyf.cli.parsing import parse
from gyf.cli.train import (
    CurvesCmd,
    ShipCmd,
    run_curves,
    run_ship,
    run_train,
    run_train_distill,
    run_train_planner,
    train_default,
    train_tasks,
)
from gyf.errors import UserError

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
# Commands with their own dispatch (a task or planner argument, or a config class imported late).
ROUTED = ("train", "reproduce", "robustness")


def _usage() -> str:
    lines = ["usage: gyf {" + ",".join((*COMMANDS, *ROUTED)) + "} [--config FILE] [options]", ""]
    for name, (cls, _) in COMMANDS.items():
        lines.append(f"  {name:8s} {(cls.__doc__ or '').strip()}")
    lines.append(
        f"  {'train':8s} PPO training of a task: gyf train {{{','.join(train_tasks())}}} [--resume CKPT] [options]"
    )
    lines.append(f"  {'':8s} supervised training of the planner: gyf train planner [--data FILE] [--ship] [options]")
    lines.append(
        f"  {'':8s} a student on noisy readings imitating a teacher: gyf train distill --teacher CKPT [options]"
    )
    lines.append(f"  {'reproduce':8s} the paper's tables and figures (resumable): gyf reproduce --rollouts N --out DIR")
    lines.append(
        f"  {'robustness':8s} where GYF stops beating Damping, one condition at a time (resumable): gyf robustness --out DIR"
    )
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
        if name not in COMMANDS and name not in ROUTED:
            raise UserError(f"unknown command {name!r} (choose from {', '.join((*COMMANDS, *ROUTED))})")
        if name == "reproduce":
            from gyf.evaluation.report import ReproduceCfg

            run_reproduce(parse(name, ReproduceCfg, rest), "gyf reproduce " + shlex.join(rest))
            return 0
        if name == "robustness":
            from gyf.evaluation.robustness import RobustnessCfg

            run_robustness(parse(name, RobustnessCfg, rest))
            return 0
        if name == "train":
            if rest and rest[0] == "planner":
                from gyf.training.planner_train import PlannerTrainCfg

                run_train_planner(parse("train planner", PlannerTrainCfg, rest[1:]), "gyf train " + shlex.join(rest))
                return 0
            if rest and rest[0] == "distill":
                from gyf.training.distill import DistillCfg

                run_train_distill(parse("train distill", DistillCfg, rest[1:]), "gyf train " + shlex.join(rest))
                return 0
            if not rest or rest[0] not in train_tasks():
                got = rest[0] if rest else "nothing"
                raise UserError(
                    f"train needs a task ({', '.join((*train_tasks(), 'planner', 'distill'))}), got {got!r}"
                )
            cls, default, argv_rest = train_default(rest[0], rest[1:])
            run_train(parse(f"train {rest[0]}", cls, argv_rest, default))
            return 0
        if name == "deploy" and rest and rest[0] in DEPLOY_TOOLS:
            cls, fn = DEPLOY_TOOLS[rest[0]]
            fn(parse(f"deploy {rest[0]}", cls, rest[1:]))
            return 0
        cls, fn = COMMANDS[name]
        fn(parse(name, cls, rest))
    except UserError as e:
        print(f"gyf {name}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gyf {name}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # Output piped into a reader that stopped early (`gyf eval --help | head`): not an error of
        # gyf's; point stdout at /dev/null so the interpreter's final flush stays quiet too.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    return 0
