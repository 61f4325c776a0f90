"""Long work logs plain progress lines when its console is not a terminal (a run under nohup)."""

from io import StringIO

from rich.console import Console

from gyf.progress import LoggedProgress


def _run(every_s: float, terminal: bool = False, disable: bool = False) -> list[str]:
    out = StringIO()
    console = Console(file=out, force_terminal=terminal, width=40)  # narrower than a line: it must not wrap
    with LoggedProgress(console=console, every_s=every_s, disable=disable) as progress:
        task = progress.add_task("train it", total=10, status="")
        progress.update(task, completed=3, status="reward +0.100")
        progress.advance(task, 2)
    return [line for line in out.getvalue().splitlines() if "elapsed" in line]


def test_off_a_terminal_every_update_logs_a_line_when_the_interval_is_zero():
    lines = _run(every_s=0.0)
    assert len(lines) == 2
    assert lines[0].startswith("train it 3/10  reward +0.100  elapsed 0:00:00, left ")
    assert lines[1].startswith("train it 5/10  reward +0.100  elapsed 0:00:00, left ")


def test_the_interval_holds_back_the_lines_after_the_first():
    lines = _run(every_s=3600.0)
    assert len(lines) == 1 and lines[0].startswith("train it 3/10")


def test_a_terminal_or_a_disabled_display_logs_no_plain_line():
    assert _run(every_s=0.0, terminal=True) == []
    assert _run(every_s=0.0, disable=True) == []
