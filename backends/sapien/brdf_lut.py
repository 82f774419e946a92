"""The split-sum BRDF lookup table of SAPIEN's renderer, computed here instead of on first render.

SAPIEN's renderer (svulkan2) fills this table on the first frame of every process with a
compute shader: 512 x 512 texels x 1024 samples. On lavapipe that shader runs on the CPU and
took 6-8 s of an idle core, a third of a short trial, paid again by every process that renders.
A camera given its own table (`RenderCameraComponent.set_texture("BRDFLUT", ...)`) skips it.

The table is the standard one of image-based lighting (Karis, "Real Shading in Unreal Engine 4",
SIGGRAPH 2013): for roughness r (texture u) and n.v (texture v), the scale A and bias B with
which the prefiltered environment's specular light is F0 * A + B: the GGX distribution
importance-sampled with a Hammersley set, Schlick's Fresnel, Smith-Schlick visibility with
k = (r / 2)^2. It only weighs light from an environment map, which the workcell does not set,
so frames are the same with either table (tests/backends/test_sapien_rigid.py checks it).
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["LUT_SIZE", "split_sum_brdf_lut"]

# The table is smooth in both arguments and sampled with linear filtering: 64 x 64 texels
# (4 M samples, 0.1-0.4 s of numpy once a process) instead of the renderer's 512 x 512.
LUT_SIZE = 64
SAMPLES = 1024


def _radical_inverse(i: np.ndarray) -> np.ndarray:
    """Van der Corput radical inverse in base 2 of uint32 `i` (bit reversal / 2^32)."""
    bits: np.ndarray = i.astype(np.uint32)
    bits = (bits << np.uint32(16)) | (bits >> np.uint32(16))
    for shift, low, high in ((1, 0x55555555, 0xAAAAAAAA), (2, 0x33333333, 0xCCCCCCCC),
                             (4, 0x0F0F0F0F, 0xF0F0F0F0), (8, 0x00FF00FF, 0xFF00FF00)):
        bits = ((bits & np.uint32(low)) << np.uint32(shift)) | ((bits & np.uint32(high)) >> np.uint32(shift))
    return bits.astype(np.float64) * 2.0**-32


@functools.lru_cache(maxsize=2)
def split_sum_brdf_lut(size: int = LUT_SIZE, samples: int = SAMPLES) -> np.ndarray:
    """(size, size, 2) float32, read-only: [row = n.v, column = roughness] -> (A, B), each
    argument at texel centres (k + 0.5) / size. Cached: a pure function of its arguments."""
    i = np.arange(samples)
    xi_x, xi_y = i / samples, _radical_inverse(i)
    roughness = (np.arange(size) + 0.5) / size
    a = roughness[:, None] ** 2  # (roughness, sample)
    phi = 2.0 * np.pi * xi_x
    cos_t = np.sqrt((1.0 - xi_y) / (1.0 + (a * a - 1.0) * xi_y))
    sin_t = np.sqrt(1.0 - cos_t * cos_t)  # the half vector's angle from n = z, (roughness, sample)
    k = ((roughness / 2.0) ** 2)[:, None]
    table = np.empty((size, size, 2))
    for row, cos_v in enumerate((np.arange(size) + 0.5) / size):  # one n.v at a time: (roughness, sample) arrays
        # v in the x-z plane (its azimuth about n = z does not matter by symmetry)
        v_dot_h = np.sqrt(1.0 - cos_v**2) * sin_t * np.cos(phi) + cos_v * cos_t
        n_dot_l = 2.0 * v_dot_h * cos_t - cos_v
        lit = n_dot_l > 0
        n_dot_l, v_dot_h = np.maximum(n_dot_l, 0.0), np.maximum(v_dot_h, 0.0)
        # G_vis = G (v.h) / ((n.h)(n.v)), G = (n.l)(n.v) / (mix(n.v, 1, k) mix(n.l, 1, k))
        g_vis = np.where(lit, n_dot_l / ((cos_v * (1.0 - k) + k) * (n_dot_l * (1.0 - k) + k)) * v_dot_h / cos_t, 0.0)
        fresnel = (1.0 - v_dot_h) ** 5
        table[row, :, 0] = ((1.0 - fresnel) * g_vis).mean(axis=-1)
        table[row, :, 1] = (fresnel * g_vis).mean(axis=-1)
    table = table.astype(np.float32)
    table.flags.writeable = False
    return table
