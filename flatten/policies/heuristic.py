"""Heuristic baseline: a corner of the cloth's outline (Shi-Tomasi on the mask), pressed a
little inside the cloth and dragged away from the centre of mass."""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from flatten.perception import center_of_mass
from flatten.perception.segmentation import SegmentParams
from flatten.policies.base import Action, Observation, PolicyBase, away_from, cloth_mask, nearest_cloth_pixel


@dataclass
class HeuristicPolicy(PolicyBase):
    """max_corners, quality, min_distance_px, window_px: cv2.goodFeaturesToTrack's settings
    (a window of ~15 px ignores the staircase of a rasterised straight edge).
    inset_px: how far towards the centre of mass the press goes from the corner, so the
    finger lands on the cloth rather than on its edge.
    Fallback when no corner is found (a round blob): the cloth pixel farthest from the
    centre of mass, `Action.info["fallback"] = "farthest_point"`.
    """

    max_corners: int = 12
    quality: float = 0.1
    min_distance_px: float = 30.0
    window_px: int = 15
    inset_px: float = 10.0
    segment: SegmentParams = field(default_factory=SegmentParams)
    name: str = "heuristic"

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        if self.max_corners < 1:
            raise ValueError(f"HeuristicPolicy.max_corners must be >= 1, got {self.max_corners}")
        if not 0.0 < self.quality < 1.0:
            raise ValueError(f"HeuristicPolicy.quality must be in (0, 1), got {self.quality}")
        if self.window_px < 3:
            raise ValueError(f"HeuristicPolicy.window_px must be >= 3, got {self.window_px}")
        if self.min_distance_px < 0 or self.inset_px < 0:
            raise ValueError("HeuristicPolicy.min_distance_px and inset_px must be >= 0")

    def corners(self, mask: np.ndarray) -> np.ndarray:
        """(k, 2) corner pixels (u, v) of the mask's outline."""
        found = cv2.goodFeaturesToTrack(
            mask.view(np.uint8) * np.uint8(255),
            maxCorners=self.max_corners,
            qualityLevel=self.quality,
            minDistance=self.min_distance_px,
            blockSize=self.window_px,
        )
        return np.zeros((0, 2)) if found is None else found.reshape(-1, 2).astype(float)

    def _press_point(self, mask: np.ndarray, com: tuple[float, float], corner: np.ndarray,
                     rng: np.random.Generator) -> tuple[tuple[float, float], tuple[float, float]]:
        """The press point a little inside `corner`, and the drag direction away from the CoM."""
        direction = away_from(com, tuple(corner), rng)
        inset = corner - self.inset_px * np.asarray(direction)
        return nearest_cloth_pixel(mask, (float(inset[0]), float(inset[1]))), direction

    def act(self, obs: Observation, rng: np.random.Generator) -> Action:
        mask = cloth_mask(obs, self.segment)
        com = center_of_mass(mask)
        corners = self.corners(mask)
        fallback = None
        if len(corners) == 0:
            vs, us = np.nonzero(mask)
            k = int(np.argmax((us - com[0]) ** 2 + (vs - com[1]) ** 2))
            corners, fallback = np.array([[us[k], vs[k]]], float), "farthest_point"
        if obs.refused:  # (on_unreachable: next) the corners not refused yet, while there are any
            fresh = [c for c in corners if self._press_point(mask, com, c, rng)[0] not in obs.refused]
            corners = np.array(fresh) if fresh else corners
        corner = corners[int(rng.integers(len(corners)))]
        point, direction = self._press_point(mask, com, corner, rng)
        return Action(
            pixel=point,
            direction=direction,
            info={"com": com, "mask": mask, "corners": corners, "fallback": fallback},
        )
