"""Synthetic top-down cloth images with wrinkles of known place and orientation.

Used by the tests and to make the example image of the README; the ground truth comes
with the picture.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np


@dataclass(frozen=True)
class Wrinkles:
    """Sinusoidal shading in a soft disc: crests run perpendicular to `direction`
    (radians, image coordinates), so `direction` is the stretching direction."""

    center: tuple[float, float]
    radius: float
    direction: float
    wavelength: float = 24.0
    amplitude: float = 0.25


@dataclass(frozen=True)
class SyntheticScene:
    size: tuple[int, int] = (720, 720)  # (height, width)
    polygon: tuple[tuple[float, float], ...] = ((150, 130), (590, 160), (560, 600), (170, 570))
    cloth_rgb: tuple[int, int, int] = (40, 90, 200)
    table_rgb: tuple[int, int, int] = (150, 140, 120)
    wrinkles: tuple[Wrinkles, ...] = field(default_factory=tuple)
    noise: float = 2.0  # standard deviation of pixel noise, in 8-bit levels


@dataclass(frozen=True)
class SyntheticImage:
    rgb: np.ndarray
    mask: np.ndarray


def render(scene: SyntheticScene, rng: np.random.Generator) -> SyntheticImage:
    h, w = scene.size
    mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(mask, [np.round(np.array(scene.polygon)).astype(np.int32)], 1)
    mask = mask.astype(bool)
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
    # Gentle lighting falloff so the cloth is not a flat colour.
    shade = 1.0 - 0.15 * ((uu - w / 2) ** 2 + (vv - h / 2) ** 2) / (w * w / 4 + h * h / 4)
    for wr in scene.wrinkles:
        r2 = (uu - wr.center[0]) ** 2 + (vv - wr.center[1]) ** 2
        window = np.exp(-0.5 * r2 / (0.5 * wr.radius) ** 2)
        phase = 2 * np.pi * (uu * np.cos(wr.direction) + vv * np.sin(wr.direction)) / wr.wavelength
        shade += wr.amplitude * window * np.sin(phase)
    cloth = np.clip(np.array(scene.cloth_rgb, np.float32) * shade[..., None], 0, 255)
    table = np.broadcast_to(np.array(scene.table_rgb, np.float32), (h, w, 3))
    rgb = np.where(mask[..., None], cloth, table)
    rgb = rgb + rng.normal(0.0, scene.noise, rgb.shape)
    return SyntheticImage(rgb=np.clip(np.round(rgb), 0, 255).astype(np.uint8), mask=mask)


def example_scene() -> SyntheticScene:
    """The README's example: a quadrilateral cloth with two wrinkled regions."""
    return SyntheticScene(
        wrinkles=(
            Wrinkles(center=(250, 250), radius=110, direction=np.deg2rad(30)),
            Wrinkles(center=(470, 450), radius=80, direction=np.deg2rad(110), amplitude=0.15),
        )
    )
