"""The image-only policy network: a spatial action map over K drag directions.

For each direction theta_k the image (RGB and the cloth mask) is rotated so that the drag
points right, one small fully convolutional net (shared by all K) scores every cell for
"press here and drag right", and the scores are rotated back: rotating the image instead of
the kernels, as FlingBot and Cloth Funnels do, so the net need not learn each direction
anew. Output: logits (B, K, S, S) over press cell and direction; a softmax over all of them
is the policy. Needs PyTorch (the project's [learn] extra).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

ARCH = "rotated-fcn-v1"


@dataclass(frozen=True)
class NetConfig:
    size: int = 64  # the network's square input, in cells
    directions: int = 8  # K drag directions, theta_k = 2 pi k / K (image frame: u right, v down)
    width: int = 16  # channels of the first level (doubled at each of the 3 levels below)
    arch: str = ARCH

    def __post_init__(self) -> None:
        if self.size % 8 or self.size < 16:
            raise ValueError(f"size must be a multiple of 8 and >= 16, got {self.size}")
        if self.directions < 1 or self.width < 1:
            raise ValueError(f"directions and width must be positive, got {self.directions}, {self.width}")

    def as_dict(self) -> dict:
        return asdict(self)


def rotation_theta(angles: torch.Tensor) -> torch.Tensor:
    """affine_grid matrices (B, 2, 3) that rotate an image's content by `angles` (radians, in
    the image frame): the output at p' samples the input at R(-angle) p'."""
    c, s = torch.cos(angles), torch.sin(angles)
    zero = torch.zeros_like(c)
    return torch.stack([torch.stack([c, s, zero], -1), torch.stack([-s, c, zero], -1)], -2)


def rotate(images: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
    """Rotate each image's content about its centre by its angle (zeros come in at the corners)."""
    grid = F.affine_grid(rotation_theta(angles).to(images.dtype), list(images.shape), align_corners=False)
    return F.grid_sample(images, grid, mode="bilinear", padding_mode="zeros", align_corners=False)


def rotate_points(xy: torch.Tensor | np.ndarray, angles: torch.Tensor | np.ndarray):
    """Normalised points (or directions) rotated by `angles`, as `rotate` moves content."""
    lib = torch if isinstance(xy, torch.Tensor) else np
    c, s = lib.cos(angles), lib.sin(angles)
    return lib.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], -1)


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1), nn.ReLU(inplace=True),
                         nn.Conv2d(cout, cout, 3, padding=1), nn.ReLU(inplace=True))


class RotatedFCN(nn.Module):
    """A 3-level U-Net scoring cells for a drag to the right, applied to K rotated copies.
    Input channels: RGB and cloth share in [0, 1], plus the rotated frame's own (x, y)
    coordinates (where a cell lies along the drag, relative to the image centre)."""

    thetas: torch.Tensor  # buffers, registered in __init__
    coords: torch.Tensor

    def __init__(self, config: NetConfig) -> None:
        super().__init__()
        self.config = config
        w = config.width
        self.enc1, self.enc2, self.enc3 = _block(6, w), _block(w, 2 * w), _block(2 * w, 4 * w)
        self.bottom = nn.Sequential(nn.Conv2d(4 * w, 4 * w, 3, padding=2, dilation=2), nn.ReLU(inplace=True),
                                    nn.Conv2d(4 * w, 4 * w, 3, padding=2, dilation=2), nn.ReLU(inplace=True))
        self.dec3, self.dec2, self.dec1 = _block(8 * w, 2 * w), _block(4 * w, w), _block(2 * w, w)
        self.head = nn.Conv2d(w, 1, 1)
        k = config.directions
        self.register_buffer("thetas", torch.arange(k, dtype=torch.float32) * (2 * math.pi / k), persistent=False)
        s = config.size
        axis = (2 * torch.arange(s, dtype=torch.float32) + 1) / s - 1
        yy, xx = torch.meshgrid(axis, axis, indexing="ij")
        self.register_buffer("coords", torch.stack([xx, yy])[None], persistent=False)

    def init_weights(self, generator: torch.Generator) -> None:
        """He-uniform weights and zero biases, drawn from `generator` (not the global RNG)."""
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_uniform_(m.weight, nonlinearity="relu", generator=generator)
                if m.bias is not None:  # every Conv2d here has one
                    nn.init.zeros_(m.bias)

    def _unet(self, x: torch.Tensor) -> torch.Tensor:
        e1 = self.enc1(x)
        e2 = self.enc2(F.max_pool2d(e1, 2))
        e3 = self.enc3(F.max_pool2d(e2, 2))
        b = self.bottom(F.max_pool2d(e3, 2))
        d3 = self.dec3(torch.cat([F.interpolate(b, scale_factor=2.0, mode="nearest"), e3], 1))
        d2 = self.dec2(torch.cat([F.interpolate(d3, scale_factor=2.0, mode="nearest"), e2], 1))
        d1 = self.dec1(torch.cat([F.interpolate(d2, scale_factor=2.0, mode="nearest"), e1], 1))
        return self.head(d1)

    def forward(self, rgb: torch.Tensor, cloth: torch.Tensor) -> torch.Tensor:
        """rgb (B, 3, S, S) and cloth (B, 1, S, S), both in [0, 1] -> logits (B, K, S, S)."""
        b, k, s = rgb.shape[0], self.config.directions, self.config.size
        x = torch.cat([rgb - 0.5, cloth - 0.5], 1)
        x = x.repeat_interleave(k, 0)  # (B*K, 4, S, S): copy j of sample i is direction j
        thetas = self.thetas.repeat(b)
        # rotate content by -theta_k: a drag along theta_k points right in copy k
        x = rotate(x, -thetas)
        x = torch.cat([x, self.coords.expand(b * k, -1, -1, -1)], 1)
        scores = rotate(self._unet(x), thetas)
        return scores.view(b, k, s, s)


def to_tensors(images: np.ndarray, cloth: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """uint8 (B, S, S, 3) and (B, S, S) -> float tensors in [0, 1] (B, 3, S, S), (B, 1, S, S)."""
    rgb = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float() / 255.0
    share = torch.from_numpy(np.ascontiguousarray(cloth)).float()[:, None] / 255.0
    return rgb, share


def direction_bin(directions: np.ndarray, k: int) -> np.ndarray:
    """The nearest of the K directions to each unit (du, dv)."""
    angle = np.arctan2(directions[..., 1], directions[..., 0])
    return np.mod(np.round(angle / (2 * np.pi / k)), k).astype(np.int64)


def cell_of(points: np.ndarray, size: int) -> np.ndarray:
    """(row, col) of the cell holding each normalised (x, y), clipped into the grid."""
    col = np.clip(np.floor((points[..., 0] + 1) / 2 * size), 0, size - 1)
    row = np.clip(np.floor((points[..., 1] + 1) / 2 * size), 0, size - 1)
    return np.stack([row, col], -1).astype(np.int64)


def cell_centre(row: int | np.ndarray, col: int | np.ndarray, size: int) -> np.ndarray:
    return np.stack([(2 * np.asarray(col, float) + 1) / size - 1, (2 * np.asarray(row, float) + 1) / size - 1], -1)


def best_choices(logits: np.ndarray, allowed: np.ndarray, count: int = 1) -> list[tuple[int, int, int]]:
    """The `count` highest-scoring (k, row, col) among the cells `allowed` (S x S bool); all
    cells when none is allowed."""
    k, s, _ = logits.shape
    scores = np.where(allowed[None] if allowed.any() else True, logits, -np.inf).ravel()
    order = np.argsort(-scores, kind="stable")[:count]
    return [(int(i // (s * s)), int(i // s % s), int(i % s)) for i in order]
