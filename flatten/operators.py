"""The operator's crumpling styles (procedure step 3 in simulation).

A style is a seeded plan of SoftGym-like pick-lift-drop moves: grab the cloth at a point,
lift it, carry it sideways, drop it, let it settle. Each backend executes the same plan
with its own means (Warp handles, Bullet anchors), so `operator=` means the same thing on
every simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
