"""One line on stderr per stage of a trial, so a 20-step trial is not minutes of silence.

    [proposed moderate t0] flat cloth in view: C 0.412 (11.9 s)
    [proposed moderate t0] wrinkled: R 0.8600 (4.1 s)
    [proposed moderate t0] step 3/20: R 0.9120 (+0.0310), pressed at (0.512, 0.101) m towards 35 deg (2.3 s)
    [proposed moderate t0] step 4/20: R 0.9933 (+0.0813) flat, pressed at (0.498, 0.090) m towards 40 deg (2.2 s)

R is printed with enough digits to tell which side of the flat threshold it lies on (0.98999,
not 0.9900, where 0.99 is the threshold: `format_r`), "flat" beside it once it is above,
and each change is the difference of the two printed values. `verbose=false` leaves only the
JSON line at the end. A trial observer like the recorder.
"""

from __future__ import annotations

import math
import sys
import time
from decimal import Decimal
from typing import TextIO

import numpy as np

from flatten.hal import Frame
from flatten.metrics import FLAT_THRESHOLD, coverage, is_flat
from flatten.policies.base import Action
from flatten.trial import StepRecord

R_DIGITS = 4  # R's decimals, more where 4 would put it on the other side of the threshold


def format_r(r: float, threshold: float = FLAT_THRESHOLD) -> str:
    """R with 4 decimals, or as many more (up to 9) as it takes for the printed value to lie on
    the same side of `threshold` as R itself: 0.98999 is "0.98999", never "0.9900", which would
    read as flat where 0.99 is the threshold (R > 0.99)."""
    text = f"{r:.{R_DIGITS}f}"
    for digits in range(R_DIGITS, 10):
        text = f"{r:.{digits}f}"
        shown = float(text)
        if is_flat(shown, threshold) == is_flat(r, threshold) and (shown != threshold or r == threshold):
            break
    return text


def printed_change(now: str, before: str) -> str:
    """The difference of two printed values, as printed (exact: decimal arithmetic)."""
    change = Decimal(now) - Decimal(before)
    return f"{change:+f}" if change else f"+{abs(change):f}"  # (no -0.0000)


class ProgressLines:
    def __init__(self, label: str, max_steps: int, stream: TextIO | None = None,
                 flat_threshold: float = FLAT_THRESHOLD) -> None:
        self.label, self.max_steps, self.flat_threshold = label, max_steps, flat_threshold
        self.stream = stream if stream is not None else sys.stderr
        self._since = time.perf_counter()
        self._full: float | None = None
        self._last_r: str | None = None  # the R last printed, as printed

    def _print(self, text: str) -> None:
        now = time.perf_counter()
        print(f"[{self.label}] {text} ({now - self._since:.1f} s)", file=self.stream, flush=True)
        self._since = now

    def _r(self, r: float) -> str:
        text = format_r(r, self.flat_threshold)
        change = "" if self._last_r is None else f" ({printed_change(text, self._last_r)})"
        self._last_r = text
        return f"R {text}{change}" + (" flat" if is_flat(r, self.flat_threshold) else "")

    def on_frame(self, step: int, stage: str, frame: Frame, mask: np.ndarray) -> None:
        if stage == "flat":
            self._full = coverage(mask)
            self._print(f"flat cloth in view: C {self._full:.3f}")
        elif stage == "wrinkled" and self._full:
            self._print(f"wrinkled: {self._r(coverage(mask) / self._full)}")

    def on_action(self, step: int, decided_on: Frame, action: Action, record: StepRecord) -> None:
        x, y = record.start_base[:2]
        # 0 = away from the robot, 90 = its left, as the real cell's console says it
        heading = round(math.degrees(math.atan2(record.direction_base[1], record.direction_base[0]))) % 360  # (359.7: 0)
        self._print(f"step {step}/{self.max_steps}: {self._r(record.relative_coverage)}, pressed at ({x:.3f}, {y:.3f}) m "
                    f"towards {heading} deg")
