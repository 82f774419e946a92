"""A policy trained by `python -m flatten.train`: the image in, a press and a drag out.

It sees only the image (and the cloth mask it computes, or is given), so it runs on every
backend, the real cell included, and on a photograph (`flatten.perceive IMAGE method=learned
method.params.checkpoint=DIR`). The network scores every cell of the image for K drag directions;
the press is the best-scoring cloth cell (snapped to the nearest cloth pixel), the drag its
best direction among those less than `max_angle_deg` from the vector from the cloth's centre of
mass to the cell (90, the default: the paper's rule for its operation point, away from the
centre; 180: every direction). The training data are mostly the random baseline's drags, which
go straight out from the centre, and a value regressed only where data were taken scores the
directions no drag took, which the best score then picks (experiments/learning/README.md: on
SAPIEN 98 % of its drags went along the edge with every direction open).
Cells near the points the arm refused for this view are skipped, the next best taken.
`info["score_map"]` (H x W, the best direction's score per pixel scaled to 0..1: a probability
for a cloned policy, the predicted change of R for one trained with objective=value) is drawn
in the decision overlay. The checkpoint is read when the policy is built, so a missing
one, or one of another architecture, is refused in one line before anything runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flatten.perception import center_of_mass
from flatten.perception.segmentation import SegmentParams
from flatten.policies.base import Action, Observation, PolicyBase, cloth_mask, nearest_cloth_pixel

CANDIDATES = 256  # how far down its ranking the policy goes past refused points
# A refused point rules out the cells within this many cells of it (~3 cm on SAPIEN's table at
# size 64): the arm refuses a press out of its reach, and the next cell over is as far.
REFUSED_RADIUS_CELLS = 3.0


@dataclass
class LearnedPolicy(PolicyBase):
    checkpoint: str = ""
    threads: int = 1  # PyTorch's CPU threads (a sweep runs one job per core)
    max_angle_deg: float = 90.0  # drags within this of straight out from the cloth's centre (see above)
    segment: SegmentParams = field(default_factory=SegmentParams)
    name: str = "learned"

    def __post_init__(self) -> None:
        self.check()
        import torch

        from flatten.learning.checkpoint import CheckpointError, load_network

        torch.set_num_threads(self.threads)
        try:
            self._net, self._config = load_network(self.checkpoint)
        except CheckpointError as err:
            raise ValueError(f"method.params.checkpoint: {err}") from None

    def check(self) -> None:
        """The parameters, PyTorch and the checkpoint's config.json (its architecture); the
        weights are read once, when the policy is built."""
        if not self.checkpoint:
            raise ValueError("method.params.checkpoint is required: the out= directory of python -m flatten.train")
        if not isinstance(self.threads, int) or isinstance(self.threads, bool) or self.threads < 1:
            raise ValueError(f"method.params.threads must be a positive integer, got {self.threads!r}")
        if isinstance(self.max_angle_deg, bool) or not isinstance(self.max_angle_deg, (int, float)) \
                or not 0 < self.max_angle_deg <= 180:
            raise ValueError(f"method.params.max_angle_deg must be a number in (0, 180], got {self.max_angle_deg!r}")
        try:
            import torch  # noqa: F401 (the method needs it: say so before anything starts)
        except ImportError:
            raise ValueError("method=learned needs PyTorch: pip install -e '.[learn]'") from None
        from flatten.learning.checkpoint import CheckpointError, check_checkpoint

        try:
            check_checkpoint(self.checkpoint)
        except CheckpointError as err:
            raise ValueError(f"method.params.checkpoint: {err}") from None

    @property
    def net_config(self) -> Any:
        return self._net.config

    @property
    def objective(self) -> str:
        """How the checkpoint was trained: "bc" or "value" (older checkpoints: "bc")."""
        return str(self._config.get("train", {}).get("objective", "bc"))

    def scores(self, rgb: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, Any]:
        """Logits (K, S, S), the cells' cloth share (S, S, 0..255) and the image's SquareFrame."""
        import torch

        from flatten.learning.frame import net_inputs
        from flatten.learning.model import to_tensors

        image, cloth, frame = net_inputs(rgb, mask, self._net.config.size)
        with torch.no_grad():
            logits = self._net(*to_tensors(image[None], cloth[None]))[0].numpy()
        return logits, cloth, frame

    def act(self, obs: Observation, rng: np.random.Generator) -> Action:
        from flatten.learning.model import best_choices, cell_centre
        from flatten.learning.training import CLOTH_CELL

        mask = cloth_mask(obs, self.segment)
        logits, cloth, frame = self.scores(obs.rgb, mask)
        cfg = self._net.config
        cell_px = frame.side / cfg.size
        com = center_of_mass(mask)
        if self.max_angle_deg < 180:
            open_ = within_angle(cfg.size, cfg.directions, frame.to_pixel, com, self.max_angle_deg)
            logits = np.where(open_, logits, -np.inf)
        refused = np.asarray(obs.refused, float).reshape(-1, 2)
        chosen, fallback = None, None
        for k, r, c in best_choices(logits, cloth >= CLOTH_CELL, CANDIDATES):
            pixel = nearest_cloth_pixel(mask, tuple(frame.to_pixel(cell_centre(r, c, cfg.size))))
            if len(refused) and np.min(np.hypot(*(refused - np.asarray(pixel)).T)) < REFUSED_RADIUS_CELLS * cell_px:
                continue
            chosen = (k, r, c, pixel)
            break
        if chosen is None:  # every candidate refused: the first again (the procedure then stops)
            k, r, c = best_choices(logits, cloth >= CLOTH_CELL)[0]
            pixel = nearest_cloth_pixel(mask, tuple(frame.to_pixel(cell_centre(r, c, cfg.size))))
            chosen, fallback = (k, r, c, pixel), "all_refused"
        k, r, c, pixel = chosen
        if self.objective == "value":
            from flatten.learning.training import VALUE_SCALE

            best = logits.max(0)  # -inf where no direction is open (the cloth's centre)
            open_cells = np.isfinite(best)
            on_cloth = open_cells & (cloth >= CLOTH_CELL)
            floor = best[on_cloth].min() if on_cloth.any() else best[open_cells].min()
            best = np.where(open_cells, best - floor, 0.0)
            score: dict[str, Any] = {"predicted_change": float(logits[k, r, c] / VALUE_SCALE)}
        else:
            flat = logits.reshape(-1)
            probs = np.exp(flat - flat.max())
            probs = (probs / probs.sum()).reshape(logits.shape)
            best = probs.max(0)
            score = {"probability": float(probs[k, r, c])}
        theta = 2 * np.pi * k / cfg.directions
        return Action(pixel=pixel, direction=(float(np.cos(theta)), float(np.sin(theta))), info={
            "score_map": frame.unsquare(np.clip(best, 0.0, None) / (best.max() + 1e-12)),
            "mask": mask,
            "com": com,
            "direction_bin": int(k),
            **score,
            "fallback": fallback,
        })


def within_angle(size: int, directions: int, to_pixel: Any, com: tuple[float, float], max_angle_deg: float) -> np.ndarray:
    """(K, S, S) bool: direction k of cell (r, c) lies less than `max_angle_deg` from the vector
    from `com` (image pixels) to the cell's centre; a cell at the centre itself has none."""
    from flatten.learning.model import cell_centre

    rows, cols = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
    away = to_pixel(cell_centre(rows, cols, size)) - np.asarray(com, float)  # (S, S, 2): u, v
    theta = 2 * np.pi * np.arange(directions) / directions
    along = np.cos(theta)[:, None, None] * away[None, ..., 0] + np.sin(theta)[:, None, None] * away[None, ..., 1]
    return along > np.cos(np.deg2rad(max_angle_deg)) * np.linalg.norm(away, axis=-1)[None] + 1e-9
