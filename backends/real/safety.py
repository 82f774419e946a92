"""The safety envelope every motion of the real arm passes before it is sent.

Pure numpy: a command outside the envelope raises SafetyError with a one-line reason and
nothing moves. What it checks: the tool point (the finger ball's centre) inside the
workspace box over the table, the tool axis near straight down, the drag distance, and
the press depth below the measured surface; speeds, forces and collision thresholds are
checked once, in `config.check_within_envelope`, and the arm uses only those values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from backends.panda.robot_model import BALL_RADIUS
from flatten.hal import BackendError

from .config import PressConfig, SafetyConfig


class SafetyError(BackendError):
    """A command outside the safety envelope (refused before any motion)."""


def _fmt(p: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:.3f}" for x in p) + ")"


@dataclass(frozen=True)
class PressDragPlan:
    """Tool-point (ball centre) waypoints of one press-and-drag, base frame."""

    approach: np.ndarray  # above the start
    touch: np.ndarray  # ball bottom on the measured surface
    press: np.ndarray  # the impedance target below the surface at the start
    drag_end: np.ndarray  # the same depth at the end of the drag
    lift: np.ndarray  # above the end
    press_depth: float  # m below the surface, after the force bound
    surface_z: float


class Envelope:
    def __init__(self, safety: SafetyConfig, table_z: float) -> None:
        self.safety = safety
        self.table_z = float(table_z)
        s = safety
        self.lower = np.array([s.workspace_x[0], s.workspace_y[0], table_z + s.workspace_z[0]])
        self.upper = np.array([s.workspace_x[1], s.workspace_y[1], table_z + s.workspace_z[1]])

    def describe(self) -> str:
        return f"x [{self.lower[0]:.3f}, {self.upper[0]:.3f}], y [{self.lower[1]:.3f}, {self.upper[1]:.3f}], " \
               f"z [{self.lower[2]:.3f}, {self.upper[2]:.3f}]"

    def check_point(self, point: np.ndarray, what: str) -> None:
        p = np.asarray(point, dtype=float).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise SafetyError(f"refused {what}: not a finite 3-D point ({point!r})")
        axes = "xyz"
        for i in range(3):
            if not self.lower[i] - 1e-9 <= p[i] <= self.upper[i] + 1e-9:
                raise SafetyError(f"refused {what}: tool point {_fmt(p)} is outside the workspace box "
                                  f"({axes[i]} must be in [{self.lower[i]:.3f}, {self.upper[i]:.3f}])")

    def check_pose(self, base_T_tool: np.ndarray, what: str) -> None:
        T = np.asarray(base_T_tool, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise SafetyError(f"refused {what}: not a finite 4x4 pose")
        self.check_point(T[:3, 3], what)
        tilt = math.degrees(math.acos(float(np.clip(-T[2, 2], -1.0, 1.0))))  # tool z vs straight down
        if tilt > self.safety.max_tilt_deg:
            raise SafetyError(f"refused {what}: the tool axis is {tilt:.1f} deg from straight down "
                              f"(safety.max_tilt_deg={self.safety.max_tilt_deg})")

    def plan_press_drag(self, start: np.ndarray, direction: np.ndarray, distance: float,
                        press: PressConfig, z_stiffness: float) -> PressDragPlan:
        """Waypoints of a press-and-drag from the measured surface point `start` along the
        horizontal unit `direction`, or SafetyError."""
        start = np.asarray(start, dtype=float).reshape(-1)
        direction = np.asarray(direction, dtype=float).reshape(-1)
        if start.shape != (3,) or not np.all(np.isfinite(start)):
            raise SafetyError(f"refused press_drag: the start is not a finite 3-D point ({start.tolist()})")
        if direction.shape != (3,) or not np.all(np.isfinite(direction)):
            raise SafetyError(f"refused press_drag: the direction is not a finite 3-vector ({direction.tolist()})")
        if abs(direction[2]) > 1e-6 or abs(np.linalg.norm(direction) - 1.0) > 1e-6:
            raise SafetyError(f"refused press_drag: the direction {_fmt(direction)} is not a horizontal unit vector")
        if not (math.isfinite(distance) and 0 < distance <= self.safety.max_drag_distance):
            raise SafetyError(f"refused press_drag: drag distance {distance:.3f} m is outside "
                              f"(0, {self.safety.max_drag_distance}] (safety.max_drag_distance)")
        # The normal force is k_z * depth once the ball sits on the surface: bound it.
        depth = min(press.press_depth, press.press_force / z_stiffness)
        if depth > self.safety.max_press_depth:
            raise SafetyError(f"refused press_drag: press depth {depth:.4f} m exceeds safety.max_press_depth")
        surface = float(start[2])
        centre_touch = surface + BALL_RADIUS
        xy0, xy1 = start[:2], start[:2] + distance * direction[:2]
        plan = PressDragPlan(
            approach=np.r_[xy0, centre_touch + press.approach_height],
            touch=np.r_[xy0, centre_touch],
            press=np.r_[xy0, centre_touch - depth],
            drag_end=np.r_[xy1, centre_touch - depth],
            lift=np.r_[xy1, centre_touch + press.lift_height],
            press_depth=depth,
            surface_z=surface,
        )
        for name in ("approach", "touch", "press", "drag_end", "lift"):
            self.check_point(getattr(plan, name), f"press_drag ({name})")
        return plan
