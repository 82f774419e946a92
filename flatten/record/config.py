"""The `record:` section of the config: which sinks a trial writes, and how."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

from flatten.checked_dataclass import dataclass_from
from flatten.errors import UsageError

DEFAULT_RERUN_PORT = 9876
RERUN_SCHEMES = {"rerun": DEFAULT_RERUN_PORT, "rerun+http": DEFAULT_RERUN_PORT, "rerun+https": 443}
HOST = re.compile(r"[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?|\[[0-9A-Fa-f:.]+\]")
CONNECT_FORMS = "host:port (127.0.0.1:9876), a rerun+http://HOST:PORT/proxy URL, or true (this machine's default viewer)"


@dataclass(frozen=True)
class RecordConfig:
    """rerun: write trial.rrd; mcap: write trial.mcap; rerun_connect: also stream to a
    running Rerun viewer (host:port, a rerun+http:// URL, or true for the local default);
    jpeg_quality: of the camera and overlay images in both files; depth: also record the
    depth image (16-bit millimetres, about 1 MB a capture); mesh: the cloth mesh where the
    backend has one (simulation); video: write trial.mp4, every capture in order with the
    decision drawn on those decided on (the entry point writes it: flatten/record/pictures.py)."""

    rerun: bool = True
    mcap: bool = True
    rerun_connect: Any = None
    jpeg_quality: int = 90
    depth: bool = False
    mesh: bool = True
    video: bool = True

    def __post_init__(self) -> None:
        for name in ("rerun", "mcap", "depth", "mesh", "video"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"record.{name} must be true or false, got {getattr(self, name)!r}")
        q = self.jpeg_quality
        if not isinstance(q, int) or isinstance(q, bool) or not 1 <= q <= 100:
            raise ValueError(f"record.jpeg_quality must be an integer in [1, 100], got {q!r}")
        check_rerun_connect(self.rerun_connect)

    @classmethod
    def from_config(cls, values: Any) -> RecordConfig:
        if values is None:
            return cls()
        if not isinstance(values, dict):
            raise UsageError(f"record must be a section of keys (record.rerun=false, ...), got {values!r}")
        return dataclass_from(cls, dict(values), "record")

    @property
    def rerun_address(self) -> tuple[str, int] | None:
        """(host, port) of the viewer to stream to, or None."""
        url = self.rerun_url
        if url is None:
            return None
        parts = urlsplit(url)
        return (parts.hostname or "127.0.0.1"), parts.port or RERUN_SCHEMES.get(parts.scheme, DEFAULT_RERUN_PORT)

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
        if not re.search(r":[0-9]+$", c):
            c = f"{c}:{DEFAULT_RERUN_PORT}"
        return f"rerun+http://{c}/proxy"


def check_rerun_connect(value: Any) -> None:
    """record.rerun_connect in one of its forms (null or false: no streaming); else one line
    naming them."""
    if value is None or isinstance(value, bool):
        return
    if isinstance(value, int):  # (YAML reads a bare port as a number)
        raise ValueError(f"record.rerun_connect must be {CONNECT_FORMS}, got {value!r}: a port alone? "
                         f"write record.rerun_connect=127.0.0.1:{value}")
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"record.rerun_connect must be {CONNECT_FORMS}, got {value!r}")
    text = value.strip()
    if "://" in text:
        try:
            parts = urlsplit(text)
            port = parts.port  # (raises for a port that is no number or out of range)
        except ValueError as err:
            raise ValueError(f"record.rerun_connect {text!r} is not a URL ({err}); it must be {CONNECT_FORMS}") from None
        if parts.scheme not in RERUN_SCHEMES:
            raise ValueError(f"record.rerun_connect {text!r}: the scheme must be one of "
                             f"{', '.join(s + '://' for s in RERUN_SCHEMES)}")
        if not parts.hostname:
            raise ValueError(f"record.rerun_connect {text!r} names no host; it must be {CONNECT_FORMS}")
        if port == 0:
            raise ValueError(f"record.rerun_connect {text!r}: port 0 is no viewer's")
        return
    host, colon, port_text = text.rpartition(":") if not text.endswith("]") else (text, "", "")
    if not colon:
        host, port_text = text, str(DEFAULT_RERUN_PORT)
    if not HOST.fullmatch(host) or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ValueError(f"record.rerun_connect must be {CONNECT_FORMS}, got {value!r}")
