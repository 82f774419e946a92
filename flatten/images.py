"""Input checks shared by everything that takes an image."""

from __future__ import annotations

import numpy as np


def check_rgb(rgb: np.ndarray) -> None:
    """Raise a ValueError naming the expected form unless `rgb` is an (H, W, 3) uint8 array."""
    if not isinstance(rgb, np.ndarray):
        raise ValueError(f"expected an RGB image as a numpy array, got {type(rgb).__name__}")
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an RGB image of shape (H, W, 3), got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise ValueError(f"expected an RGB image of dtype uint8, got {rgb.dtype}")
    if rgb.shape[0] < 8 or rgb.shape[1] < 8:
        raise ValueError(f"expected an RGB image of at least 8x8 pixels, got {rgb.shape[:2]}")


def check_mask(mask: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Return `mask` as bool after checking it is an (H, W) array matching the image."""
    if not isinstance(mask, np.ndarray) or mask.shape != shape:
        got = mask.shape if isinstance(mask, np.ndarray) else type(mask).__name__
        raise ValueError(f"expected a cloth mask of shape {shape} (the image's H, W), got {got}")
    return mask.astype(bool, copy=False)
