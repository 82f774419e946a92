"""A person chooses: a small local web page shows the camera image, the operator clicks
the operation point, then the drag direction, and confirms.

The page is served by the run itself (the standard library's ThreadingHTTPServer in a
background thread), on 127.0.0.1 and a free port by default; the URL, with its random
access token, is printed once on stderr when the first trial begins. Every request
without that token gets 403. Binding to an address other than a loopback one needs
`allow_remote: true`. `act` waits for the decision up to `timeout_s`, then ends the trial
with stop_reason "timeout: ...". The page (human_page.html) long-polls /state for the step
that wants a decision, loads /image.jpg (or /overlay.jpg: the proposed method's wrinkle
map) and posts /decision (the page and its server: human_page.py).
"""

from __future__ import annotations

import math
import secrets
import sys
import threading
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from flatten.errors import UsageError
from flatten.perception import WrinkleDetector
from flatten.perception.gabor import GaborParams
from flatten.perception.segmentation import SegmentParams
from flatten.policies.base import Action, Observation, PolicyBase, TrialStop
from flatten.policies.human_page import PAGE, Exchange, PageServer, is_loopback


@dataclass
class HumanPolicy(PolicyBase):
    """host, port: where the page is served (port 0: a free one); allow_remote: needed to
    bind anything but a loopback address (the token is then all that guards the robot).
    timeout_s: how long a step waits for the operator before the trial ends."""

    host: str = "127.0.0.1"
    port: int = 0
    allow_remote: bool = False
    timeout_s: float = 300.0
    gabor: GaborParams = field(default_factory=GaborParams)
    segment: SegmentParams = field(default_factory=SegmentParams)
    name: str = "human"
    image_only: ClassVar[bool] = False  # a person decides

    def __post_init__(self) -> None:
        self.check()
        self._token = secrets.token_urlsafe(24)
        self._detector = WrinkleDetector(self.gabor, self.segment)
        self._exchange: Exchange | None = None
        self._server: PageServer | None = None
        self._thread: threading.Thread | None = None

    def check(self) -> None:
        if not isinstance(self.host, str) or not self.host:
            raise ValueError(f"method.params.host must be an address, got {self.host!r}")
        if not isinstance(self.allow_remote, bool):
            raise ValueError(f"method.params.allow_remote must be true or false, got {self.allow_remote!r}")
        if not is_loopback(self.host) and not self.allow_remote:
            raise ValueError(f"method.params.host={self.host} is not a loopback address; anyone who can reach it "
                             "could steer the robot: set method.params.allow_remote=true to serve it anyway")
        if not isinstance(self.port, int) or isinstance(self.port, bool) or not 0 <= self.port <= 65535:
            raise ValueError(f"method.params.port must be an integer in [0, 65535] (0: a free one), got {self.port!r}")
        if (not isinstance(self.timeout_s, (int, float)) or isinstance(self.timeout_s, bool)
                or not math.isfinite(self.timeout_s) or self.timeout_s <= 0):
            raise ValueError(f"method.params.timeout_s must be a positive number of seconds, got {self.timeout_s!r}")

    @property
    def url(self) -> str | None:
        """The page's address with its token, once the server runs."""
        if self._server is None:
            return None
        host, port = self._server.server_address[:2]
        if isinstance(host, bytes):  # socketserver's type allows it; an IP server's host is a str
            host = host.decode()
        return f"http://{f'[{host}]' if ':' in host else host}:{port}/?token={self._token}"

    def begin_trial(self, workcell: Any = None) -> None:
        self._start()

    def _start(self) -> None:
        if self._server is not None:
            return
        self._exchange = Exchange(self._detector)
        try:
            self._server = PageServer((self.host, self.port), self._exchange, self._token, PAGE.read_bytes())
        except OSError as err:  # a port in use, an address not on this machine: the user's to change
            self._exchange = None
            raise UsageError(f"method=human cannot serve its page on {self.host}:{self.port} "
                             f"({err.strerror or err}); choose another method.params.port or host") from None
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.1},
                                        name="human-page", daemon=True)
        self._thread.start()
        print(f"method=human: open {self.url} to choose each press and drag", file=sys.stderr, flush=True)

    def act(self, obs: Observation, rng: np.random.Generator) -> Action:
        self._start()  # lazily, for a caller without begin_trial
        assert self._exchange is not None
        self._exchange.ask(obs)
        decision = self._exchange.wait(self.timeout_s)
        if decision is None:
            raise TrialStop("timeout", f"no decision from the operator within {self.timeout_s:g} s")
        pixel, direction = decision
        info: dict[str, Any] = {"source": "human"}
        if obs.mask is not None:
            info["mask"] = obs.mask  # the cloth's outline on the overlays
        return Action(pixel=pixel, direction=direction, info=info)

    def end_trial(self) -> None:
        """Stop serving: pending long-polls return, the port is freed, no thread is left."""
        if self._server is None:
            return
        assert self._exchange is not None and self._thread is not None
        self._exchange.close()
        self._server.shutdown()
        self._server.server_close()
        self._thread.join()
        self._server = self._thread = None
