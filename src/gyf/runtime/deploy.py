"""``gyf deploy --robot sim|go1``: the runtime against the simulated Go1 process or the real one."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from gyf.errors import UserError
from gyf.progress import LoggedProgress
from gyf.runtime.manifest import load_manifest
from gyf.runtime.protocol import UdpRobot
from gyf.runtime.runtime import RunResult, RuntimeCfg, run

SIM_START_TIMEOUT_S = 60.0  # importing MuJoCo and building the scene on a loaded machine
LOG_NAME = "run.gyflog"


class RobotFault(UserError):
    """The runtime stopped on a fault (after holding damping): one line, non-zero exit."""


@dataclass(frozen=True)
class SimRun:
    result: RunResult
    summary: dict | None  # the simulated robot's metrics (None if it did not finish)
    sim_returncode: int | None


def deploy_sim(
    guardian_dir: Path,
    scenario: str,
    rollouts: int,
    seed: int,
    log: Path | None,
    out: Path | None,
    cfg: RuntimeCfg = RuntimeCfg(),
    randomize: bool = True,
    noise: bool = True,
    stop_state_after_s: float | None = None,
    show_progress: bool = False,
    model_file: Path | None = None,
) -> SimRun:
    """Start ``python -m gyf.runtime.sim_robot`` and run the runtime against it until its last rollout (or a fault).

    ``show_progress``: a bar of the rollouts in real time (its refresh thread runs at 10 Hz, off the loop);
    ``model_file``: another Go1's MJCF for the simulated robot."""
    m = load_manifest(guardian_dir)
    robot = UdpRobot(0, ("127.0.0.1", 0))
    args = [
        sys.executable,
        "-u",
        "-m",
        "gyf.runtime.sim_robot",
        "--scenario",
        scenario,
        "--rollouts",
        str(rollouts),
        "--seed",
        str(seed),
        "--runtime-port",
        str(robot.port),
    ]
    args += [] if randomize else ["--no-randomize"]
    args += [] if noise else ["--no-noise"]
    args += [] if stop_state_after_s is None else ["--stop-state-after-s", str(stop_state_after_s)]
    args += [] if out is None else ["--out", str(out)]
    args += [] if model_file is None else ["--model", str(model_file)]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()  # "sim robot listening on 127.0.0.1:PORT"
        if not line.startswith("sim robot listening on"):
            proc.wait(timeout=SIM_START_TIMEOUT_S)
            raise UserError(
                f"the simulated robot did not start: {(proc.stderr.read().strip().splitlines() or ['?'])[-1]}"
            )
        robot.robot_addr = ("127.0.0.1", int(line.rsplit(":", 1)[1]))
        with LoggedProgress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("rollouts"),
            TimeElapsedColumn(), TimeRemainingColumn(), disable=not show_progress,
        ) as progress:  # fmt: skip
            bar = progress.add_task(f"{scenario} in real time", total=rollouts)
            result = run(robot, m, cfg, log, on_episode=lambda k: progress.update(bar, completed=k))
            progress.update(bar, completed=rollouts if result.ok else progress.tasks[0].completed)
        summary, code = None, None
        if result.ok and result.fault == "none":
            rest, _ = proc.communicate(timeout=10.0)
            code = proc.returncode
            last = rest.strip().splitlines()[-1:] if rest else []
            summary = json.loads(last[0]) if last else None
        return SimRun(result, summary, code)
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=10.0)
        robot.close()


def run_deploy_cmd(cmd) -> str:
    """``gyf deploy`` (a ``cli.DeployCmd``): run, then the report's lines; a fault raises ``RobotFault``."""
    cfg = RuntimeCfg(
        inference_deadline_s=cmd.inference_deadline_ms / 1e3,
        duration_s=cmd.duration_s,
        contact_threshold=cmd.foot_force_threshold,
    )
    log = cmd.out / LOG_NAME
    if cmd.robot == "go1":
        from gyf.runtime.go1_robot import Go1Robot

        m = load_manifest(cmd.guardian)
        robot = Go1Robot()
        try:
            result = run(robot, m, cfg, log)
        finally:
            robot.close()
        summary = None
    else:
        r = deploy_sim(
            cmd.guardian,
            cmd.scenario,
            cmd.rollouts,
            cmd.seed,
            log,
            cmd.out,
            cfg,
            cmd.randomize,
            cmd.noise,
            cmd.stop_state_after_s,
            show_progress=True,
            model_file=cmd.model,
        )
        result, summary = r.result, r.summary
    if not result.ok:
        raise RobotFault(f"{result.message}; damping held, exiting (log {log})")
    lines = [f"{result.steps} steps; {result.message or 'done'}; log {log}"]
    if summary is not None:
        p = summary["peak_contact_force_n"]
        lines.append(
            f"{summary['rollouts']} {summary['scenario']} rollouts in real time: mean peak contact force {p['mean']:.1f} N "
            f"(std {p['std']:.1f}), {summary['unstable']} unstable, worst real-time lag "
            f"{1e3 * summary['max_real_time_lag_s']:.1f} ms; {cmd.out}/rollouts.csv, summary.json"
        )
    return "\n".join(lines)
