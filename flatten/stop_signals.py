"""SIGINT (Ctrl-C) and SIGTERM (a scheduler's or a terminal's stop) during a trial.

Both raise `Stopped`, a KeyboardInterrupt, so that the procedure's own stop takes them: it ends
the trial where it is (stop_reason "interrupted: ..."), and the entry point still writes
results.json (complete: false: a resumed sweep runs the trial again) and finishes the
recordings (`uninterrupted` holds a signal until a file's write, or a capture's entry in the
record, is done).
Only the first signal raises; those after it, and any once the trial's outputs are being
written, are remembered, not raised, so that the writing finishes. The process then exits
128 + the signal's number (130 for SIGINT, 143 for SIGTERM).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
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


class _Holding:
    """The handler `uninterrupted` puts in place: it keeps the signals that come, in order."""

    def __init__(self) -> None:
        self.came: list[int] = []

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.came.append(signum)


@contextmanager
def uninterrupted() -> Iterator[None]:
    """Hold SIGINT and SIGTERM (where Python handles them: Ctrl-C's KeyboardInterrupt, the
    entry point's `StopSignals`) until the block ends, then hand the first to its handler.
    A KeyboardInterrupt raised half-way through a file's write (an MCAP chunk, a video packet),
    or between a capture and its place in the trial's record, would leave a file its reader
    refuses or a video with a frame the record lacks; raised after it, the procedure's stop
    finds everything whole. Inside another such block (its holder is the handler) it leaves
    the holding to that one; off the main thread (where Python runs no handler) it does nothing."""
    if threading.current_thread() is not threading.main_thread() or isinstance(signal.getsignal(signal.SIGINT), _Holding):
        yield
        return
    handlers: dict[int, Any] = {int(s): signal.getsignal(s) for s in STOP_SIGNALS}
    holding = _Holding()
    held = [s for s, h in handlers.items() if callable(h)]
    for s in held:
        signal.signal(s, holding)
    try:
        yield
    finally:
        for s in held:
            signal.signal(s, handlers[s])
        for signum in holding.came[:1]:  # (the first: its handler ends the block's caller)
            handler = handlers[signum]
            if callable(handler):
                handler(signum, None)
