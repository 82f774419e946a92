"""A person chooses: a small local web page shows the camera image, the operator clicks
the operation point, then the drag direction, and confirms.

The page is served by the run itself (the standard library's ThreadingHTTPServer in a
background thread), on 127.0.0.1 and a free port by default; the URL, with its random
access token, is printed once on stderr when the first trial begins. Every request
without that token gets 403. Binding to an address other than a loopback one needs
`allow_remote: true`. `act` waits for the decision up to `timeout_s`, then ends the trial
with stop_reason "timeout: ...". The page (human_page.html) long-polls /state for the step
that wants a decision, loads /image.jpg (or /overlay.jpg: the proposed method's wrinkle
map) and posts /decision.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import math
import secrets
import socket
import socketserver
import sys
import threading
from dataclasses import dataclass, field
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any, ClassVar
from urllib.parse import parse_qs, urlsplit

import cv2
import numpy as np

from flatten.cli import UsageError
from flatten.gabor import GaborParams
from flatten.perception import NoClothError, WrinkleDetector
from flatten.policies.base import Action, Observation, PolicyBase, TrialStop
from flatten.segmentation import SegmentParams

PAGE = Path(__file__).with_name("human_page.html")
LONG_POLL_S = 10.0  # how long /state holds a request open when nothing changed
REQUEST_TIMEOUT_S = 5.0  # a client that sends nothing cannot hold a handler thread longer
MAX_BODY = 4096


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to anything


class Exchange:
    """What `act` and the page share: the step that wants a decision, its image, and the
    decision once confirmed. `version` changes with every change the page should see."""

    def __init__(self, detector: WrinkleDetector) -> None:
        self._cond = threading.Condition()
        self._detector = detector
        self.version = 0
        self.step = 0
        self.waiting = False
        self.closed = False
        self.message = ("the run is laying the cloth flat and wrinkling it (steps 1-3); "
                        "its image comes here when the first decision is due")
        self._rgb: np.ndarray | None = None
        self._mask: np.ndarray | None = None
        self._jpeg: dict[str, bytes] = {}
        self._decision: tuple[tuple[float, float], tuple[float, float]] | None = None

    def _changed(self, message: str) -> None:
        self.message = message
        self.version += 1
        self._cond.notify_all()

    def ask(self, obs: Observation) -> int:
        with self._cond:
            self.step += 1
            self._rgb, self._mask, self._jpeg, self._decision = obs.rgb, obs.mask, {}, None
            self.waiting = True
            self._changed(f"step {self.step}: click the operation point, then the drag direction")
            return self.step

    def wait(self, timeout_s: float) -> tuple[tuple[float, float], tuple[float, float]] | None:
        with self._cond:
            self._cond.wait_for(lambda: self._decision is not None or self.closed, timeout=timeout_s)
            decision, self._decision = self._decision, None
            if self.waiting:
                self.waiting = False
                self._changed(f"step {self.step}: no decision within {timeout_s:g} s; the trial ended")
            return decision

    def close(self) -> None:
        with self._cond:
            self.closed, self.waiting = True, False
            self._changed("the trial has ended")

    def state(self, since: int | None) -> dict[str, Any]:
        with self._cond:
            if since == self.version and not self.closed:
                self._cond.wait_for(lambda: self.version != since or self.closed, timeout=LONG_POLL_S)
            h, w = self._rgb.shape[:2] if self._rgb is not None else (0, 0)
            return {"version": self.version, "step": self.step, "waiting": self.waiting, "closed": self.closed,
                    "message": self.message, "width": w, "height": h}

    def image(self, kind: str) -> bytes | None:
        """JPEG of the current image ("image") or of its wrinkle overlay ("overlay")."""
        with self._cond:
            if self._rgb is None:
                return None
            if kind not in self._jpeg:
                rgb = self._rgb
                if kind == "overlay":
                    # imported here: flatten.overlay imports the policies
                    from flatten.overlay import draw_wrinkle_map

                    try:  # the proposed method's view: block magnitudes and stretching directions
                        rgb = draw_wrinkle_map(rgb, self._detector(rgb, self._mask))
                    except (NoClothError, ValueError):
                        pass  # nothing to overlay: the plain image
                ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, 90])
                self._jpeg[kind] = buf.tobytes() if ok else b""
            return self._jpeg[kind]

    def decide(self, step: Any, pixel: Any, toward: Any) -> tuple[HTTPStatus, str]:
        """The page's confirmed clicks, in image pixels; refused with a reason when stale,
        outside the image or without a direction."""
        try:
            p = [float(x) for x in pixel]
            t = [float(x) for x in toward]
            ok = len(p) == 2 and len(t) == 2 and all(math.isfinite(x) for x in p + t) and isinstance(step, int)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            return HTTPStatus.BAD_REQUEST, "send {step, pixel: [u, v], toward: [u, v]} in image pixels"
        with self._cond:
            if not self.waiting or step != self.step:
                return HTTPStatus.CONFLICT, f"step {step} is not waiting for a decision (now: step {self.step})"
            h, w = self._rgb.shape[:2]
            if not (0 <= p[0] < w and 0 <= p[1] < h):
                return HTTPStatus.BAD_REQUEST, f"the operation point ({p[0]:g}, {p[1]:g}) is outside the {w}x{h} image"
            d = (t[0] - p[0], t[1] - p[1])
            if math.hypot(*d) == 0.0:
                return HTTPStatus.BAD_REQUEST, "both clicks are on the same pixel: undo and click a direction"
            self._decision = ((p[0], p[1]), d)
            self.waiting = False
            self._changed(f"step {self.step}: sent; the robot is moving")
            return HTTPStatus.OK, "sent"


class _Server(ThreadingHTTPServer):
    # Handler threads are joined on close (each serves one request and has a socket
    # timeout), so that no thread outlives the trial.
    daemon_threads = False
    block_on_close = True

    def __init__(self, address: tuple[str, int], exchange: Exchange, token: str, page: bytes) -> None:
        self.address_family = socket.AF_INET6 if ":" in address[0] else socket.AF_INET
        self.exchange, self.token, self.page = exchange, token, page
        super().__init__(address, _Handler)

    def server_bind(self) -> None:
        # HTTPServer's own looks the host name up (getfqdn), which can hang without DNS.
        socketserver.TCPServer.server_bind(self)
        self.server_name, self.server_port = str(self.server_address[0]), int(self.server_address[1])

    def handle_error(self, request: Any, client_address: Any) -> None:
        if not isinstance(sys.exc_info()[1], (ConnectionError, TimeoutError)):  # a closed tab is not news
            super().handle_error(request, client_address)


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    timeout = REQUEST_TIMEOUT_S

    def log_message(self, format: str, *args: Any) -> None:
        pass  # the terminal shows the trial, not every poll

    def _authorised(self, query: dict[str, list[str]]) -> bool:
        given = query.get("token", [""])[0]
        if hmac.compare_digest(given.encode(), self.server.token.encode()):
            return True
        self._send(HTTPStatus.FORBIDDEN, b"forbidden: open the URL printed by the run, with its token\n", "text/plain")
        return False

    def _send(self, status: HTTPStatus, body: bytes, content_type: str) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        self.wfile.write(body)

    def _json(self, status: HTTPStatus, data: dict[str, Any]) -> None:
        self._send(status, json.dumps(data).encode(), "application/json")

    def do_GET(self) -> None:
        url = urlsplit(self.path)
        query = parse_qs(url.query)
        if url.path == "/favicon.ico":  # asked for by the browser, without the token
            self._send(HTTPStatus.NO_CONTENT, b"", "image/x-icon")
            return
        if not self._authorised(query):
            return
        exchange = self.server.exchange
        if url.path in ("/", "/index.html"):
            self._send(HTTPStatus.OK, self.server.page, "text/html; charset=utf-8")
        elif url.path == "/state":
            try:
                since = int(query["since"][0]) if "since" in query else None
            except ValueError:
                since = None
            self._json(HTTPStatus.OK, exchange.state(since))
        elif url.path in ("/image.jpg", "/overlay.jpg"):
            jpeg = exchange.image(url.path[1:-4])
            if jpeg is None:
                self._send(HTTPStatus.NOT_FOUND, b"no image yet\n", "text/plain")
            else:
                self._send(HTTPStatus.OK, jpeg, "image/jpeg")
        else:
            self._send(HTTPStatus.NOT_FOUND, b"not found\n", "text/plain")

    def do_POST(self) -> None:
        url = urlsplit(self.path)
        if not self._authorised(parse_qs(url.query)):
            return
        if url.path != "/decision":
            self._send(HTTPStatus.NOT_FOUND, b"not found\n", "text/plain")
            return
        try:
            length = int(self.headers.get("Content-Length", "0"))
            if not 0 < length <= MAX_BODY:
                raise ValueError("bad length")
            body = json.loads(self.rfile.read(length))
            if not isinstance(body, dict):
                raise ValueError("not an object")
        except (ValueError, OSError):
            self._json(HTTPStatus.BAD_REQUEST, {"ok": False, "message": "send a JSON object"})
            return
        status, message = self.server.exchange.decide(body.get("step"), body.get("pixel"), body.get("toward"))
        self._json(status, {"ok": status == HTTPStatus.OK, "message": message})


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
        self._token = secrets.token_urlsafe(24)
        self._detector = WrinkleDetector(self.gabor, self.segment)
        self._exchange: Exchange | None = None
        self._server: _Server | None = None
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str | None:
        """The page's address with its token, once the server runs."""
        if self._server is None:
            return None
        host, port = self._server.server_address[:2]
        return f"http://{f'[{host}]' if ':' in host else host}:{port}/?token={self._token}"

    def begin_trial(self, workcell: Any = None) -> None:
        self._start()

    def _start(self) -> None:
        if self._server is not None:
            return
        self._exchange = Exchange(self._detector)
        try:
            self._server = _Server((self.host, self.port), self._exchange, self._token, PAGE.read_bytes())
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
