"""Import pybullet and open DIRECT clients without their C-level chatter on stdout.

pybullet prints "pybullet build time: ..." on import (stderr) and "argv[0]=" on every connect
(stdout) with C printf; on a pipe these sit in libc's buffer and come out at process exit, after (and
in the way of) the one JSON line that `python -m flatten.run` ends with. Both are sent
to /dev/null here (libc's buffer is flushed while stdout points there)."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Send what C code writes to stdout and stderr meanwhile to /dev/null."""
    try:
        libc = ctypes.CDLL(None)
        fds = [s.fileno() for s in (sys.__stdout__, sys.__stderr__) if s is not None]
    except (OSError, AttributeError, ValueError):
        yield
        return
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    libc.fflush(None)
    saved = [os.dup(fd) for fd in fds]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            os.dup2(devnull, fd)
        yield
        libc.fflush(None)
    finally:
        for fd, old in zip(fds, saved):
            os.dup2(old, fd)
            os.close(old)
        os.close(devnull)


with quiet_stdout():
    import pybullet as p
    from pybullet_utils import bullet_client


def connect() -> bullet_client.BulletClient:
    """A new DIRECT-mode client (its own physics server; no module-level state used)."""
    with quiet_stdout():
        return bullet_client.BulletClient(connection_mode=p.DIRECT)


__all__ = ["connect", "p", "quiet_stdout"]
