"""What every simulated workcell shares: the hardware (`SimulatedWorkcell`: camera, arm, the
cloth's health), the operator's steps as a script (`SimulatedOperatorSteps`: lay the cloth
flat, wrinkle it in the operator's style) and the simulator's truth (`SimulatedTruth`: the
cloth mesh, the whole cloth's coverage, the camera's true mounting). A backend subclasses the
three with its engine's parts."""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np

from backends.panda import robot_model
from backends.sim.camera import SimulatedCamera
from backends.sim.impedance_arm import ImpedanceArm
from flatten import hal
from flatten.metrics import top_down_area
from flatten.operators import CrumpleMotion, CrumpleStyle, PalmGesture, PickLiftDrop, plan_more, plan_wrinkles
from flatten.timing import CLOTH_STEPS, WRINKLING, NoTimer, StageTimer


def mesh_coverage(cloth: Any) -> float:
    """The engine's cloth (positions(), faces(), flat_area()) seen from above over its flat area:
    one raster for every engine and for results backfilled from a recording."""
    return top_down_area(cloth.positions(), cloth.faces()) / float(cloth.flat_area())


class SimulatedOperatorSteps(hal.OperatorSteps):
    """Steps 1 and 3 as a script on the engine's `cloth` (reset_flat(), params.size_m): the arm
    waits at the observe pose, as the operator's hands do the work. `style` is the operator's
    (how many gestures or picks, how far), `motion` how the hands move (backend.crumple);
    `health` is the workcell's, asked after every move. A subclass implements the moves."""

    timer: StageTimer = NoTimer()  # the workcell's set_timer hands a bench's

    def __init__(self, cloth: Any, arm: ImpedanceArm, style: CrumpleStyle, motion: CrumpleMotion,
                 health: Callable[[], str | None]) -> None:
        self.cloth = cloth
        self.arm = arm
        self.style = style
        self.motion = motion
        self.health = health

    def make_flat(self) -> None:
        self.cloth.reset_flat()
        self.arm.reset()

    def make_wrinkles(self, rng: np.random.Generator) -> int:
        """The style's drawn moves; then, with `style.until_coverage`, one more move of the
        style at a time while the towel at rest (`settle_to_rest`) still covers that share of
        its flat area or more (`style.more_moves` at most). Returns how many moves it made."""
        style, size, palm = self.style, self.cloth.params.size_m, self.motion.palm_radius_m
        made = 0
        with self.timer.stage(WRINKLING):
            for move in plan_wrinkles(style, rng, size, palm):
                made += 1
                if self._make(move):
                    return made
            if style.until_coverage is None:
                return made
            for _ in range(style.more_moves):
                if self.settle_to_rest() < style.until_coverage:
                    break
                more = plan_more(style, rng, size, palm)
                made += 1
                if self._make(more):
                    break
            else:
                self.settle_to_rest()
        return made

    def _make(self, move: PalmGesture | PickLiftDrop) -> bool:
        """One move; whether the cloth broke."""
        if isinstance(move, PalmGesture):
            self.slide_palms(move)
        else:
            self.pick_lift_drop(move)
        return self.health() is not None

    def coverage(self) -> float:
        """What the operator looks at: the towel's area seen from above over its flat area."""
        return mesh_coverage(self.cloth)

    def settle_to_rest(self, chunk_s: float = 0.5, still: float = 0.002, longest_s: float = 5.0) -> float:
        """Let the cloth lie, `chunk_s` at a time, until its coverage moves less than `still`
        over a chunk (`longest_s` at most); returns that coverage."""
        before = self.coverage()
        for _ in range(max(1, round(longest_s / chunk_s))):
            self.let_lie(chunk_s)
            now = self.coverage()
            if abs(now - before) < still or self.health():
                return now
            before = now
        return before

    @abstractmethod
    def let_lie(self, seconds: float) -> None:
        """Step the cloth, untouched, for `seconds`."""

    @abstractmethod
    def slide_palms(self, gesture: PalmGesture) -> None:
        """Hold the patch under each palm on the table and slide (and turn) it along the
        gesture's path, release, settle (cloth only; the arm waits at the observe pose)."""

    @abstractmethod
    def pick_lift_drop(self, move: PickLiftDrop) -> None:
        """Grab the patch at `move.grasp`, lift, carry, lower, release, settle (cloth only;
        the arm waits at the observe pose, as the operator's hands do the work)."""


class SimulatedTruth(hal.SimulatorTruth):
    """What the engine's `cloth` (positions(), faces(), flat_area()) is, whatever the camera
    sees of it. A subclass adds what its renderer tells of the image (`ground_truth`)."""

    def __init__(self, cloth: Any) -> None:
        self.cloth = cloth

    def true_tool_T_cam(self) -> np.ndarray:
        return robot_model.tool_T_cam()

    def cloth_coverage(self) -> float:
        return mesh_coverage(self.cloth)

    def deepest_sink_mm(self) -> float:
        return float(self.cloth.take_deepest_sink_mm())

    @abstractmethod
    def ground_truth(self) -> dict[str, Any]: ...


class SimulatedWorkcell(hal.Workcell):
    """The hardware of a simulated cell. A subclass builds, in its __init__, the engine's
    `cloth` (health()), the arm (an `ImpedanceArm`), the camera (a `SimulatedCamera`) and the cell's
    `SimulatedOperatorSteps` and `SimulatedTruth` (kept as `_operator_steps`, `_truth`), and
    says in `cloth_fault` what ails the cloth."""

    # Set by the subclass (declared here, not dataclass fields: this class is no dataclass).
    camera: SimulatedCamera
    arm: ImpedanceArm
    cloth: Any  # the engine's cloth: params, reset_flat(), step(...), health(), positions(), faces(), flat_area()
    style: CrumpleStyle  # the operator's (`operator_steps` wrinkles in it)
    config: Any  # the backend's typed config
    timer: StageTimer = NoTimer()
    _operator_steps: SimulatedOperatorSteps
    _truth: SimulatedTruth

    @property
    def operator_steps(self) -> SimulatedOperatorSteps:
        return self._operator_steps

    @property
    def truth(self) -> SimulatedTruth:
        return self._truth

    def set_timer(self, timer: StageTimer) -> None:
        self.timer = timer
        for part in (self.camera, self.arm, self.cloth, self._operator_steps):
            part.timer = timer

    def health(self) -> str | None:
        with self.timer.stage(CLOTH_STEPS):  # the cloth's own checks
            return self.cloth_fault()

    @abstractmethod
    def cloth_fault(self) -> str | None:
        """None while the cloth is sane (or out of the way: calibrating), else why not."""
