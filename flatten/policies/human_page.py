"""The web page of `method=human`: a small server in a background thread (the standard
library's ThreadingHTTPServer) that shows the camera image (or the proposed method's wrinkle
map) and takes the person's decision. Every request must carry the run's random access token
(403 otherwise). The page (human_page.html) long-polls /state for the step that wants a
decision, loads /image.jpg or /overlay.jpg and posts /decision; `Exchange` is what the page and
the policy (human.py) share.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import math
import socket
import socketserver
import sys
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

import cv2
import numpy as np

from flatten.perception import NoClothError, WrinkleDetector
from flatten.policies.base import Observation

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
            assert self._rgb is not None  # ask() gave the image of the step that waits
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


class PageServer(ThreadingHTTPServer):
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
    server: PageServer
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
