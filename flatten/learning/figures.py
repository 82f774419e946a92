"""The training's pictures: the curve, and what the net chose on validation frames."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from flatten.learning.data import Samples
from flatten.learning.model import cell_centre

DEMO_RGB = (40, 220, 40)
NET_RGB = (255, 40, 40)


AXIS_LABELS = {"bc": "cross-entropy", "value": "Huber loss of 10 x the change of R"}
FIGURE_LABELS = {"val_press_error_px": "press error (px)", "val_direction_error_deg": "drag direction error (deg)",
                 "val_value_corr": "correlation, predicted and measured change of R"}


def plot_curve(rows: Sequence[dict[str, float]], path: Path, objective: str = "bc") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.6))
    steps = [r["step"] for r in rows]
    ax1.plot(steps, [r["train_loss"] for r in rows], label="train")
    if any(r.get("val_loss") is not None for r in rows):
        ax1.plot(steps, [r.get("val_loss") for r in rows], label="validation")
    ax1.set_xlabel("step")
    ax1.set_ylabel(AXIS_LABELS[objective])
    ax1.legend()
    ax1.grid(alpha=0.3)
    shown = [k for k in FIGURE_LABELS if any(r.get(k) is not None for r in rows)]
    for key in shown:
        ax2.plot(steps, [r.get(key) for r in rows], label=FIGURE_LABELS[key])
    if shown:
        ax2.set_xlabel("step")
        ax2.legend()
        ax2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _arrow(img: np.ndarray, xy: np.ndarray, d: np.ndarray, colour: tuple[int, int, int], scale: float) -> None:
    p = (xy + 1) / 2 * img.shape[1]
    tip = p + scale * np.asarray(d)
    cv2.circle(img, (int(p[0]), int(p[1])), 5, colour, 2, cv2.LINE_AA)
    cv2.arrowedLine(img, (int(p[0]), int(p[1])), (int(tip[0]), int(tip[1])), colour, 2, cv2.LINE_AA, tipLength=0.3)


def validation_strip(samples: Samples, rows: np.ndarray, choices: Sequence[tuple[int, int, int]], score_maps: np.ndarray,
                     directions: int, path: Path, tile: int = 200, count: int = 8) -> None:
    """Up to `count` validation frames: the net's score map (its best direction per cell, lowest
    to highest), the frame's own press and drag (green) and the net's (red)."""
    size = samples.size
    tiles = []
    for j in np.linspace(0, len(rows) - 1, min(count, len(rows))).round().astype(int):
        i = rows[j]
        img = cv2.resize(samples.images[i], (tile, tile), interpolation=cv2.INTER_LINEAR)
        level = score_maps[j] - score_maps[j].min()
        level = level / (level.max() + 1e-12)
        heat = cv2.applyColorMap((cv2.resize(level, (tile, tile)) * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)[..., ::-1]
        img = (0.55 * img + 0.45 * heat).astype(np.uint8)
        _arrow(img, samples.points[i], samples.directions[i], DEMO_RGB, tile / 6)
        k, r, c = choices[j]
        theta = 2 * np.pi * k / directions
        _arrow(img, cell_centre(r, c, size), np.array([np.cos(theta), np.sin(theta)]), NET_RGB, tile / 6)
        tiles.append(img)
    if tiles:
        cv2.imwrite(str(path), np.hstack(tiles)[..., ::-1])
