"""Random baseline: a uniformly drawn cloth pixel, dragged away from the centre of mass."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flatten.perception import center_of_mass
from flatten.perception.segmentation import SegmentParams
from flatten.policies.base import Action, Observation, PolicyBase, away_from, cloth_mask


@dataclass
class RandomPolicy(PolicyBase):
    segment: SegmentParams = field(default_factory=SegmentParams)
    name: str = "random"

    def act(self, obs: Observation, rng: np.random.Generator) -> Action:
        mask = cloth_mask(obs, self.segment)
        vs, us = np.nonzero(mask)
        k = int(rng.integers(len(us)))
        point = (float(us[k]), float(vs[k]))
        com = center_of_mass(mask)
        return Action(pixel=point, direction=away_from(com, point, rng), info={"com": com, "mask": mask})
