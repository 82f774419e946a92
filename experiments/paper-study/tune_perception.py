"""Tune the proposed method's perception for a simulated camera, as the paper did in SoftGym.

    .venv/bin/python experiments/paper-study/tune_perception.py [backend=sapien] [trials=100:105] [out=DIR]

The tuning set is the wrinkled cloth of trials `trials` (default 100-104, apart from the
study's 0-4) for every operator, captured once from the observe pose with the simulator's
cloth mesh (cached in outputs/tuning/states_BACKEND_TRIALS.npz, not committed). Each Gabor setting of the grid below is
scored by what the proposed method's chosen press-and-drag would gain on each state,
measured with the oracle's drag model on the true mesh (flatten.policies.oracle: how much
closer the dragged top layer gets to the flat cloth, summed in m): no drag is simulated, so
the whole grid takes seconds. For scale, the same score is given for the oracle's best drag
and for random drags. Writes DIR/tuning_BACKEND.jsonl (one line per setting) and prints the
ranking; the chosen values go into conf/perception/BACKEND.yaml by hand, with the outcome.
"""

from __future__ import annotations

import itertools
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from flatten.errors import UsageError, fail
from flatten.geometry import depth_at, direction_to_base, pixel_to_base
from flatten.hal import Intrinsics
from flatten.perception import NoClothError
from flatten.perception.gabor import GaborParams
from flatten.policies.base import Observation
from flatten.policies.oracle import ClothErrors, plan_drags
from flatten.policies.registry import make_policy

OPERATORS = ("gentle", "moderate", "heavy")
GRID = {
    "wavelength": [12.0, 16.0, 20.0, 24.0, 32.0],
    "block_size": [40, 60, 80],
    "aspect_ratio": [0.5, 1.0],
    "n_orientations": [8, 16],
    "exclude_outline": [False, True],
}
DRAG_M, INFLUENCE_M = 0.08, 0.04


def capture_states(backend: str, trials: range, cache: Path) -> dict[str, np.ndarray]:
    """The wrinkled cloth of every (operator, trial): image, depth, camera, mesh."""
    if cache.exists():
        return dict(np.load(cache))
    from flatten.backends import make_workcell
    from flatten.config import compose_trial

    rows: dict[str, list] = {k: [] for k in ("rgb", "depth", "K", "base_T_cam", "vertices", "rest", "table_z", "label")}
    for operator in OPERATORS:
        specs = [compose_trial([f"backend={backend}", f"operator={operator}", f"trial={t}"])[1] for t in trials]
        with make_workcell(backend, specs[0].backend_config, specs[0].operator) as cell:
            for spec in specs:
                cell.operator_steps.make_flat()
                cell.operator_steps.make_wrinkles(np.random.default_rng(spec.seed))
                frame = cell.observe()
                truth = cell.truth.ground_truth()
                i = frame.intrinsics
                rows["rgb"].append(frame.rgb)
                rows["depth"].append(frame.depth)
                rows["K"].append([i.width, i.height, i.fx, i.fy, i.cx, i.cy])
                rows["base_T_cam"].append(frame.base_T_cam)
                rows["vertices"].append(truth["vertices"])
                rows["rest"].append(truth["rest_vertices"])
                rows["table_z"].append(cell.table_z)
                rows["label"].append(f"{operator}:{spec.trial}")
                print(f"captured {operator} trial {spec.trial}", file=sys.stderr, flush=True)
    states = {k: np.asarray(v) for k, v in rows.items()}
    cache.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(cache, **states)
    return states


def intrinsics_of(k: np.ndarray) -> Intrinsics:
    w, h, fx, fy, cx, cy = k
    return Intrinsics(width=int(w), height=int(h), fx=float(fx), fy=float(fy), cx=float(cx), cy=float(cy))


def action_gain(states: dict[str, np.ndarray], s: int, cloth: ClothErrors, pixel, direction_px) -> float:
    intr, base_T_cam, z = intrinsics_of(states["K"][s]), states["base_T_cam"][s], float(states["table_z"][s])
    # the press the procedure would make of this pixel (flatten.procedure maps it the same way)
    start = pixel_to_base(pixel, intr, base_T_cam, z, depth_at(states["depth"][s], pixel))
    direction = direction_to_base(pixel, direction_px, intr, base_T_cam, z)
    return cloth.drag_gain(start[:2], direction[:2], DRAG_M, INFLUENCE_M)


def observation(states: dict[str, np.ndarray], s: int) -> Observation:
    return Observation(rgb=states["rgb"][s], depth=states["depth"][s], intrinsics=intrinsics_of(states["K"][s]),
                       base_T_cam=states["base_T_cam"][s])


def main(argv: list[str]) -> None:
    options = dict(a.split("=", 1) for a in argv if "=" in a)
    unknown = sorted(set(options) - {"backend", "trials", "out"})
    if unknown or len(options) != len(argv):
        raise UsageError(f"usage: {__doc__.strip().splitlines()[2].strip()}")
    backend = options.get("backend", "sapien")
    first, _, stop = options.get("trials", "100:105").partition(":")
    trials = range(int(first), int(stop))
    out = Path(options.get("out", REPO / "experiments" / "paper-study"))
    states = capture_states(backend, trials, REPO / "outputs" / "tuning" / f"states_{backend}_{first}-{stop}.npz")
    n = len(states["label"])
    clothes = [ClothErrors.of(states["vertices"][s], states["rest"][s], 0.0) for s in range(n)]

    rng = np.random.default_rng(0)
    reference = {"oracle": [], "random": []}
    unseen = []  # states whose image the segmentation finds no cloth in: every method scores 0 there
    for s in range(n):
        plans = plan_drags(states["vertices"][s], states["rest"][s], DRAG_M, INFLUENCE_M, 0.01, 200, 0.0, rng)
        reference["oracle"].append(plans[0].gain)
        random = make_policy("random")
        try:
            reference["random"].append(np.mean([action_gain(states, s, clothes[s], a.pixel, a.direction) for a in
                                                (random.act(observation(states, s), rng) for _ in range(20))]))
        except NoClothError:
            unseen.append(str(states["label"][s]))
            reference["random"].append(0.0)
    rows = []
    t0 = time.perf_counter()
    for values in itertools.product(*GRID.values()):
        gabor = GaborParams(**dict(zip(GRID, values)))
        policy = make_policy("proposed", gabor=gabor)
        gains = []
        for s in range(n):
            try:
                a = policy.act(observation(states, s), np.random.default_rng(s))
            except NoClothError:
                gains.append(0.0)
                continue
            gains.append(action_gain(states, s, clothes[s], a.pixel, a.direction))
        rows.append({"gabor": {k: v for k, v in asdict(gabor).items() if k in GRID}, "mean_gain_m": float(np.mean(gains)),
                     "positive_share": float(np.mean(np.array(gains) > 0)), "gains_m": [round(g, 4) for g in gains]})
    rows.sort(key=lambda r: -r["mean_gain_m"])
    summary = {"backend": backend, "states": [str(x) for x in states["label"]], "drag_m": DRAG_M,
               "influence_m": INFLUENCE_M, "grid": GRID, "no_cloth_segmented": unseen,
               "search_wall_s": round(time.perf_counter() - t0, 1),
               "oracle_mean_gain_m": float(np.mean(reference["oracle"])),
               "random_mean_gain_m": float(np.mean(reference["random"]))}
    with open(out / f"tuning_{backend}.jsonl", "w") as f:
        f.write(json.dumps({"summary": summary}) + "\n")
        f.writelines(json.dumps(r) + "\n" for r in rows)
    print(json.dumps(summary))
    for r in rows[:8]:
        print(json.dumps({k: r[k] for k in ("gabor", "mean_gain_m", "positive_share")}))
    default = next(r for r in rows if r["gabor"] == {k: v for k, v in asdict(GaborParams()).items() if k in GRID})
    print(json.dumps({"default": default["gabor"], "mean_gain_m": default["mean_gain_m"],
                      "rank": rows.index(default) + 1, "of": len(rows)}))


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except UsageError as err:
        fail(str(err))
