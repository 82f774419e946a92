"""The paper's method: press next to the most wrinkled block, on its outer side, and drag
along that block's stretching direction."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flatten.perception import WrinkleDetector, WrinkleMap
from flatten.perception.gabor import GaborParams
from flatten.perception.segmentation import SegmentParams
from flatten.policies.base import Action, Observation, PolicyBase, nearest_cloth_pixel

NEIGHBOURS = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]


@dataclass
class ProposedPolicy(PolicyBase):
    """Fallbacks, in `Action.info["fallback"]`:
    - "at_com": the most wrinkled block sits on the centre of mass, so no side is outward;
      every neighbouring cloth block is a candidate.
    - "no_outward_neighbour": no neighbouring cloth block lies outward; the most wrinkled
      block itself is the operation point.
    - "perpendicular": the stretching direction is perpendicular to the way out; its sign
      is drawn with the rng.
    """

    gabor: GaborParams = field(default_factory=GaborParams)
    segment: SegmentParams = field(default_factory=SegmentParams)
    name: str = "proposed"

    def __post_init__(self) -> None:
        self._detector = WrinkleDetector(self.gabor, self.segment)

    def act(self, obs: Observation, rng: np.random.Generator) -> Action:
        wm = self._detector(obs.rgb, obs.mask)
        best, candidates, fallback = self._operation_blocks(wm, set(obs.refused))
        chosen = candidates[int(rng.integers(len(candidates)))]
        point = nearest_cloth_pixel(wm.mask, tuple(wm.block_centers[chosen]))
        theta = float(wm.direction[best])
        direction = np.array([np.cos(theta), np.sin(theta)])
        way_out = np.subtract(point, wm.com)
        if np.hypot(*way_out) < 1e-6:
            way_out = wm.block_centers[best] - np.asarray(wm.com)
        side = float(direction @ way_out)
        if abs(side) < 1e-9 * (np.hypot(*way_out) + 1.0):
            fallback = fallback or "perpendicular"
            side = 1.0 if rng.random() < 0.5 else -1.0
        direction = direction if side > 0 else -direction
        return Action(
            pixel=point,
            direction=(float(direction[0]), float(direction[1])),
            info={
                "wrinkle_map": wm,
                "most_wrinkled": best,
                "candidates": candidates,
                "chosen_block": chosen,
                "fallback": fallback,
            },
        )

    @staticmethod
    def _operation_blocks(wm: WrinkleMap, refused: set[tuple[float, float]]
                          ) -> tuple[tuple[int, int], list[tuple[int, int]], str | None]:
        """The most wrinkled block and its candidate operation blocks. With refused points,
        the candidates whose point was refused drop out, and a block left with none gives
        way to the next most wrinkled; when every block is used up, the first answer again
        (the procedure then stops the trial)."""
        first = None
        for block in wm.ranked_blocks() if refused else [wm.most_wrinkled()]:
            candidates, fallback = outward_neighbours(wm, block)
            if not candidates:
                candidates, fallback = [block], "no_outward_neighbour"
            first = first or (block, candidates, fallback)
            if refused:
                candidates = [c for c in candidates
                              if nearest_cloth_pixel(wm.mask, tuple(wm.block_centers[c])) not in refused]
            if candidates:
                return block, candidates, fallback
        assert first is not None
        return first


def outward_neighbours(
    wm: WrinkleMap, block: tuple[int, int]
) -> tuple[list[tuple[int, int]], str | None]:
    """Neighbouring cloth blocks b of `block` with angle(CoM -> block, block -> b) < 90 deg."""
    rows, cols = wm.magnitude.shape
    center = wm.block_centers[block]
    out_dir = center - np.asarray(wm.com)
    at_com = np.hypot(*out_dir) < 0.5 * np.min(np.diff(wm.grid.u_edges))
    found = []
    for dr, dc in NEIGHBOURS:
        r, c = block[0] + dr, block[1] + dc
        if not (0 <= r < rows and 0 <= c < cols) or not wm.on_cloth[r, c]:
            continue
        if at_com or float(out_dir @ (wm.block_centers[r, c] - center)) > 0:
            found.append((r, c))
    return found, ("at_com" if at_com else None)
