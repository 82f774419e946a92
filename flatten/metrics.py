"""Coverage, the stopping test, and the paper's easy/hard split of tasks."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

from flatten.perception.segmentation import coverage_of

Difficulty = Literal["easy", "hard"]
FLAT_THRESHOLD = 0.99


def coverage(mask: np.ndarray) -> float:
    """Cloth pixels / image pixels of a boolean (or 0/1) mask."""
    mask = np.asarray(mask)
    if mask.ndim != 2 or mask.size == 0:
        raise ValueError(f"coverage needs a 2-D mask, got shape {mask.shape}")
    return coverage_of(mask.astype(bool, copy=False))


def relative_coverage(current: float, full: float) -> float:
    """R = F / C: the coverage now over the coverage of the flat cloth."""
    if not full > 0:
        raise ValueError(
            f"relative_coverage needs the flat cloth's coverage C > 0, got {full}; "
            "capture the flat image with the cloth in view"
        )
    if current < 0:
        raise ValueError(f"relative_coverage needs a coverage F >= 0, got {current}")
    return current / full


def is_flat(relative: float, threshold: float = FLAT_THRESHOLD) -> bool:
    """The paper's stopping test: R > threshold (0.99 by default)."""
    return relative > threshold


def classify_difficulty(initial_coverages: Sequence[float]) -> list[Difficulty]:
    """k-means with k = 2 on the initial (relative) coverages, solved exactly.

    In one dimension the optimal 2-means split is a cut of the sorted values, so trying
    every cut gives the global optimum deterministically (no seeds, no local minima).
    The cluster with the higher mean coverage is "easy". Ties between equal values stay
    in one cluster; when all values are equal, every task is "easy".
    """
    x = np.asarray(initial_coverages, dtype=float)
    if x.ndim != 1 or len(x) == 0:
        raise ValueError("classify_difficulty needs a non-empty list of coverages")
    if not np.isfinite(x).all():
        raise ValueError("classify_difficulty got a coverage that is NaN or infinite")
    order = np.argsort(x, kind="stable")
    xs = x[order]
    best_cost, best_cut = np.inf, None
    for cut in range(1, len(xs)):
        if xs[cut] == xs[cut - 1]:
            continue  # equal values are never split
        lo, hi = xs[:cut], xs[cut:]
        cost = ((lo - lo.mean()) ** 2).sum() + ((hi - hi.mean()) ** 2).sum()
        if cost < best_cost - 1e-15:
            best_cost, best_cut = cost, cut
    labels: list[Difficulty] = ["easy"] * len(x)
    if best_cut is not None:
        for i in order[:best_cut]:
            labels[int(i)] = "hard"
    return labels
