"""Cloth/background separation: HSV thresholding (the paper's) and an untuned `auto` mode.

`auto` learns the table's colour from a strip along the image border (the protocol puts the
cloth in the middle of the view) and calls every pixel far from that colour model cloth.
Colours are compared as (log brightness, chromaticity): a lamp's falloff multiplies
brightness and leaves chromaticity alone, so in log space it is a small additive shift,
while a black cloth on wood is still a large one. The table model is a smooth
(quadratic) field over the image in that space, fitted on the border, plus a Gaussian
residual with a full covariance; a pixel is cloth when its Mahalanobis distance from the
field is large. A textured table (wood grain), uneven light, and a dark, unsaturated
background, where hue is meaningless, are handled alike. On the photographs in
shared/real-cloth a single RGB colour learnt at the border took the lamp-lit middle of a
wooden floor for cloth (IoU 0.36-0.63); this model does not.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np

from flatten.images import check_rgb

SegmentMode = Literal["auto", "hsv"]


@dataclass(frozen=True)
class SegmentParams:
    """How to tell cloth from table.

    mode: "auto" (learn the table colour from the border) or "hsv" (fixed bounds).
    hsv_lower / hsv_upper: OpenCV HSV bounds (H in 0..180, S and V in 0..255), inclusive;
        a lower hue above the upper hue wraps around red.
    hsv_selects: whether the HSV bounds describe the "cloth" or the "table".
    border_fraction: width of the border strip that `auto` learns the table from.
    auto_threshold: Mahalanobis distance (in table standard deviations) beyond which a
        pixel is cloth.
    min_table_std: floor on the table model's standard deviation in each feature (units:
        255 x chromaticity, and 30 x log brightness, so about 8-bit levels), so a perfectly
        uniform rendered table does not turn sensor noise into cloth.
    illumination_field: let the table colour vary smoothly (quadratic) over the image,
        fitted on the border, for uneven lighting; False learns one colour.
    open_radius: radius of the morphological opening that removes specks (0 disables).
    min_component_fraction: connected cloth regions smaller than this share of the image
        are dropped.
    fill_holes: fill background regions enclosed by cloth.
    """

    mode: SegmentMode = "auto"
    hsv_lower: tuple[int, int, int] = (0, 60, 40)
    hsv_upper: tuple[int, int, int] = (180, 255, 255)
    hsv_selects: Literal["cloth", "table"] = "cloth"
    border_fraction: float = 0.04
    auto_threshold: float = 4.0
    min_table_std: float = 2.5
    illumination_field: bool = True
    open_radius: int = 2
    min_component_fraction: float = 0.002
    fill_holes: bool = True

    def __post_init__(self) -> None:
        if self.mode not in ("auto", "hsv"):
            raise ValueError(f"SegmentParams.mode must be 'auto' or 'hsv', got {self.mode!r}")
        if self.hsv_selects not in ("cloth", "table"):
            raise ValueError(
                f"SegmentParams.hsv_selects must be 'cloth' or 'table', got {self.hsv_selects!r}"
            )
        for name in ("hsv_lower", "hsv_upper"):
            bounds = getattr(self, name)
            if len(bounds) != 3 or not (0 <= bounds[0] <= 180) or not all(
                0 <= b <= 255 for b in bounds[1:]
            ):
                raise ValueError(
                    f"SegmentParams.{name} must be (H 0..180, S 0..255, V 0..255), got {bounds}"
                )
        if not 0.0 < self.border_fraction < 0.5:
            raise ValueError(
                f"SegmentParams.border_fraction must be in (0, 0.5), got {self.border_fraction}"
            )
        if self.auto_threshold <= 0:
            raise ValueError(
                f"SegmentParams.auto_threshold must be positive, got {self.auto_threshold}"
            )
        if self.min_table_std <= 0:
            raise ValueError(
                f"SegmentParams.min_table_std must be positive, got {self.min_table_std}"
            )
        if self.open_radius < 0:
            raise ValueError(f"SegmentParams.open_radius must be >= 0, got {self.open_radius}")
        if not 0.0 <= self.min_component_fraction < 1.0:
            raise ValueError(
                "SegmentParams.min_component_fraction must be in [0, 1), "
                f"got {self.min_component_fraction}"
            )


@dataclass(frozen=True)
class TableModel:
    """The table's colour as a smooth field over the image plus a Gaussian residual.

    coef: (6, 3) per-channel coefficients of 1, x, y, x^2, xy, y^2 (x, y in [-1, 1]);
        a quadratic follows a lamp's falloff or a lens's vignetting, which a single
        colour learnt at the border would call cloth in the bright middle.
    inv_cov: (3, 3) inverse covariance of the residual, in `colour_features` units.
    """

    coef: np.ndarray = field(repr=False)
    inv_cov: np.ndarray = field(repr=False)

    def colour_field(self, shape: tuple[int, int], step: int = 8) -> np.ndarray:
        """(H, W, 3) float32 table colour expected at each pixel (evaluated coarsely,
        it is smooth, then interpolated)."""
        h, w = shape
        vv, uu = np.mgrid[0:h:step, 0:w:step]
        coarse = _design(uu, vv, shape) @ self.coef
        coarse = coarse.reshape(uu.shape + (3,)).astype(np.float32)
        return cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR)


def segment_cloth(rgb: np.ndarray, params: SegmentParams | None = None) -> np.ndarray:
    """Return the boolean cloth mask of an RGB uint8 image (H, W, 3)."""
    params = params or SegmentParams()
    check_rgb(rgb)
    if params.mode == "hsv":
        raw = _hsv_mask(rgb, params)
    else:
        raw = _auto_mask(rgb, params)
    return _clean(raw, params)


def coverage_of(mask: np.ndarray) -> float:
    """Share of image pixels that are cloth."""
    return float(np.count_nonzero(mask)) / mask.size


def _hsv_mask(rgb: np.ndarray, params: SegmentParams) -> np.ndarray:
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    lo, hi = np.array(params.hsv_lower), np.array(params.hsv_upper)
    if lo[0] <= hi[0]:
        inside = cv2.inRange(hsv, lo, hi) > 0
    else:  # the hue range wraps around 180 (reds)
        inside = (cv2.inRange(hsv, lo, np.array([180, hi[1], hi[2]])) > 0) | (
            cv2.inRange(hsv, np.array([0, lo[1], lo[2]]), hi) > 0
        )
    return inside if params.hsv_selects == "cloth" else ~inside


def fit_table_model(features: np.ndarray, params: SegmentParams) -> TableModel:
    """Colour field and residual Gaussian of the border strip, robust to cloth that
    reaches the border: start from the median and MAD (right while most of the strip
    is table), then refit a few times on the pixels within 4 deviations."""
    h, w = features.shape[:2]
    vv, uu = _strip_pixels(h, w, max(1, int(round(params.border_fraction * min(h, w)))))
    colours = features[vv, uu].astype(np.float64)
    design = _design(uu, vv, (h, w))
    if not params.illumination_field:
        design = design[:, :1]
    floor = np.eye(3) * params.min_table_std**2
    coef = np.zeros((design.shape[1], 3))
    coef[0] = np.median(colours, axis=0)
    residual = colours - design @ coef
    inv_cov = np.linalg.inv(np.diag((1.4826 * np.median(np.abs(residual), axis=0)) ** 2) + floor)
    for _ in range(3):
        whitened = residual @ np.linalg.cholesky(inv_cov)
        keep = (whitened * whitened).sum(axis=1) <= 16.0
        coef, *_ = np.linalg.lstsq(design[keep], colours[keep], rcond=None)
        residual = colours - design @ coef
        inv_cov = np.linalg.inv(np.cov(residual[keep], rowvar=False) + floor)
    if not params.illumination_field:
        coef = np.vstack([coef, np.zeros((5, 3))])
    return TableModel(coef=coef, inv_cov=inv_cov)


def _strip_pixels(h: int, w: int, b: int, step: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of every `step`-th pixel of the border strip `b` pixels wide
    (plenty for 18 coefficients, and 16x cheaper than all of them)."""
    rows = np.arange(0, h, step)
    cols = np.arange(0, w, step)
    edge_rows = rows[(rows < b) | (rows >= h - b)]
    edge_cols = cols[(cols < b) | (cols >= w - b)]
    mid_rows = rows[(rows >= b) & (rows < h - b)]
    top_v, top_u = np.repeat(edge_rows, len(cols)), np.tile(cols, len(edge_rows))
    side_v, side_u = np.repeat(mid_rows, len(edge_cols)), np.tile(edge_cols, len(mid_rows))
    return np.concatenate([top_v, side_v]), np.concatenate([top_u, side_u])


def _design(uu: np.ndarray, vv: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    h, w = shape
    x = (2.0 * uu.ravel() / max(w - 1, 1)) - 1.0
    y = (2.0 * vv.ravel() / max(h - 1, 1)) - 1.0
    return np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=1)


def colour_features(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32: 30 log(R+G+B+30), 255 R/(R+G+B+30), 255 G/(R+G+B+30).
    The +30 keeps the chromaticity of near-black pixels from turning into noise."""
    x = rgb.astype(np.float32)
    total = cv2.transform(x, np.ones((1, 3), np.float32)) + np.float32(30.0)
    scale = np.float32(255.0) / total
    return cv2.merge([np.float32(30.0) * cv2.log(total), x[..., 0] * scale, x[..., 1] * scale])


def _auto_mask(rgb: np.ndarray, params: SegmentParams) -> np.ndarray:
    features = colour_features(rgb)
    model = fit_table_model(features, params)
    # Whiten with cv2.transform (one pass, float32): inv_cov = L L^T, d^2 = |L^T r|^2.
    chol_t = np.linalg.cholesky(model.inv_cov).T.astype(np.float32)
    residual = features - model.colour_field(rgb.shape[:2])
    whitened = cv2.transform(residual, chol_t)
    d2 = cv2.transform(cv2.multiply(whitened, whitened), np.ones((1, 3), np.float32))
    return d2 > params.auto_threshold**2


def _clean(raw: np.ndarray, params: SegmentParams) -> np.ndarray:
    """Opening for specks, then the outlines of the regions kept are redrawn filled,
    which drops small regions and fills holes in one pass (contours are far cheaper
    than connected-component labelling at 720x720)."""
    mask = raw.astype(np.uint8)
    if params.open_radius > 0:
        r = params.open_radius
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    contours, hierarchy = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    out = np.zeros_like(mask)
    if not contours:
        return out.astype(bool)
    min_area = params.min_component_fraction * mask.size
    parents = hierarchy[0][:, 3]
    outer = [c for c, parent in zip(contours, parents) if parent < 0 and _region_area(c) >= min_area]
    cv2.drawContours(out, outer, -1, 1, thickness=cv2.FILLED)
    if not params.fill_holes:
        holes = [c for c, parent in zip(contours, parents) if parent >= 0]
        cv2.drawContours(out, holes, -1, 0, thickness=cv2.FILLED)
        # A hole's outline pixels belong to the cloth around it.
        cv2.drawContours(out, holes, -1, 1, thickness=1)
    return out.astype(bool)


def _region_area(contour: np.ndarray) -> float:
    # contourArea measures the polygon through pixel centres; add the half-pixel rim.
    return cv2.contourArea(contour) + 0.5 * cv2.arcLength(contour, True) + 1.0
