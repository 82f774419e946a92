"""One line on stderr per stage of a trial, so a 20-step trial is not minutes of silence.

    [proposed moderate t0] flat cloth in view: C 0.412 (11.9 s)
    [proposed moderate t0] wrinkled: R 0.860 (4.1 s)
    [proposed moderate t0] step 3/20: R 0.912 (+0.031), pressed at (0.512, 0.101) m towards 35 deg (2.3 s)

`verbose=false` leaves only the JSON line at the end. A trial observer like the recorder.
"""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO

import numpy as np

from flatten.hal import Frame
from flatten.metrics import coverage
from flatten.policies.base import Action
from flatten.trial import StepRecord


class ProgressLines:
    def __init__(self, label: str, max_steps: int, stream: TextIO | None = None) -> None:
        self.label, self.max_steps = label, max_steps
        self.stream = stream if stream is not None else sys.stderr
        self._since = time.perf_counter()
        self._full: float | None = None
        self._last_r: float | None = None

    def _print(self, text: str) -> None:
        now = time.perf_counter()
        print(f"[{self.label}] {text} ({now - self._since:.1f} s)", file=self.stream, flush=True)
        self._since = now

    def on_frame(self, step: int, stage: str, frame: Frame, mask: np.ndarray) -> None:
        if stage == "flat":
            self._full = coverage(mask)
            self._print(f"flat cloth in view: C {self._full:.3f}")
        elif stage == "wrinkled" and self._full:
            self._last_r = coverage(mask) / self._full
            self._print(f"wrinkled: R {self._last_r:.3f}")

    def on_action(self, step: int, decided_on: Frame, action: Action, record: StepRecord) -> None:
        r = record.relative_coverage
        change = "" if self._last_r is None else f" ({round(r - self._last_r, 3) + 0.0:+.3f})"  # (no -0.000)
        x, y = record.start_base[:2]
        # 0 = away from the robot, 90 = its left, as the real cell's console says it
        heading = round(math.degrees(math.atan2(record.direction_base[1], record.direction_base[0]))) % 360  # (359.7: 0)
        self._last_r = r
        self._print(f"step {step}/{self.max_steps}: R {r:.3f}{change}, pressed at ({x:.3f}, {y:.3f}) m "
                    f"towards {heading} deg")
