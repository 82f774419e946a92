"""The hardware abstraction layer: what a workcell (simulated or real) offers the procedure.

Units: metres, radians, seconds. Poses are 4x4 homogeneous matrices named `a_T_b`
(they map points in frame b to frame a). Camera frames follow OpenCV: z forward,
x right, y down; image u right, v down, origin at the top-left pixel's centre.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Literal, Self

import cv2
import numpy as np

from flatten.operators import CrumpleStyle
from flatten.timing import StageTimer

DistortionModel = Literal["none", "brown_conrady", "kannala_brandt4"]


class BackendError(RuntimeError):
    """The workcell cannot run here (a driver, a device or a connection is missing); the
    message is one line saying what to install or check."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics with an optional distortion model.

    `brown_conrady` takes OpenCV's coefficients (k1, k2, p1, p2, k3); `kannala_brandt4`
    OpenCV's fisheye model (k1, k2, k3, k4), RealSense's Kannala-Brandt4.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    model: DistortionModel = "none"
    coeffs: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"Intrinsics width/height must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"Intrinsics fx, fy must be positive, got {self.fx}, {self.fy}")
        if self.model not in ("none", "brown_conrady", "kannala_brandt4"):
            raise ValueError(f"Intrinsics.model must be 'none', 'brown_conrady' or 'kannala_brandt4', got {self.model!r}")
        if self.model == "brown_conrady" and len(self.coeffs) != 5:
            raise ValueError(f"brown_conrady needs 5 coefficients (k1, k2, p1, p2, k3), got {len(self.coeffs)}")
        if self.model == "kannala_brandt4" and len(self.coeffs) != 4:
            raise ValueError(f"kannala_brandt4 needs 4 coefficients (k1, k2, k3, k4), got {len(self.coeffs)}")

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def _dist(self) -> np.ndarray:
        return np.asarray(self.coeffs if self.model != "none" else (), dtype=np.float64)

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """(n, 3) points in the camera frame -> (n, 2) pixels (u, v)."""
        pts = np.atleast_2d(np.asarray(points_cam, dtype=np.float64))
        if self.model == "none":
            return np.stack([self.fx * pts[:, 0] / pts[:, 2] + self.cx, self.fy * pts[:, 1] / pts[:, 2] + self.cy], 1)
        if self.model == "kannala_brandt4":
            pixels, _ = cv2.fisheye.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K,
                                                  self._dist.reshape(4, 1))
            return pixels.reshape(-1, 2)
        pixels, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.K, self._dist)
        return pixels.reshape(-1, 2)

    def rays(self, pixels: np.ndarray) -> np.ndarray:
        """(n, 2) pixels -> (n, 3) camera-frame directions with z = 1 (undistorted)."""
        px = np.atleast_2d(np.asarray(pixels, dtype=np.float64))
        if self.model == "none":
            xy: np.ndarray = np.stack([(px[:, 0] - self.cx) / self.fx, (px[:, 1] - self.cy) / self.fy], 1)
        elif self.model == "kannala_brandt4":
            xy = cv2.fisheye.undistortPoints(px.reshape(-1, 1, 2), self.K, self._dist.reshape(4, 1)).reshape(-1, 2)
        else:
            xy = cv2.undistortPoints(px.reshape(-1, 1, 2), self.K, self._dist).reshape(-1, 2)
        return np.hstack([xy, np.ones((len(xy), 1))])

    def deproject(self, pixels: np.ndarray, depth: np.ndarray | float) -> np.ndarray:
        """(n, 2) pixels and their depth along z (metres) -> (n, 3) camera-frame points."""
        return self.rays(pixels) * np.reshape(np.asarray(depth, dtype=np.float64), (-1, 1))

    def as_dict(self) -> dict[str, Any]:
        return {
            "width": self.width, "height": self.height, "fx": self.fx, "fy": self.fy,
            "cx": self.cx, "cy": self.cy, "model": self.model, "coeffs": list(self.coeffs),
        }


@dataclass(frozen=True)
class Frame:
    """One capture: colour, depth along the optical axis in metres (NaN where unknown),
    the intrinsics, the camera pose in the robot base frame, and a timestamp (s)."""

    rgb: np.ndarray
    depth: np.ndarray | None
    intrinsics: Intrinsics
    base_T_cam: np.ndarray
    stamp: float


@dataclass(frozen=True)
class DragResult:
    """What a press-and-drag did, in the base frame: where the finger touched down and
    where it lifted, the largest normal force measured (N), and whether it completed."""

    start: np.ndarray
    end: np.ndarray
    max_normal_force: float
    completed: bool = True
    message: str = ""


@dataclass(frozen=True)
class JointState:
    """An arm's joints as a recording shows them: names, positions (rad) and a skeleton to
    draw (the base, each joint's origin and the tool, base frame, (k, 3))."""

    names: list[str]
    positions: np.ndarray
    skeleton: np.ndarray


class Camera(ABC):
    @abstractmethod
    def capture(self) -> Frame: ...

    @abstractmethod
    def image_size(self) -> tuple[int, int]:
        """(width, height) of the frames `capture` returns, known without capturing."""


class Arm(ABC):
    @abstractmethod
    def tool_pose(self) -> np.ndarray:
        """base_T_tool now."""

    @abstractmethod
    def move_to(self, base_T_tool: np.ndarray) -> float | None:
        """Move the tool to base_T_tool; returns the remaining position error (m) where the
        arm measures one (the simulated arms), else None."""

    @abstractmethod
    def press_drag(self, start: np.ndarray, direction: np.ndarray, distance: float) -> DragResult:
        """Press the fingertip down onto the table at `start` (base frame; only x, y are
        binding), drag `distance` metres along the horizontal unit `direction`, lift."""

    @abstractmethod
    def home(self) -> float | None:
        """Go to the observe pose (the camera looks down at the cloth); returns the remaining
        position error (m) where the arm measures one, else None."""

    def observe_over(self, xy: tuple[float, float] | None) -> str | None:
        """Move the observe pose (where `home()` goes) over the table point `xy` (base frame,
        m) at its height and orientation, or back to the configured one (None). Returns why it
        cannot (one line) and keeps the old one, else None. An arm that cannot move its
        observe pose keeps it."""
        return None if xy is None else f"{type(self).__name__} keeps its observe pose"

    def reachable(self, base_T_tool: np.ndarray) -> bool:
        """Whether `move_to(base_T_tool)` can succeed (inverse kinematics, limits)."""
        return True

    def press_refusal(self, start: np.ndarray, direction: np.ndarray, distance: float) -> str | None:
        """Why `press_drag(start, direction, distance)` must not be tried (one line), or None."""
        return None

    def joint_state(self) -> JointState | None:
        """The joints now, for the recordings; None for an arm that does not report them."""
        return None


class OperatorSteps(ABC):
    """The protocol's steps that are the operator's, not the robot's: a script on a simulated
    cell, prompts to the person at the real one. `style` is how they wrinkle (conf/operator/);
    the environment sets it for a task of another operator."""

    style: CrumpleStyle

    @abstractmethod
    def make_flat(self) -> None:
        """Procedure step 1: lay the cloth flat."""

    @abstractmethod
    def make_wrinkles(self, rng: np.random.Generator) -> int | None:
        """Procedure step 3: the operator wrinkles the cloth (its style is the workcell's
        operator configuration; every random choice comes from `rng`). Returns how many moves
        it made (None where nobody counts them: a person at the real cell)."""


class SimulatorTruth(ABC):
    """What only a simulator knows (or a rehearsal that draws its camera's frames), for the
    privileged methods (the oracle), the recordings and the checks; never what a method that
    decides from images reads."""

    @abstractmethod
    def ground_truth(self) -> dict[str, Any]:
        """Privileged state: e.g. the cloth mesh ("vertices", "faces"); {} where there is none."""

    def cloth_coverage(self) -> float | None:
        """The whole cloth's relative coverage (the mesh's area seen from above over its flat
        area), whatever the camera sees of it: it tells a cloth that slid out of view from one
        that wrinkled. None where no mesh is simulated."""
        return None

    def true_tool_T_cam(self) -> np.ndarray | None:
        """The camera's true mounting (what a hand-eye calibration is checked against)."""
        return None

    def deepest_sink_mm(self) -> float | None:
        """How deep (mm) the cloth went through the table since the last call, which a trial
        records per capture beside the health check (which fails a trial only past its
        engine's limit); None where no cloth is simulated."""
        return None


@dataclass
class Workcell(ABC):
    """The hardware: a camera, an arm, how the camera sits on the arm (`tool_T_cam`) and the
    table (`table_z`, the table top's height in the base frame: the fallback plane for
    pixels without depth). Beside it, `operator_steps` (the operator's part of the protocol)
    and, on a simulated cell only, `truth`."""

    camera: Camera
    arm: Arm
    tool_T_cam: np.ndarray
    table_z: float
    name: str = field(default="workcell")
    #: The stop_reason prefix when health() reports trouble or a BackendError ends the
    #: trial; a real cell names what happened ("hardware", "safety", "interrupted").
    trouble_kind: ClassVar[str] = "sim_unstable"

    @property
    @abstractmethod
    def operator_steps(self) -> OperatorSteps:
        """Steps 1 and 3 of the protocol on this cell."""

    @property
    def truth(self) -> SimulatorTruth | None:
        """The simulator's ground truth; None on a real cell."""
        return None

    def observe(self) -> Frame:
        """Go to the observe pose and capture. The frame's base_T_cam is the paper's chain,
        base_T_tool (the arm's report) @ tool_T_cam (the hand-eye calibration), so a wrong
        calibration shows in where the robot presses."""
        self.arm.home()
        frame = self.camera.capture()
        return replace(frame, base_T_cam=self.arm.tool_pose() @ self.tool_T_cam)

    def show_chessboard(self, board: Any) -> np.ndarray | None:
        """Prepare the calibration scene: clear the table and lay the chessboard on it.
        Returns base_T_board where the workcell knows it (simulation), else None (a person
        places the printed board)."""
        raise NotImplementedError(f"{self.name} has no calibration scene")

    def health(self) -> str | None:
        """None while the workcell is fine, else a one-line reason to stop the trial
        (a simulated cloth that blew up, a lost connection)."""
        return None

    def set_timer(self, timer: StageTimer) -> None:  # noqa: B027 (optional: a cell with no stages to time keeps it)
        """Hand `timer` (flatten/timing.py) to the parts that do the work (camera, arm,
        cloth), so that a bench can tell where a trial's time goes."""

    def close(self) -> None:  # noqa: B027 (optional: a workcell with nothing to release keeps it)
        """Release the simulator or the hardware."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
