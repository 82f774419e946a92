"""Where a trial's wall time goes: exclusive time per stage. The clock is the trial's
`StageTimer` (flatten/timing.py): the camera, arm, cloth, operator and environment run their
work inside `timer.stage(NAME)`, and the clock adds the time up.

Exclusive time: a stage's figure leaves out the stages entered inside it (the cloth steps
that the arm's physics steps call count as cloth, not as arm), so the stages add up to the
trial's wall time, "other" being what no stage claims. The cloth stepped while the operator
wrinkles counts as wrinkling.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from flatten.timing import CLOTH_STEPS, OTHER, STAGES, WRINKLING


@dataclass
class StageClock:
    seconds: dict[str, float] = field(default_factory=lambda: defaultdict(float))
    calls: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    _stack: list[list] = field(default_factory=list)  # [stage, t0, time spent in inner stages]

    def _enter(self, stage: str) -> None:
        if stage == CLOTH_STEPS and self.inside(WRINKLING):
            stage = WRINKLING
        self._stack.append([stage, time.perf_counter(), 0.0])

    def _leave(self) -> None:
        stage, t0, inner = self._stack.pop()
        elapsed = time.perf_counter() - t0
        self.seconds[stage] += elapsed - inner
        self.calls[stage] += 1
        if self._stack:
            self._stack[-1][2] += elapsed

    def inside(self, stage: str) -> bool:
        return any(frame[0] == stage for frame in self._stack)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        self._enter(name)
        try:
            yield
        finally:
            self._leave()

    def table(self, total_s: float) -> list[dict[str, Any]]:
        """One row a stage (seconds, share of the total, calls), "other" what none claims."""
        claimed = sum(self.seconds.values())
        seconds = dict(self.seconds)
        seconds[OTHER] = seconds.get(OTHER, 0.0) + max(0.0, total_s - claimed)
        return [{"stage": name, "wall_s": round(seconds.get(name, 0.0), 2),
                 "share": round(seconds.get(name, 0.0) / total_s, 3) if total_s > 0 else 0.0,
                 "calls": self.calls.get(name, 0)}
                for name in STAGES if name in seconds]
