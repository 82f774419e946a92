"""`python -m flatten.bench wrinkles [backend=sapien] [operators=gentle,moderate,heavy] [trials=5] [first_trial=0]
[out=DIR] [HYDRA OVERRIDES ...]`

What each operator style leaves on the table: the paper's steps 1-3 (lay flat, capture,
wrinkle, capture) of the same seeded trials a study runs, without any drag. Prints one JSON
line per trial (initial R = F / C, as the procedure measures it by the camera; the mesh's R, the
towel's own area seen from above over its flat area; the operator's moves) and one per style
(median and range). With `out=DIR` it writes each wrinkled image as DIR/BACKEND_OPERATOR_tTRIAL.png and
DIR/BACKEND_initial_states.png: the first three trials of each style, one row a style, R0 on each.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from flatten.benchmarks.methods import count_option, split_options
from flatten.errors import UsageError
from flatten.hal import Frame
from flatten.policies.base import Action, Observation, PolicyBase, TrialStop


class _StopBeforeTheFirstDrag(PolicyBase):
    name = "wrinkles_only"

    def act(self, obs: Observation, rng: np.random.Generator) -> Action:
        raise TrialStop("wrinkles_only", "the bench looks at the wrinkled cloth only")


@dataclass
class _KeepWrinkled:
    """A TrialObserver that keeps the image of the wrinkled cloth."""

    rgb: np.ndarray | None = None

    def on_frame(self, step: int, stage: str, frame: Frame, mask: np.ndarray) -> None:
        if stage == "wrinkled":
            self.rgb = frame.rgb

    def on_action(self, *args: Any) -> None:
        pass


def bench_wrinkles(argv: list[str]) -> Iterator[dict[str, Any]]:
    from flatten.backends import make_workcell
    from flatten.config import check_choice, compose_trial
    from flatten.procedure import run_trial

    options, hydra_args = split_options(argv, ("operators", "trials", "first_trial", "out"))
    operators = options.get("operators", "gentle,moderate,heavy").split(",")
    for name in operators:
        check_choice("operator", name)
    trials, first = count_option(options, "trials", 5, 1), count_option(options, "first_trial", 0, 0)
    out = Path(options["out"]) if "out" in options else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    rows: list[list[np.ndarray]] = []
    specs = {op: [compose_trial([*hydra_args, f"operator={op}", f"trial={t}"])[1] for t in range(first, first + trials)]
             for op in operators}
    for op, op_specs in specs.items():
        spec = op_specs[0]
        if spec.backend == "real":
            raise UsageError("the wrinkles bench needs a simulated backend (sapien or pybullet)")
        initial: list[float] = []
        mesh: list[float] = []
        moves: list[int] = []
        shown: list[np.ndarray] = []
        with make_workcell(spec.backend, spec.backend_config, spec.operator) as cell:
            for spec in op_specs:
                keep = _KeepWrinkled()
                result = run_trial(cell, _StopBeforeTheFirstDrag(), spec.protocol, spec.segment,
                                   np.random.default_rng(spec.seed), observer=keep)
                r0 = result.relative_coverage[0] if result.relative_coverage else float("nan")
                mesh_r0 = result.cloth_relative_coverage[0] if result.cloth_relative_coverage else float("nan")
                trouble = cell.health()
                initial.append(r0)
                mesh.append(mesh_r0)
                moves.append(result.wrinkling_moves or 0)
                if out is not None and keep.rgb is not None:
                    cv2.imwrite(str(out / f"{spec.backend}_{op}_t{spec.trial}.png"), keep.rgb[:, :, ::-1])
                    if len(shown) < 3:
                        shown.append(_tile(keep.rgb, f"{op} t{spec.trial}  R0 {r0:.2f}"))
                yield {"bench": "wrinkles", "backend": spec.backend, "cloth": spec.cloth.name, "operator": op,
                       "trial": spec.trial, "initial_R": round(r0, 4), "initial_mesh_R": round(mesh_r0, 4),
                       "moves": result.wrinkling_moves, "health": trouble}
        if shown:
            rows.append(shown)
        yield {"bench": "wrinkles", "backend": spec.backend, "cloth": spec.cloth.name, "operator": op,
               "trials": len(initial), "initial_R_median": round(float(np.median(initial)), 4),
               "initial_R_min": round(float(np.min(initial)), 4), "initial_R_max": round(float(np.max(initial)), 4),
               "initial_mesh_R_median": round(float(np.median(mesh)), 4),
               "initial_mesh_R_max": round(float(np.max(mesh)), 4),
               "moves_median": float(np.median(moves)), "moves_min": min(moves), "moves_max": max(moves)}
    if out is not None and rows:
        width = max(len(r) for r in rows)
        blank = np.full_like(rows[0][0], 255)
        grid = np.vstack([np.hstack(r + [blank] * (width - len(r))) for r in rows])
        cv2.imwrite(str(out / f"{spec.backend}_initial_states.png"), grid[:, :, ::-1])


def _tile(rgb: np.ndarray, label: str, size: int = 280) -> np.ndarray:
    """The middle of the camera image (where the cloth lies), scaled, with a label."""
    h, w = rgb.shape[:2]
    crop = rgb[h // 12: h - h // 12, w // 12: w - w // 12]
    tile = cv2.resize(crop, (size, size), interpolation=cv2.INTER_AREA).copy()
    cv2.putText(tile, label, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (20, 20, 20), 2, cv2.LINE_AA)
    return tile
