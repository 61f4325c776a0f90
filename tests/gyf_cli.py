"""The one way the tests run the gyf command: in a subprocess, as a user would."""

import subprocess
import sys


def run_gyf(*args, timeout: float = 600) -> subprocess.CompletedProcess:
    """``gyf ARGS...``; returns the finished process (returncode, stdout, stderr as text)."""
    return subprocess.run(
        [sys.executable, "-m", "gyf.cli", *map(str, args)], capture_output=True, text=True, timeout=timeout
    )
