"""What a person looks at after a trial, beside results.json: steps.png (StepStrip) and
trial.mp4 (TrialVideo), both trial observers fed by the procedure.

steps.png: the flat cloth (the reference of R), then for every press-and-drag the image it
was decided on with the decision drawn over it (flatten/overlay.py) and the R it was decided
at, and last the final capture with the final R. Tiles of 360 px at least, in one row up to 8
tiles, else in rows of 5 or 6 (the rows of one fewer tile have larger tiles): no empty tile.

trial.mp4: every capture in order (H.264, yuv420p, 2 frames a second), each labelled with its
stage and R; a capture a decision was made on shows that decision.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from flatten.hal import Frame
from flatten.metrics import FLAT_THRESHOLD, coverage, is_flat
from flatten.policies.base import Action
from flatten.progress import format_r
from flatten.record.recorder import Overlays
from flatten.trial import StepRecord

TILE_PX = 360
PER_ROW = 6  # tiles in the longest row, past ONE_ROW_MAX tiles
ONE_ROW_MAX = 8
# The largest a tile can be drawn: rows of one fewer tile (5 of 4 at the most) are scaled up to
# the others' width. A kept image is no larger, so a 200-step trial holds ~120 MB, not ~300.
KEEP_SCALE = 1.25
VIDEO_FPS = 2
SEAM_PX, SEAM_RGB = 2, (40, 40, 40)


def r_label(r: float | None, threshold: float) -> str:
    if r is None:
        return "R ?"
    return f"R {format_r(r, threshold)}" + (" flat" if is_flat(r, threshold) else "")


def draw_label(rgb: np.ndarray, label: str) -> np.ndarray:
    """`label` in white on a darkened band at the top left: readable on the light table and on
    the overlay's colours alike; sized to the image (0.7 of a 360 px tile's font)."""
    out = np.ascontiguousarray(rgb.copy())
    scale = max(0.4, 0.7 * out.shape[1] / TILE_PX)
    thickness = 2 if scale >= 0.6 else 1
    (width, height), base = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, scale, thickness)
    pad = max(4, int(round(8 * scale)))
    band = height + base + 2 * pad
    out[:band, : width + 2 * pad] //= 3
    cv2.putText(out, label, (pad, pad + height), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), thickness,
                cv2.LINE_AA)
    return out


def row_lengths(n: int, per_row: int = PER_ROW, one_row_max: int = ONE_ROW_MAX) -> list[int]:
    """Tiles per row: all in one row up to `one_row_max`, else ceil(n / per_row) rows as even as
    can be (22 -> 6, 6, 5, 5)."""
    if n <= one_row_max:
        return [n]
    rows = -(-n // per_row)
    base, extra = divmod(n, rows)
    return [base + 1] * extra + [base] * (rows - extra)


class StepStrip:
    """steps.png (see the module's docstring)."""

    def __init__(self, overlays: Overlays, tile: int = TILE_PX, flat_threshold: float = FLAT_THRESHOLD) -> None:
        self.overlays, self.tile, self.flat_threshold = overlays, tile, flat_threshold
        self.tiles: list[tuple[np.ndarray, str]] = []  # (image, label), the final capture's not among them
        self._full: float | None = None
        self._seen: list[tuple[Frame, float | None]] = []  # the latest few captures and their R
        self._last: tuple[np.ndarray, float | None] | None = None  # the latest capture (the final one, at the end)

    def _keep(self, rgb: np.ndarray) -> np.ndarray:
        side = int(np.ceil(self.tile * KEEP_SCALE))
        h, w = rgb.shape[:2]
        if max(h, w) <= side:
            return rgb.copy()
        f = side / max(h, w)
        return cv2.resize(rgb, (max(1, round(w * f)), max(1, round(h * f))), interpolation=cv2.INTER_AREA)

    def on_frame(self, step: int, stage: str, frame: Frame, mask: np.ndarray) -> None:
        if stage == "flat":
            self._full = coverage(mask)
            self.tiles.append((self._keep(frame.rgb), f"flat  C {self._full:.3f}"))
            return
        r = coverage(mask) / self._full if self._full else None
        self._seen = [*self._seen[-2:], (frame, r)]
        self._last = (self._keep(frame.rgb), r)

    def on_action(self, step: int, decided_on: Frame, action: Action, record: StepRecord) -> None:
        r = next((r for f, r in self._seen if f is decided_on), None)
        self.tiles.append((self._keep(self.overlays(decided_on.rgb, action)),
                           f"drag {step} at {r_label(r, self.flat_threshold)}"))

    def all_tiles(self) -> list[tuple[np.ndarray, str]]:
        """The tiles, the final capture last (a decision's tile is the capture before its drag:
        the final capture never has one)."""
        tiles = list(self.tiles)
        if self._last is not None:
            rgb, r = self._last
            tiles.append((rgb, f"final {r_label(r, self.flat_threshold)}"))
        return tiles

    def image(self) -> np.ndarray:
        """The tiles in full rows (see `row_lengths`), each labelled."""
        tiles = self.all_tiles()
        lengths = row_lengths(len(tiles))
        width = max(lengths) * self.tile
        rows, k = [], 0
        for n in lengths:
            height = round(width / n)
            cells = []
            for i in range(n):
                w = width * (i + 1) // n - width * i // n
                rgb, label = tiles[k]
                k += 1
                interpolation = cv2.INTER_AREA if rgb.shape[1] > w else cv2.INTER_LINEAR
                cell = draw_label(cv2.resize(rgb, (w, height), interpolation=interpolation), label)
                cell[:, -SEAM_PX:] = cell[-SEAM_PX:, :] = SEAM_RGB  # (tiles of the same table apart)
                cells.append(cell)
            rows.append(np.hstack(cells))
        return np.vstack(rows)


class TrialVideo:
    """trial.mp4 (see the module's docstring). A capture is encoded once no decision can still
    refer to it (two captures later); `close` encodes the rest and finishes the file. A video
    that cannot be written is one warning line, and the trial goes on without it."""

    def __init__(self, path: Path | str, overlays: Overlays, fps: int = VIDEO_FPS,
                 flat_threshold: float = FLAT_THRESHOLD) -> None:
        self.path, self.overlays, self.fps, self.flat_threshold = Path(path), overlays, fps, flat_threshold
        self.frames = 0  # encoded so far
        self._pending: list[list[Any]] = []  # [frame, rgb, label, R]
        self._full: float | None = None
        self._container: Any = None
        self._stream: Any = None
        self._size: tuple[int, int] | None = None
        self._failed = False
        self._closed = False

    def on_frame(self, step: int, stage: str, frame: Frame, mask: np.ndarray) -> None:
        r = None
        if stage == "flat":
            self._full = coverage(mask)
            label = f"flat  C {self._full:.3f}"
        else:
            r = coverage(mask) / self._full if self._full else None
            what = "wrinkled" if stage == "wrinkled" else f"after drag {step}" if stage == "after_drag" else stage
            label = f"{what}  {r_label(r, self.flat_threshold)}"
        self._pending.append([frame, frame.rgb, label, r])
        self._encode(keep=2)

    def on_action(self, step: int, decided_on: Frame, action: Action, record: StepRecord) -> None:
        for entry in self._pending:
            if entry[0] is decided_on:
                entry[1] = self.overlays(decided_on.rgb, action)
                entry[2] = f"drag {step} at {r_label(entry[3], self.flat_threshold)}"
        self._encode(keep=1)

    def _encode(self, keep: int) -> None:
        while len(self._pending) > keep:
            _, rgb, label, _ = self._pending.pop(0)
            if not self._failed:
                try:
                    self._write(draw_label(rgb, label))
                except Exception as err:  # (PyAV's errors, a full disk): the trial matters more
                    self._failed = True
                    print(f"warning: {self.path.name} could not be written ({type(err).__name__}: {err}); "
                          "the trial goes on without it", file=sys.stderr, flush=True)

    def _write(self, rgb: np.ndarray) -> None:
        import av

        if self._container is None:
            h, w = rgb.shape[:2]
            self._size = (w + w % 2, h + h % 2)  # yuv420p takes even sides
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._container = av.open(str(self.path), "w")
            self._stream = self._container.add_stream("libx264", rate=self.fps)
            self._stream.width, self._stream.height = self._size
            self._stream.pix_fmt = "yuv420p"
            self._stream.options = {"crf": "20", "preset": "veryfast"}
        assert self._size is not None
        if (rgb.shape[1], rgb.shape[0]) != self._size:
            rgb = cv2.resize(rgb, self._size, interpolation=cv2.INTER_LINEAR)
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
        frame.pts = self.frames
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._encode(keep=0)
        if self._container is None:
            return
        try:
            if not self._failed:
                for packet in self._stream.encode():
                    self._container.mux(packet)
        finally:
            self._container.close()
