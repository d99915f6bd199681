"""SIGINT/SIGTERM as a flag the run loops check (the same semantics for every command). Moved out of launcher.py."""
from __future__ import annotations

import signal
from typing import Any

from .errors import Interrupted

# ---------------------------------------------------------------------------------- signal guard
class _SignalGuard:
    """Turns SIGINT/SIGTERM into a flag checked by the loop (main thread only)."""

    def __init__(self) -> None:
        self.received: int | None = None
        self._saved: dict[int, Any] = {}

    def __enter__(self) -> '_SignalGuard':
        import threading  # noqa: PLC0415
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._saved[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, _frame: object) -> None:
        self.received = signum

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._saved.items():
            signal.signal(sig, handler)

    def check(self) -> None:
        if self.received is not None:
            raise Interrupted(f'harness received {signal.Signals(self.received).name}: run stopped')


SignalGuard = _SignalGuard      # the same SIGINT/SIGTERM semantics for every command (clamp_harness.cli)
