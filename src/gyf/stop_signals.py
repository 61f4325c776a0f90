"""SIGINT/SIGTERM as a request to stop: long loops (training, the deployment runtime) poll a flag and
finish their step cleanly instead of dying mid-write."""

from __future__ import annotations

import signal
import threading


class StopSignals:
    """A context in which SIGINT and SIGTERM set ``signum`` (installed only from the main thread, where
    Python delivers signals); the previous handlers come back on exit."""

    def __init__(self):
        self.signum: int | None = None
        self._old: dict[int, object] = {}

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.signum = signum

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
