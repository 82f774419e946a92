"""Training the spatial action map: targets, augmentation, steps, validation.

Two objectives (`TrainSettings.objective`):
- "bc", behaviour cloning: a softmax over every (direction, cell), trained towards the
  demonstrator's press and drag (blurred a little); the policy takes the likeliest;
- "value": each score is the change of R a drag from that cell in that direction brings
  (times VALUE_SCALE), regressed at the drag each sample made, whichever method made it;
  the policy takes the best predicted change. Unlike cloning, it learns from bad drags too.
  `reward` picks which change of R: the camera's ("camera", which also falls when the cloth
  slides out of the view) or the whole cloth's ("cloth", a simulator's mesh; flatten/export/).

Every random choice of step t (the batch, each sample's rotation and flip) comes from
`step_rng(seed, t)`, and the weights start from a `torch.Generator` seeded
with `seed`: a run is the same on any CPU run with the same thread count, and a resumed
run continues exactly as the uninterrupted one would have (the optimiser state is saved).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch.nn import functional as F

from flatten.learning.data import REWARDS, Samples
from flatten.learning.model import (
    RotatedFCN,
    best_choices,
    cell_centre,
    cell_of,
    direction_bin,
    rotate,
    rotate_points,
    to_tensors,
)

CLOTH_CELL = 128  # a cell is cloth when at least half of it is (cloth share 0..255)
OBJECTIVES = ("bc", "value")
# value scores are 10 x the change of R: a drag's change is mostly within +-0.1 (the scores
# then within +-1, where the Huber loss is quadratic)
VALUE_SCALE = 10.0


def step_rng(seed: int, step: int) -> np.random.Generator:
    """The generator of training step `step`: a function of (seed, step) alone, so a resumed
    run draws what the uninterrupted one would have."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0, step)))


@dataclass(frozen=True)
class TrainSettings:
    steps: int = 1000
    batch: int = 8
    lr: float = 1e-3
    seed: int = 0
    val_fraction: float = 0.2
    eval_every: int = 50
    save_every: int = 100
    point_sigma: float = 1.0  # the target's spread around the demonstrated press, in cells
    angle_sigma: float = 0.5  # ... and across directions, in direction bins
    augment: bool = True  # rotations and flips, the action turned with the image
    objective: str = "bc"  # "bc" (clone the demonstrator) or "value" (regress each drag's change of R)
    reward: str = "camera"  # objective=value: the camera's change of R, or the whole cloth's ("cloth")

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if self.reward not in REWARDS:
            raise ValueError(f"reward must be one of {', '.join(REWARDS)}, got {self.reward!r}")
        for name in ("steps", "batch", "eval_every", "save_every"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction!r}")
        if not (self.lr > 0 and self.point_sigma > 0 and self.angle_sigma > 0):
            raise ValueError("lr, point_sigma and angle_sigma must be positive")


def split_episodes(samples: Samples, fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Row indices of training and validation samples, whole episodes held out (a trial's
    later states resemble its earlier ones, so frames of one episode must not straddle)."""
    episodes = np.unique(samples.episode)
    n_val = int(round(fraction * len(episodes))) if len(episodes) > 1 else 0
    n_val = min(max(n_val, 1 if fraction > 0 and len(episodes) > 1 else 0), len(episodes) - 1)
    held = set(np.random.default_rng(seed).permutation(episodes)[:n_val].tolist())
    val = np.array([i for i, e in enumerate(samples.episode) if e in held], np.int64)
    train = np.array([i for i, e in enumerate(samples.episode) if e not in held], np.int64)
    return train, val


def targets(points: np.ndarray, directions: np.ndarray, size: int, k: int, point_sigma: float,
            angle_sigma: float) -> np.ndarray:
    """(B, K, S, S) distributions: a Gaussian around each press point times one across the
    direction bins around each drag's angle (the demonstrator's choice, blurred a little)."""
    axis = (2 * np.arange(size) + 1) / size - 1
    cell = 2.0 / size
    gx = np.exp(-0.5 * ((axis[None, :] - points[:, :1]) / (point_sigma * cell)) ** 2)  # (B, S)
    gy = np.exp(-0.5 * ((axis[None, :] - points[:, 1:]) / (point_sigma * cell)) ** 2)
    angle = np.arctan2(directions[:, 1], directions[:, 0])
    bins = np.arange(k) * (2 * np.pi / k)
    diff = np.angle(np.exp(1j * (bins[None, :] - angle[:, None])))  # wrapped, (B, K)
    ga = np.exp(-0.5 * (diff / (angle_sigma * 2 * np.pi / k)) ** 2)
    t = ga[:, :, None, None] * gy[:, None, :, None] * gx[:, None, None, :]
    return (t / t.sum(axis=(1, 2, 3), keepdims=True)).astype(np.float32)


def augment(rgb: torch.Tensor, cloth: torch.Tensor, points: np.ndarray, directions: np.ndarray,
            rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor, np.ndarray, np.ndarray]:
    """A random rotation (any angle) and mirror per sample; the press point and the drag
    turn with the image. A rotation that would carry the press point out of view is left out."""
    b = len(points)
    flip = rng.random(b) < 0.5
    angles = rng.uniform(0.0, 2 * np.pi, b)
    points, directions = points.copy(), directions.copy()
    if flip.any():  # mirror u: x -> -x, du -> -du
        idx = torch.from_numpy(np.nonzero(flip)[0])
        rgb, cloth = rgb.clone(), cloth.clone()
        rgb[idx] = rgb[idx].flip(-1)
        cloth[idx] = cloth[idx].flip(-1)
        points[flip, 0] *= -1
        directions[flip, 0] *= -1
    turned = rotate_points(points, angles)
    angles = np.where(np.all(np.abs(turned) < 1.0, axis=1), angles, 0.0)
    a = torch.from_numpy(angles.astype(np.float32))
    return (rotate(rgb, a), rotate(cloth, a), rotate_points(points, angles).astype(np.float32),
            rotate_points(directions, angles).astype(np.float32))


def loss_of(net: RotatedFCN, rgb: torch.Tensor, cloth: torch.Tensor, target: np.ndarray) -> torch.Tensor:
    """Cross-entropy of the softmax over every (direction, cell) against the target."""
    logits = net(rgb, cloth)
    logp = F.log_softmax(logits.flatten(1), 1)
    return -(torch.from_numpy(target).flatten(1) * logp).sum(1).mean()


def taken_scores(logits: torch.Tensor, points: np.ndarray, directions: np.ndarray) -> torch.Tensor:
    """(B,) the score of each sample's own drag: its press cell, its nearest direction bin."""
    _, k, s, _ = logits.shape
    rc = cell_of(points, s)
    bins = direction_bin(directions, k)
    rows = torch.arange(len(points))
    return logits[rows, torch.from_numpy(bins), torch.from_numpy(rc[:, 0]), torch.from_numpy(rc[:, 1])]


def value_errors(logits: torch.Tensor, points: np.ndarray, directions: np.ndarray,
                 rewards: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """(B,) Huber losses of the taken drags' scores against VALUE_SCALE x their change of R, and
    the scores."""
    taken = taken_scores(logits, points, directions)
    measured = torch.from_numpy(VALUE_SCALE * rewards.astype(np.float32))
    return F.smooth_l1_loss(taken, measured, reduction="none"), taken


def train_step(net: RotatedFCN, opt: torch.optim.Optimizer, samples: Samples, rows: np.ndarray,
               settings: TrainSettings, step: int) -> float:
    rng = step_rng(settings.seed, step)
    pick = rows[rng.integers(len(rows), size=settings.batch)]
    rgb, cloth = to_tensors(samples.images[pick], samples.cloth[pick])
    points, directions = samples.points[pick], samples.directions[pick]
    if settings.augment:
        rgb, cloth, points, directions = augment(rgb, cloth, points, directions, rng)
    cfg = net.config
    net.train()
    if settings.objective == "value":
        loss = value_errors(net(rgb, cloth), points, directions, samples.rewards[pick])[0].mean()
    else:
        target = targets(points, directions, cfg.size, cfg.directions, settings.point_sigma, settings.angle_sigma)
        loss = loss_of(net, rgb, cloth, target)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return float(loss.detach())


# the validation figures each objective adds to the training curve (curve.csv's columns after val_loss)
CURVE_FIGURES = {"bc": ("val_press_error_px", "val_direction_error_deg"), "value": ("val_value_corr",)}


@dataclass
class Validation:
    loss: float
    figures: dict[str, float]  # CURVE_FIGURES of the objective: for "bc", the mean distance of the net's press
    # from the demonstrator's (image pixels) and the mean angle between their drags; for "value",
    # the correlation of the predicted and the measured change of R over the held-out drags
    chance: dict[str, float]  # for "bc": the press error of a uniformly drawn cloth cell
    frames: int
    choices: list[tuple[int, int, int]]  # the net's (k, row, col) per frame
    score_maps: np.ndarray  # (frames, S, S): the best direction's score per cell (probability, or value)

    def row(self) -> dict[str, float]:
        return {"val_loss": self.loss} | self.figures


@torch.no_grad()
def validate(net: RotatedFCN, samples: Samples, rows: np.ndarray, settings: TrainSettings) -> Validation | None:
    if len(rows) == 0:
        return None
    net.eval()
    cfg = net.config
    losses, press, angle, chance, choices, maps, predicted = [], [], [], [], [], [], []
    rng = np.random.default_rng(np.random.SeedSequence(settings.seed, spawn_key=(1,)))  # the chance level's cells
    value = settings.objective == "value"
    for start in range(0, len(rows), 16):
        pick = rows[start : start + 16]
        rgb, cloth = to_tensors(samples.images[pick], samples.cloth[pick])
        logits = net(rgb, cloth)
        if value:
            errors, taken = value_errors(logits, samples.points[pick], samples.directions[pick], samples.rewards[pick])
            losses += errors.tolist()
            predicted += (taken / VALUE_SCALE).tolist()
            scores = logits.numpy()
        else:
            target = targets(samples.points[pick], samples.directions[pick], cfg.size, cfg.directions,
                             settings.point_sigma, settings.angle_sigma)
            logp = F.log_softmax(logits.flatten(1), 1)
            losses += (-(torch.from_numpy(target).flatten(1) * logp).sum(1)).tolist()
            scores = logp.exp().view_as(logits).numpy()
        for j, i in enumerate(pick):
            allowed = samples.cloth[i] >= CLOTH_CELL
            k, r, c = best_choices(logits[j].numpy(), allowed)[0]
            choices.append((k, r, c))
            maps.append(scores[j].max(0))
            if value:  # (the press and drag errors measure against a demonstrator: cloning only)
                continue
            half = samples.sides[i] / 2.0
            press.append(float(np.hypot(*(cell_centre(r, c, cfg.size) - samples.points[i]))) * half)
            theta = 2 * np.pi * k / cfg.directions
            d = samples.directions[i]
            angle.append(float(np.degrees(np.abs(np.angle(np.exp(1j * (theta - np.arctan2(d[1], d[0]))))))))
            cells = np.argwhere(allowed) if allowed.any() else np.argwhere(np.ones_like(allowed))
            rr, cc = cells[rng.integers(len(cells))]
            chance.append(float(np.hypot(*(cell_centre(rr, cc, cfg.size) - samples.points[i]))) * half)
    if value:
        measured_r = samples.rewards[rows].astype(np.float64)
        spread = np.std(predicted) * np.std(measured_r)
        corr = float(np.corrcoef(predicted, measured_r)[0, 1]) if len(rows) > 1 and spread > 0 else float("nan")
        figures, chance_figures = {"val_value_corr": corr}, {}
    else:
        figures = {"val_press_error_px": float(np.mean(press)), "val_direction_error_deg": float(np.mean(angle))}
        chance_figures = {"val_random_press_error_px": float(np.mean(chance))}
    return Validation(loss=float(np.mean(losses)), figures=figures, chance=chance_figures, frames=len(rows),
                      choices=choices, score_maps=np.stack(maps))
