"""Where a trial's wall time goes: exclusive time per stage, by wrapping the methods of one
trial's own objects (the workcell's camera, arm, controller and cloth, the policy, the
observers) for as long as the clock is attached. Nothing global is changed except
`flatten.env.segment_cloth` (the environment's segmentation of each capture), swapped for a
timed copy inside `timing()` and restored.

Exclusive time: a stage's figure leaves out the stages called inside it (the cloth steps
that the arm's physics steps call through their hooks count as cloth, not as arm), so the
stages add up to the trial's wall time, "other" being what no stage claims.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

# The finger counts as near the cloth below this height of the ball's bottom above the table:
# approach and return happen above it, descent's end, touch-down, press, drag and lift-off below.
NEAR_TABLE_M = 0.02

STAGES = ("setup", "render", "segmentation and policy", "reach checks", "wrinkling (operator)", "arm physics, free space",
          "arm physics, near or on the cloth", "cloth steps", "recording", "other")


@dataclass
class StageClock:
    seconds: dict[str, float] = field(default_factory=lambda: defaultdict(float))
    calls: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    _stack: list[list] = field(default_factory=list)  # [stage, t0, time spent in inner stages]

    def _enter(self, stage: str) -> None:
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

    def timed(self, fn: Callable, stage: str | Callable[[], str]) -> Callable:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            self._enter(stage() if callable(stage) else stage)
            try:
                return fn(*args, **kwargs)
            finally:
                self._leave()

        return wrapper

    def wrap(self, obj: Any, name: str, stage: str | Callable[[], str]) -> None:
        """Replace obj.name (a bound method) by a timed one on this instance only."""
        if obj is not None and hasattr(obj, name):
            setattr(obj, name, self.timed(getattr(obj, name), stage))

    def attach(self, cell: Any, policy: Any, observers: list[Any]) -> None:
        """Time one trial's objects: a simulated workcell (arm, controller, cloth, camera) or
        any other (then its arm's motions count as free-space arm time)."""
        self.wrap(cell.camera, "capture", "render")
        self.wrap(policy, "act", "segmentation and policy")
        self.wrap(cell, "make_wrinkles", "wrinkling (operator)")
        for observer in observers:
            for name in ("on_frame", "on_action", "close"):
                self.wrap(observer, name, "recording")
        cloth = getattr(cell, "cloth", None)
        for name in ("step", "settle"):
            self.wrap(cloth, name, lambda: "wrinkling (operator)" if self.inside("wrinkling (operator)") else "cloth steps")
        arm = cell.arm
        self.wrap(arm, "press_refusal", "reach checks")
        controller = getattr(arm, "controller", None)
        if controller is None:
            for name in ("press_drag", "move_to", "home"):
                self.wrap(arm, name, "arm physics, free space")
            return
        table_z = arm.table_top_z
        from backends.panda.robot_model import BALL_RADIUS

        def arm_stage() -> str:
            state = controller.state
            if state is not None and state.tool_pose[2, 3] - BALL_RADIUS - table_z < NEAR_TABLE_M:
                return "arm physics, near or on the cloth"
            return "arm physics, free space"

        for name in ("step", "_advance"):
            self.wrap(arm, name, arm_stage)
        self.wrap(arm, "_glide", "arm physics, free space")
        self.wrap(cell, "health", "cloth steps")  # the cloth's own checks

    @contextmanager
    def timing(self) -> Iterator[None]:
        """The environment's segmentation timed too, while inside."""
        from flatten import env

        original = env.segment_cloth
        env.segment_cloth = self.timed(original, "segmentation and policy")
        try:
            yield
        finally:
            env.segment_cloth = original

    def table(self, total_s: float) -> list[dict[str, Any]]:
        """One row a stage (seconds, share of the total, calls), "other" what none claims."""
        claimed = sum(self.seconds.values())
        seconds = dict(self.seconds)
        seconds["other"] = seconds.get("other", 0.0) + max(0.0, total_s - claimed)
        return [{"stage": name, "wall_s": round(seconds.get(name, 0.0), 2),
                 "share": round(seconds.get(name, 0.0) / total_s, 3) if total_s > 0 else 0.0,
                 "calls": self.calls.get(name, 0)}
                for name in STAGES if name in seconds]
