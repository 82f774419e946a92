"""Observer hooks for where a trial's time goes: the parts that do the work (camera, arm,
cloth, operator, environment) run each piece of it inside `timer.stage(NAME)`, and a bench
(flatten/benchmarks/stage_clock.py) is the timer that adds the time up. Every part starts
with `NoTimer`, which costs a `nullcontext`.

The stage names are the bench's table rows; a part names the stage it is in (the arm knows
whether its finger is near the cloth), the clock decides how nested stages count.
"""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext
from typing import Protocol

SETUP = "setup"
RENDER = "render"
SEGMENTATION_AND_POLICY = "segmentation and policy"
REACH_CHECKS = "reach checks"
WRINKLING = "wrinkling (operator)"
ARM_FREE_SPACE = "arm physics, free space"
ARM_NEAR_CLOTH = "arm physics, near or on the cloth"
CLOTH_STEPS = "cloth steps"
RECORDING = "recording"
OTHER = "other"
STAGES = (SETUP, RENDER, SEGMENTATION_AND_POLICY, REACH_CHECKS, WRINKLING, ARM_FREE_SPACE, ARM_NEAR_CLOTH,
          CLOTH_STEPS, RECORDING, OTHER)

# The finger counts as near the cloth below this height of the ball's bottom above the table:
# approach and return happen above it, descent's end, touch-down, press, drag and lift-off below.
NEAR_TABLE_M = 0.02


class StageTimer(Protocol):
    def stage(self, name: str) -> AbstractContextManager[None]:
        """A context inside which the time counts as stage `name` (one of STAGES)."""
        ...


class NoTimer:
    """The timer of an untimed run."""

    def stage(self, name: str) -> AbstractContextManager[None]:
        return nullcontext()
