"""SIGINT (Ctrl-C) and SIGTERM (a scheduler's or a terminal's stop) during a trial.

Both raise `Stopped`, a KeyboardInterrupt, so that the procedure's own stop takes them: it ends
the trial where it is (stop_reason "interrupted: ..."), and the entry point still writes
results.json (complete: false: a resumed sweep runs the trial again) and finishes the
recordings (flatten/record: `uninterrupted` holds a signal until a file's write is done).
Only the first signal raises; those after it, and any once the trial's outputs are being
written, are remembered, not raised, so that the writing finishes. The process then exits
128 + the signal's number (130 for SIGINT, 143 for SIGTERM).
"""

from __future__ import annotations

import signal
import threading
from types import FrameType, TracebackType
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def signal_name(signum: int) -> str:
    return "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name


class Stopped(KeyboardInterrupt):
    """A stop signal, raised where the trial was."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal_name(signum))
        self.signum = signum


class StopSignals:
    """While entered (on the main thread), SIGINT and SIGTERM raise `Stopped` once; `hold()`
    turns that off for the writing of the outputs. The handlers that were there come back on
    exit."""

    def __init__(self) -> None:
        self.received: int | None = None
        self.holding = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():  # (elsewhere Python takes no handler)
            for s in STOP_SIGNALS:
                self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None) -> None:
        for s, handler in self._old.items():
            signal.signal(s, handler)
        self._old.clear()

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        first = self.received is None
        if first:
            self.received = signum
        if first and not self.holding:
            raise Stopped(signum)

    def hold(self) -> None:
        """From now on a signal is remembered, not raised (the trial's outputs are being written)."""
        self.holding = True

    @property
    def name(self) -> str:
        return signal_name(self.received) if self.received is not None else ""

    @property
    def exit_code(self) -> int:
        return 128 + (self.received or 0)
