"""The wrinkle map: the cloth's centre of mass and each block's wrinkle magnitude and direction
from the Gabor bank (the paper's perception, after the segmentation).

Image coordinates everywhere: u right, v down, origin at the top-left pixel's centre.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from flatten.images import check_mask, check_rgb
from flatten.perception.gabor import (
    BlockGrid,
    FastGaborBank,
    GaborParams,
    bounding_box,
    fast_bank,
    reference_block_responses,
)
from flatten.perception.segmentation import SegmentParams, coverage_of, segment_cloth

# (flatten.perception re-exports these with the segmentation's and the filter bank's names)
__all__ = ["NoClothError", "WrinkleDetector", "WrinkleMap", "away_from_outline", "center_of_mass", "prepare_gray",
           "require_cloth", "wrinkle_map"]

# Below this share of the image the mask is taken as "no cloth in view".
MIN_CLOTH_COVERAGE = 0.005


class NoClothError(ValueError):
    """The cloth mask is empty or nearly so."""


def require_cloth(mask: np.ndarray, min_coverage: float = MIN_CLOTH_COVERAGE) -> float:
    """Return the mask's coverage, or raise NoClothError when it is below `min_coverage`."""
    cov = coverage_of(mask)
    if cov < min_coverage:
        raise NoClothError(
            f"no cloth found: the mask covers {cov:.2%} of the image (need >= {min_coverage:.2%}); "
            "check the segmentation's HSV bounds or auto threshold and that the camera sees the cloth"
        )
    return cov


def center_of_mass(mask: np.ndarray) -> tuple[float, float]:
    """Cloth centre of mass (u, v) in pixels; the mask must not be empty."""
    # The moments from the row and column counts (exact integers, as cv2.moments's, in a
    # tenth of its time at 720x720).
    pixels = mask.view(np.uint8)
    per_col = cv2.reduce(pixels, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel()
    per_row = cv2.reduce(pixels, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel()
    m00 = float(per_col.sum(dtype=np.int64))
    if m00 == 0:
        raise NoClothError("no cloth found: the mask is empty, so it has no centre of mass")
    m10 = float(per_col @ np.arange(len(per_col), dtype=np.float64))
    m01 = float(per_row @ np.arange(len(per_row), dtype=np.float64))
    return m10 / m00, m01 / m00


@dataclass(frozen=True)
class WrinkleMap:
    """Per-block wrinkle magnitude and stretching direction (arrays of shape (rows, cols)).

    magnitude: max over orientations of the block's summed Gabor energy.
    direction: stretching direction, perpendicular to the wrinkle lines, radians in
        [0, pi) (an axis: its sign is chosen by the policy).
    responses: (rows, cols, N) the summed energy for each orientation.
    block_centers: (rows, cols, 2) pixel (u, v) of each block's centre.
    on_cloth: which blocks have at least `min_block_cloth` of their pixels on the cloth.
    com: the cloth's centre of mass (u, v); mask: the cloth mask used.
    """

    magnitude: np.ndarray
    direction: np.ndarray
    responses: np.ndarray
    block_centers: np.ndarray
    on_cloth: np.ndarray
    com: tuple[float, float]
    mask: np.ndarray = field(repr=False)
    grid: BlockGrid = field(repr=False)
    thetas: np.ndarray = field(repr=False)

    @property
    def coverage(self) -> float:
        return coverage_of(self.mask)

    def most_wrinkled(self) -> tuple[int, int]:
        """(row, col) of the on-cloth block with the largest magnitude."""
        masked = np.where(self.on_cloth, self.magnitude, -np.inf)
        if not np.isfinite(masked).any():
            raise NoClothError(
                "no cloth found: no block is on the cloth; lower GaborParams.min_block_cloth "
                "or GaborParams.block_size"
            )
        row, col = np.unravel_index(np.argmax(masked), masked.shape)
        return int(row), int(col)

    def ranked_blocks(self) -> list[tuple[int, int]]:
        """The on-cloth blocks, most wrinkled first (the first is `most_wrinkled()`)."""
        self.most_wrinkled()  # (no block on the cloth: NoClothError)
        rows, cols = np.nonzero(self.on_cloth)
        order = np.argsort(-self.magnitude[rows, cols], kind="stable")
        return [(int(rows[i]), int(cols[i])) for i in order]


def away_from_outline(mask: np.ndarray, margin_px: int) -> np.ndarray:
    """The cloth pixels more than `margin_px` from the table and from the image's edge
    (beyond which the cloth may go on, unseen)."""
    padded = np.pad(mask.view(np.uint8), 1)  # the image's edge counts as outline
    distance = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_5)[1:-1, 1:-1]
    return distance > margin_px


def refine_direction(responses: np.ndarray, thetas: np.ndarray) -> np.ndarray:
    """Orientation between the discrete ones: a Gaussian through the peak and its two
    neighbours (a parabola in log response), on the pi-periodic circle of orientations.

    The Gabor bank's orientation tuning is close to Gaussian in angle, so this is
    near exact for a single wrinkle orientation; the shift is clipped to half a step.
    """
    n = responses.shape[-1]
    step = np.pi / n
    peak = np.argmax(responses, axis=-1)
    tiny = 1e-12 * (responses.max() + 1e-30)

    def log_at(offset: int) -> np.ndarray:
        picked = np.take_along_axis(responses, ((peak + offset) % n)[..., None], -1)[..., 0]
        return np.log(np.maximum(picked, tiny))

    lm, l0, lp = log_at(-1), log_at(0), log_at(1)
    curvature = lm - 2 * l0 + lp
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where(curvature < 0, 0.5 * (lm - lp) / curvature, 0.0)
    shift = np.clip(np.nan_to_num(shift), -0.5, 0.5)
    return np.mod(thetas[peak] + shift * step, np.pi)


def prepare_gray(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Luminance in [0, 1] minus the cloth's mean, with the table set to that mean so the
    table and the cloth's outline contribute as little as possible."""
    return _prepare_gray(rgb, mask, bounding_box(mask))


def _prepare_gray(rgb: np.ndarray, mask: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """`prepare_gray`, computed over the mask's bounding box `box` (x, y, w, h) only."""
    centred = np.zeros(mask.shape, np.float32)
    x, y, bw, bh = box
    if bw == 0 or bh == 0:
        return centred
    gray = cv2.cvtColor(rgb[y : y + bh, x : x + bw], cv2.COLOR_RGB2GRAY)
    cloth = mask[y : y + bh, x : x + bw].view(np.uint8)
    mean = cv2.mean(gray, cloth)[0]
    inside = centred[y : y + bh, x : x + bw]  # a view: cv2 writes into it
    # the table stays 0; cv2's stubs want an array for src2, where cv2 takes the scalar too
    cv2.subtract(gray, mean, dst=inside, mask=cloth, dtype=cv2.CV_32F)  # type: ignore[call-overload]
    inside *= np.float32(1 / 255)
    return centred


class WrinkleDetector:
    """Holds the filter bank for the image shapes it has seen (from `fast_bank`'s cache, so a
    fresh detector costs what a reused one does once the shape has been met)."""

    def __init__(
        self, params: GaborParams | None = None, segment: SegmentParams | None = None
    ) -> None:
        self.params = params or GaborParams()
        self.segment = segment or SegmentParams()
        self._banks: dict[tuple[int, int], tuple[BlockGrid, FastGaborBank]] = {}

    def _bank(self, shape: tuple[int, int]) -> tuple[BlockGrid, FastGaborBank]:
        if shape not in self._banks:
            self._banks[shape] = fast_bank(self.params, shape)
        return self._banks[shape]

    def __call__(
        self, rgb: np.ndarray, mask: np.ndarray | None = None, reference: bool = False
    ) -> WrinkleMap:
        """Wrinkle map of an RGB uint8 image; `mask` (bool, H x W) skips the segmentation.
        `reference=True` uses the slow per-block implementation."""
        check_rgb(rgb)
        shape = rgb.shape[:2]
        mask = segment_cloth(rgb, self.segment) if mask is None else check_mask(mask, shape)
        require_cloth(mask)
        grid, bank = self._bank(shape)
        box = bounding_box(mask)
        gray = _prepare_gray(rgb, mask, box)
        summed = away_from_outline(mask, self.params.outline_margin_px) if self.params.exclude_outline else mask
        if reference:
            responses = reference_block_responses(gray, summed, self.params, grid)
        else:
            responses = bank.block_responses(gray, summed, cloth_box=box)
        cloth_share = grid.sums(mask) / np.outer(np.diff(grid.v_edges), np.diff(grid.u_edges))
        return WrinkleMap(
            magnitude=responses.max(axis=-1),
            direction=refine_direction(responses, self.params.thetas),
            responses=responses,
            block_centers=grid.centers(),
            on_cloth=cloth_share >= self.params.min_block_cloth,
            com=center_of_mass(mask),
            mask=mask,
            grid=grid,
            thetas=self.params.thetas,
        )


def wrinkle_map(
    rgb: np.ndarray,
    params: GaborParams | None = None,
    mask: np.ndarray | None = None,
    segment: SegmentParams | None = None,
) -> WrinkleMap:
    """One-off wrinkle map. The filter bank is cached per parameters and image size
    (`fast_bank`), so calling this on every frame costs what a kept `WrinkleDetector` does."""
    return WrinkleDetector(params, segment)(rgb, mask)
