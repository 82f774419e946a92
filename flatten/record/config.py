"""The `record:` section of the config: which sinks a trial writes, and how."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from flatten.checked_dataclass import dataclass_from
from flatten.errors import UsageError

DEFAULT_RERUN_PORT = 9876


@dataclass(frozen=True)
class RecordConfig:
    """rerun: write trial.rrd; mcap: write trial.mcap; rerun_connect: also stream to a
    running Rerun viewer (host:port, a rerun+http:// URL, or true for the local default);
    jpeg_quality: of the camera and overlay images in both files; depth: also record the
    depth image (16-bit millimetres, about 1 MB a capture); mesh: the cloth mesh where the
    backend has one (simulation)."""

    rerun: bool = True
    mcap: bool = True
    rerun_connect: Any = None
    jpeg_quality: int = 90
    depth: bool = False
    mesh: bool = True

    def __post_init__(self) -> None:
        for name in ("rerun", "mcap", "depth", "mesh"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"record.{name} must be true or false, got {getattr(self, name)!r}")
        q = self.jpeg_quality
        if not isinstance(q, int) or isinstance(q, bool) or not 1 <= q <= 100:
            raise ValueError(f"record.jpeg_quality must be an integer in [1, 100], got {q!r}")
        c = self.rerun_connect
        if c is not None and c is not True and c is not False and not (isinstance(c, str) and c.strip()):
            raise ValueError(f"record.rerun_connect must be host:port, a rerun+http:// URL or true, got {c!r}")

    @classmethod
    def from_config(cls, values: Any) -> RecordConfig:
        if values is None:
            return cls()
        if not isinstance(values, dict):
            raise UsageError(f"record must be a section of keys (record.rerun=false, ...), got {values!r}")
        return dataclass_from(cls, dict(values), "record")

    @property
    def rerun_url(self) -> str | None:
        """The gRPC URL of the viewer to stream to, or None."""
        c = self.rerun_connect
        if c is None or c is False:
            return None
        if c is True:
            return f"rerun+http://127.0.0.1:{DEFAULT_RERUN_PORT}/proxy"
        c = c.strip()
        if "://" in c:
            return c
        if ":" not in c:
            c = f"{c}:{DEFAULT_RERUN_PORT}"
        return f"rerun+http://{c}/proxy"
