"""Eye-in-hand calibration: a chessboard seen from many arm poses gives tool_T_cam.

Corners by `cv2.findChessboardCornersSB`, the board's pose in each view by `cv2.solvePnP`
with the camera's intrinsics, then `cv2.calibrateHandEye` solves A X = X B for X =
tool_T_cam. A calibration that cannot be trusted (too few views, a board not found,
motion without rotation about two different axes, large residuals) raises
CalibrationError with a one-line reason and writes nothing.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from flatten.geometry import invert, pose, rotation_angle
from flatten.hal import Frame, Intrinsics

HAND_EYE_METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}


class CalibrationError(ValueError):
    """The calibration was refused; the message says why and what to do."""


@dataclass(frozen=True)
class Chessboard:
    """inner_cols x inner_rows inner corners, squares of `square_m`. Board frame: origin
    at the first inner corner, x along a row of corners, y down the columns, z into the
    board (so z points down when it lies face up on the table)."""

    inner_cols: int = 8
    inner_rows: int = 5
    square_m: float = 0.025
    margin_m: float = 0.015  # white border around the squares

    def __post_init__(self) -> None:
        if self.inner_cols < 3 or self.inner_rows < 3 or self.inner_cols == self.inner_rows:
            raise ValueError("chessboard needs >= 3 x 3 inner corners and different counts per side "
                             f"(so its orientation is unambiguous), got {self.inner_cols} x {self.inner_rows}")
        if not self.square_m > 0:
            raise ValueError(f"chessboard.square_m must be positive, got {self.square_m}")

    @classmethod
    def from_yaml(cls, path: Path) -> Chessboard:
        data = yaml.safe_load(Path(path).read_text())
        return cls(**data)

    @property
    def pattern(self) -> tuple[int, int]:
        return self.inner_cols, self.inner_rows

    def object_points(self) -> np.ndarray:
        """(n, 3) inner corners in the board frame, row by row as OpenCV returns them."""
        xs, ys = np.meshgrid(np.arange(self.inner_cols), np.arange(self.inner_rows))
        return np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1) * self.square_m

    def dark_squares(self) -> list[tuple[float, float]]:
        """Centres (x, y) in the board frame of the black squares."""
        centres = []
        for i in range(-1, self.inner_cols):
            for j in range(-1, self.inner_rows):
                if (i + j) % 2 == 0:
                    centres.append(((i + 0.5) * self.square_m, (j + 0.5) * self.square_m))
        return centres

    def extent(self) -> tuple[float, float, float, float]:
        """x0, y0, x1, y1 of the white plate in the board frame."""
        s, m = self.square_m, self.margin_m
        return -s - m, -s - m, self.inner_cols * s + m, self.inner_rows * s + m

    def center(self) -> np.ndarray:
        x0, y0, x1, y1 = self.extent()
        return np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])


@dataclass(frozen=True)
class CalibrationParams:
    n_views: int = 14
    min_views: int = 10  # views with the board found; fewer is refused
    method: str = "park"
    distance_m: tuple[float, float] = (0.33, 0.45)  # camera to board centre
    tilt_deg: tuple[float, float] = (10.0, 28.0)  # optical axis away from straight down
    roll_deg: float = 25.0  # +- rotation about the optical axis
    max_reprojection_px: float = 1.0  # mean reprojection error allowed per view
    min_rotation_spread_deg: float = 10.0  # motions must rotate about two axes at least this much

    def __post_init__(self) -> None:
        if self.method not in HAND_EYE_METHODS:
            raise ValueError(f"calibration.method must be one of {', '.join(HAND_EYE_METHODS)}, got {self.method!r}")
        if self.min_views < 3:
            raise ValueError(f"calibration.min_views must be >= 3, got {self.min_views}")
        if self.n_views < self.min_views:
            raise ValueError(f"calibration.n_views ({self.n_views}) must be >= min_views ({self.min_views})")


@dataclass
class BoardView:
    base_T_tool: np.ndarray
    cam_T_board: np.ndarray
    reprojection_px: float


@dataclass
class HandEyeResult:
    tool_T_cam: np.ndarray
    method: str
    views: list[BoardView]
    board_spread_mm: float  # how far apart the board's base-frame poses land, max over views
    error_vs_truth: dict[str, float] | None = None

    @property
    def mean_reprojection_px(self) -> float:
        return float(np.mean([v.reprojection_px for v in self.views]))

    def as_yaml_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {
            "tool_T_cam": [[float(x) for x in row] for row in self.tool_T_cam],
            "method": self.method,
            "n_views": len(self.views),
            "reprojection_px": {
                "mean": round(self.mean_reprojection_px, 4),
                "max": round(max(v.reprojection_px for v in self.views), 4),
                "per_view": [round(v.reprojection_px, 4) for v in self.views],
            },
            "board_in_base_spread_mm": round(self.board_spread_mm, 4),
        }
        if self.error_vs_truth is not None:
            data["error_vs_truth"] = {k: round(v, 4) for k, v in self.error_vs_truth.items()}
        return data


def look_at(eye: np.ndarray, target: np.ndarray, roll: float = 0.0, up_hint=(1.0, 0.0, 0.0)) -> np.ndarray:
    """base_T_cam (OpenCV: z forward) at `eye` looking at `target`, image up near `up_hint`."""
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    up = np.asarray(up_hint, float)
    y = -(up - (up @ z) * z)
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    r = np.column_stack([x, y, z])
    c, s = math.cos(roll), math.sin(roll)
    return pose(r @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), eye)


def plan_views(
    target: np.ndarray,
    nominal_tool_T_cam: np.ndarray,
    params: CalibrationParams,
    rng: np.random.Generator,
    reachable: Callable[[np.ndarray], bool],
    max_tries: int = 400,
) -> list[np.ndarray]:
    """`n_views` tool poses whose camera looks at `target` from spread distances, tilts
    and azimuths (azimuths evenly spaced, the rest drawn), each checked for reachability.
    Uses the nominal mounting only to aim; the measured one comes out of the solve."""
    views: list[np.ndarray] = []
    cam_T_tool = invert(nominal_tool_T_cam)
    tries = 0
    while len(views) < params.n_views and tries < max_tries:
        k = len(views)
        azimuth = 2 * math.pi * (k + rng.uniform(-0.3, 0.3)) / params.n_views + tries * 0.37
        tilt = math.radians(rng.uniform(*params.tilt_deg))
        distance = rng.uniform(*params.distance_m)
        eye = np.asarray(target, float) + distance * np.array(
            [math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth), math.cos(tilt)]
        )
        roll = math.radians(rng.uniform(-params.roll_deg, params.roll_deg))
        base_T_tool = look_at(eye, target, roll) @ cam_T_tool
        tries += 1
        if reachable(base_T_tool):
            views.append(base_T_tool)
    if len(views) < params.min_views:
        raise CalibrationError(
            f"only {len(views)} of {params.n_views} calibration poses are reachable; "
            "lower calibration.distance_m or calibration.tilt_deg, or move the board closer to the robot"
        )
    return views


def detect_board(rgb: np.ndarray, board: Chessboard) -> np.ndarray | None:
    """(n, 2) inner corners in OpenCV's order, or None if the board is not found."""
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    found, corners = cv2.findChessboardCornersSB(gray, board.pattern, flags=cv2.CALIB_CB_ACCURACY)
    return corners.reshape(-1, 2).astype(np.float64) if found else None


def board_pose(corners: np.ndarray, board: Chessboard, intrinsics: Intrinsics) -> tuple[np.ndarray, float]:
    """cam_T_board and the mean reprojection error (px) of the corners."""
    obj = board.object_points()
    dist = np.asarray(intrinsics.coeffs if intrinsics.model != "none" else (), np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, corners, intrinsics.K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise CalibrationError("solvePnP failed on a detected board; check the intrinsics")
    projected, _ = cv2.projectPoints(obj, rvec, tvec, intrinsics.K, dist)
    error = float(np.linalg.norm(projected.reshape(-1, 2) - corners, axis=1).mean())
    return pose(cv2.Rodrigues(rvec)[0], tvec.ravel()), error


def check_motion(tool_poses: list[np.ndarray], min_spread_deg: float) -> None:
    """Refuse motions whose rotations span fewer than two axes: AX = XB is then singular
    (the translation along the common axis is unobservable)."""
    axes = []
    for a in tool_poses:
        for b in tool_poses:
            rel = a[:3, :3].T @ b[:3, :3]
            angle = rotation_angle(rel)
            if angle > math.radians(min_spread_deg):
                rvec = cv2.Rodrigues(rel)[0].ravel()
                axes.append(rvec / np.linalg.norm(rvec))
    if len(axes) < 2:
        raise CalibrationError(
            f"degenerate motion: the calibration poses rotate the tool by less than {min_spread_deg:g} deg "
            "relative to each other; spread the poses in tilt (calibration.tilt_deg)"
        )
    singular = np.linalg.svd(np.array(axes), compute_uv=False)
    if singular[1] < 0.1 * singular[0]:
        raise CalibrationError(
            "degenerate motion: every relative rotation of the tool is about nearly the same axis; "
            "vary the tilt direction of the calibration poses"
        )


def solve_hand_eye(views: list[BoardView], method: str) -> tuple[np.ndarray, float]:
    """tool_T_cam and the spread (mm) of the board's base-frame positions it implies."""
    r_g2b = [v.base_T_tool[:3, :3] for v in views]
    t_g2b = [v.base_T_tool[:3, 3] for v in views]
    r_t2c = [v.cam_T_board[:3, :3] for v in views]
    t_t2c = [v.cam_T_board[:3, 3] for v in views]
    r, t = cv2.calibrateHandEye(r_g2b, t_g2b, r_t2c, t_t2c, method=HAND_EYE_METHODS[method])
    tool_T_cam = pose(r, t.ravel())
    boards = np.array([(v.base_T_tool @ tool_T_cam @ v.cam_T_board)[:3, 3] for v in views])
    spread = float(np.linalg.norm(boards - boards.mean(axis=0), axis=1).max() * 1e3)
    return tool_T_cam, spread


def compare_to_truth(estimate: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    delta = invert(truth) @ estimate
    return {
        "translation_mm": float(np.linalg.norm(delta[:3, 3]) * 1e3),
        "rotation_deg": float(math.degrees(rotation_angle(delta[:3, :3]))),
    }


@dataclass
class Calibrator:
    """Drives an arm and a camera through the views and solves. `move_to(base_T_tool)`,
    `tool_pose()` and `capture()` are the workcell's."""

    board: Chessboard
    params: CalibrationParams = field(default_factory=CalibrationParams)

    def collect(self, poses: list[np.ndarray], move_to: Callable[[np.ndarray], object],
                tool_pose: Callable[[], np.ndarray], capture: Callable[[], Frame]) -> list[BoardView]:
        views, missed = [], 0
        for target in poses:
            move_to(target)
            frame = capture()
            corners = detect_board(frame.rgb, self.board)
            if corners is None:
                missed += 1
                continue
            cam_T_board, error = board_pose(corners, self.board, frame.intrinsics)
            # the arm's measured pose, not the commanded one: that is what a robot reports
            views.append(BoardView(base_T_tool=tool_pose(), cam_T_board=cam_T_board, reprojection_px=error))
        if len(views) < self.params.min_views:
            raise CalibrationError(
                f"the chessboard was found in only {len(views)} of {len(poses)} views (need "
                f"{self.params.min_views}); check that the board is in view, lit, and matches data/chessboard.yaml"
            )
        worst = max(v.reprojection_px for v in views)
        if worst > self.params.max_reprojection_px:
            raise CalibrationError(
                f"a view reprojects with {worst:.2f} px error (limit {self.params.max_reprojection_px}); "
                "check the intrinsics and the chessboard's square size"
            )
        return views

    def solve(self, views: list[BoardView], truth: np.ndarray | None = None) -> HandEyeResult:
        check_motion([v.base_T_tool for v in views], self.params.min_rotation_spread_deg)
        tool_T_cam, spread = solve_hand_eye(views, self.params.method)
        return HandEyeResult(
            tool_T_cam=tool_T_cam, method=self.params.method, views=views, board_spread_mm=spread,
            error_vs_truth=None if truth is None else compare_to_truth(tool_T_cam, truth),
        )


def write_hand_eye(path: Path, result: HandEyeResult) -> None:
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump(result.as_yaml_dict(), sort_keys=False))
    tmp.replace(path)


def load_hand_eye(path: Path) -> np.ndarray:
    """tool_T_cam from a hand_eye.yaml; one-line ValueError when it is not one."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"calibration file {str(path)!r} not found; run python -m flatten.calibrate first")
    try:
        data = yaml.safe_load(path.read_text())
        matrix = np.asarray(data["tool_T_cam"], dtype=float)
    except (yaml.YAMLError, KeyError, TypeError, ValueError):
        raise ValueError(f"{str(path)!r} is not a hand_eye.yaml (no 4x4 tool_T_cam in it)") from None
    if matrix.shape != (4, 4) or not np.allclose(matrix[3], [0, 0, 0, 1]):
        raise ValueError(f"{str(path)!r}: tool_T_cam must be a 4x4 homogeneous matrix")
    if not np.allclose(matrix[:3, :3] @ matrix[:3, :3].T, np.eye(3), atol=1e-5):
        raise ValueError(f"{str(path)!r}: tool_T_cam's rotation is not orthonormal")
    return matrix
