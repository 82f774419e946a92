"""The paper's perception, from a top-down RGB image: the cloth's mask (`segmentation`: the
paper's HSV thresholds, or a colour model learnt from the image border), the Gabor filter bank
(`gabor`) and the wrinkle map with the cloth's centre of mass (`wrinkles`).

Image coordinates everywhere: u right, v down, origin at the top-left pixel's centre.
"""

from flatten.perception.gabor import GaborParams
from flatten.perception.segmentation import SegmentParams, coverage_of, segment_cloth
from flatten.perception.wrinkles import (
    NoClothError,
    WrinkleDetector,
    WrinkleMap,
    away_from_outline,
    center_of_mass,
    prepare_gray,
    require_cloth,
    wrinkle_map,
)

__all__ = [
    "GaborParams",
    "NoClothError",
    "SegmentParams",
    "WrinkleDetector",
    "WrinkleMap",
    "away_from_outline",
    "center_of_mass",
    "coverage_of",
    "prepare_gray",
    "require_cloth",
    "segment_cloth",
    "wrinkle_map",
]
