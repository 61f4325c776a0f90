"""Progress displays for long work: rich's live bar on a terminal, and plain lines in a log file.

rich draws nothing until the end when its console is not a terminal, so a run in the background
(``nohup gyf train ... > log``) would log nothing for hours. ``LoggedProgress`` then prints one line
per task at most every ``every_s`` seconds instead.
"""

from __future__ import annotations

import math
import time
from datetime import timedelta

from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

PLAIN_LINE_EVERY_S = 60.0


def _clock(seconds: float | None) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "?"
    return str(timedelta(seconds=int(seconds)))


class LoggedProgress(Progress):
    """A ``rich.progress.Progress`` that, off a terminal, logs each task as one plain line every ``every_s``."""

    def __init__(self, *columns, every_s: float = PLAIN_LINE_EVERY_S, **kwargs):
        super().__init__(*columns, **kwargs)
        self.every_s = every_s
        self._logged_at: dict[TaskID, float] = {}

    def update(self, task_id: TaskID, **kwargs) -> None:
        super().update(task_id, **kwargs)
        self._log_line(task_id)

    def advance(self, task_id: TaskID, advance: float = 1) -> None:
        super().advance(task_id, advance)
        self._log_line(task_id)

    def _log_line(self, task_id: TaskID) -> None:
        if self.disable or self.console.is_terminal:
            return
        now = time.monotonic()
        if now - self._logged_at.get(task_id, -math.inf) < self.every_s:
            return
        self._logged_at[task_id] = now
        task = self._tasks[task_id]
        total = f"/{task.total:g}" if task.total is not None else ""
        fields = "  ".join(str(v) if k == "status" else f"{k} {v}" for k, v in task.fields.items())
        self.console.print(
            f"{task.description} {task.completed:g}{total}  {fields}".rstrip()
            + f"  elapsed {_clock(task.elapsed)}, left {_clock(task.time_remaining)}",
            highlight=False,
            markup=False,
            soft_wrap=True,  # one line in the log, whatever the console's width
        )


def iteration_progress(show: bool) -> LoggedProgress:
    """A progress display counting a training run's iterations, with a ``status`` field per task."""
    return LoggedProgress(
        TextColumn("[bold]{task.description}[/]"),
        MofNCompleteColumn(),
        BarColumn(),
        TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        disable=not show,
    )
