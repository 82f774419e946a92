"""The operator's crumpling styles (procedure step 3 in simulation).

A style is a seeded plan of SoftGym-like pick-lift-drop moves: grab the cloth at a point,
lift it, carry it sideways, drop it, let it settle. Each backend executes the same plan
with its own means (Warp handles, Bullet anchors), so `operator=` means the same thing on
every simulator.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, fields

import numpy as np


@dataclass(frozen=True)
class CrumpleStyle:
    """picks: inclusive range of the number of moves.
    lift_m, carry_m: ranges of the lift height and the sideways carry distance.
    pick_radius: where the cloth is grabbed, as a share of its half-size from the centre
        (1 = up to the edges and corners, small = near the middle).
    carry_spread_deg: the carry heads for the cloth's middle, give or take this much
        (180 = any direction). A person wrinkling a cloth on a table folds it over itself
        rather than carrying it away, and a cloth carried off the table is no task.
    settle_s: simulated seconds to let the cloth come to rest after each drop.
    """

    name: str
    picks: tuple[int, int] = (1, 1)
    lift_m: tuple[float, float] = (0.05, 0.10)
    carry_m: tuple[float, float] = (0.03, 0.08)
    pick_radius: float = 1.0
    carry_spread_deg: float = 45.0
    settle_s: float = 0.6

    def __post_init__(self) -> None:
        if not 1 <= self.picks[0] <= self.picks[1]:
            raise ValueError(f"operator.picks must be 1 <= min <= max, got {self.picks}")
        for key in ("lift_m", "carry_m"):
            lo, hi = getattr(self, key)
            if not 0 <= lo <= hi:
                raise ValueError(f"operator.{key} must be 0 <= min <= max, got {(lo, hi)}")
        if not 0 < self.pick_radius <= 1:
            raise ValueError(f"operator.pick_radius must be in (0, 1], got {self.pick_radius}")
        if not 0 <= self.carry_spread_deg <= 180:
            raise ValueError(f"operator.carry_spread_deg must be in [0, 180], got {self.carry_spread_deg}")
        if self.settle_s < 0:
            raise ValueError(f"operator.settle_s must be >= 0, got {self.settle_s}")


@dataclass(frozen=True)
class CrumpleMotion:
    """How the simulated operator moves a grasped patch of cloth (step 3)."""

    grasp_radius_m: float = 0.012  # vertices within this radius of the grasp point are held
    lift_s: float = 0.5
    carry_s: float = 0.6
    lower_s: float = 0.4
    drop_height_m: float = 0.02  # released this high above the table
    dt: float | None = None  # s per step of the moved patch; None: the backend's (SAPIEN
    # 1/60 s; PyBullet's cloth always steps at backend.cloth.dt)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (value is None and f.name == "dt") and not value > 0:
                raise ValueError(f"backend.crumple.{f.name} must be positive, got {value}")


@dataclass(frozen=True)
class PickLiftDrop:
    """grasp: where to grab, in cloth coordinates (s, t) in [0, 1]^2 of the flat grid
    (s along its columns, t along its rows, which lie along the base x and y axes when
    flat); lift_m: how high; carry_xy: sideways move (m, base frame)."""

    grasp: tuple[float, float]
    lift_m: float
    carry_xy: tuple[float, float]


def plan_crumple(style: CrumpleStyle, rng: np.random.Generator) -> list[PickLiftDrop]:
    """The moves of one crumpling, drawn with `rng`."""
    moves = []
    for _ in range(int(rng.integers(style.picks[0], style.picks[1] + 1))):
        s, t = 0.5 + 0.5 * style.pick_radius * rng.uniform(-1, 1, size=2)
        inward = math.atan2(0.5 - t, 0.5 - s)
        angle = inward + math.radians(rng.uniform(-style.carry_spread_deg, style.carry_spread_deg))
        carry = rng.uniform(*style.carry_m)
        moves.append(
            PickLiftDrop(
                grasp=(float(s), float(t)),
                lift_m=float(rng.uniform(*style.lift_m)),
                carry_xy=(float(carry * math.cos(angle)), float(carry * math.sin(angle))),
            )
        )
    return moves


def grasped_vertices(positions: np.ndarray, grid_n: int, move: PickLiftDrop, radius_m: float) -> np.ndarray:
    """Indices of the cloth vertices a hand grabbing at `move.grasp` holds: those within
    `radius_m` (horizontally) of the grid vertex nearest the grasp, at least that one.
    `positions` are the (n*n, 3) vertices of an n x n grid, row by row."""
    s, t = move.grasp
    target = round(t * (grid_n - 1)) * grid_n + round(s * (grid_n - 1))
    near = np.linalg.norm(positions[:, :2] - positions[target, :2], axis=1) <= radius_m
    return np.flatnonzero(near) if near.any() else np.array([target])


def pick_lift_drop_path(start: np.ndarray, move: PickLiftDrop, drop_z: float, motion: CrumpleMotion,
                        dt: float) -> Iterator[tuple[np.ndarray, np.ndarray, bool]]:
    """The grasped point(s) along lift, carry, lower: yields, every `dt`, (where the hand
    holds them, their velocity, whether a leg ended here). `start` is (3,) or (k, 3);
    the lowered position has z = `drop_z`. Each leg is a smoothstep (no jerk at its ends)."""
    start = np.asarray(start, float)
    lift = np.array([0.0, 0.0, move.lift_m])
    carry = np.array([move.carry_xy[0], move.carry_xy[1], 0.0])
    lowered = start + carry
    lowered[..., 2] = drop_z
    path = [(start + lift, motion.lift_s), (start + lift + carry, motion.carry_s), (lowered, motion.lower_s)]
    position = start
    for goal, duration in path:
        steps = max(1, math.ceil(duration / dt))
        prev = position
        for k in range(1, steps + 1):
            a = k / steps
            here = position + a * a * (3 - 2 * a) * (goal - position)
            yield here, (here - prev) / dt, k == steps
            prev = here
        position = goal
