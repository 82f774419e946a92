"""SE(3) helpers and the paper's pixel-to-robot chain, base_P = base_T_tool tool_T_cam cam_P."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from flatten.hal import Intrinsics


def pose(rotation: ArrayLike | None = None, translation: ArrayLike | None = None) -> np.ndarray:
    """4x4 pose from a 3x3 rotation and a 3-vector."""
    out = np.eye(4)
    if rotation is not None:
        out[:3, :3] = rotation
    if translation is not None:
        out[:3, 3] = np.asarray(translation, dtype=float).reshape(3)
    return out


def invert(a_T_b: np.ndarray) -> np.ndarray:
    """b_T_a."""
    r, t = a_T_b[:3, :3], a_T_b[:3, 3]
    return pose(r.T, -r.T @ t)


def transform(a_T_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """(n, 3) points in b -> (n, 3) in a."""
    pts = np.atleast_2d(points_b)
    return pts @ a_T_b[:3, :3].T + a_T_b[:3, 3]


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rotation_angle(r: np.ndarray) -> float:
    """Angle (radians) of a rotation matrix."""
    return float(np.arccos(np.clip((np.trace(r) - 1) / 2, -1.0, 1.0)))


def ray_plane(origin: np.ndarray, direction: np.ndarray, plane_z: float) -> np.ndarray | None:
    """Where the ray meets the horizontal plane z = plane_z (None if parallel or behind)."""
    dz = direction[2]
    if abs(dz) < 1e-12:
        return None
    t = (plane_z - origin[2]) / dz
    return None if t <= 0 else origin + t * direction


def pixel_to_base(
    pixel: tuple[float, float],
    intrinsics: Intrinsics,
    base_T_cam: np.ndarray,
    table_z: float,
    depth: float | None = None,
) -> np.ndarray:
    """The base-frame point seen at `pixel`: from its depth when known (finite, > 0),
    else where its ray meets the table plane. `base_T_cam` = base_T_tool @ tool_T_cam."""
    ray = intrinsics.rays(np.array([pixel]))[0]
    if depth is not None and np.isfinite(depth) and depth > 0:
        return transform(base_T_cam, ray * depth)[0]
    hit = ray_plane(base_T_cam[:3, 3], base_T_cam[:3, :3] @ ray, table_z)
    if hit is None:
        raise ValueError(f"pixel {pixel} looks away from the table plane z={table_z}; check the camera pose")
    return hit


def depth_at(depth: np.ndarray | None, pixel: tuple[float, float], window: int = 2) -> float | None:
    """Median of the valid depths in a small window around `pixel` (None if none)."""
    if depth is None:
        return None
    u, v = int(round(pixel[0])), int(round(pixel[1]))
    h, w = depth.shape
    patch = depth[max(0, v - window) : min(h, v + window + 1), max(0, u - window) : min(w, u + window + 1)]
    valid = patch[np.isfinite(patch) & (patch > 0)]
    return float(np.median(valid)) if valid.size else None


def direction_to_base(
    pixel: tuple[float, float],
    direction_px: tuple[float, float],
    intrinsics: Intrinsics,
    base_T_cam: np.ndarray,
    table_z: float,
    step_px: float = 20.0,
) -> np.ndarray:
    """The image direction at `pixel` as a horizontal unit vector on the table."""
    a = pixel_to_base(pixel, intrinsics, base_T_cam, table_z)
    tip = (pixel[0] + step_px * direction_px[0], pixel[1] + step_px * direction_px[1])
    b = pixel_to_base(tip, intrinsics, base_T_cam, table_z)
    d = (b - a)[:2]
    n = float(np.hypot(*d))
    if n < 1e-9:
        raise ValueError("the drag direction has no horizontal component on the table")
    return np.array([d[0] / n, d[1] / n, 0.0])
