"""How far each drag moved the whole towel, from the meshes a sweep recorded.

    .venv/bin/python experiments/paper-study/towel_slide.py SWEEP_DIR [drag_m=0.08]

SWEEP_DIR holds `*/trial_*/trial.mcap` (one method's sweep, e.g.
multirun/outline-false/paper/sapien/proposed) recorded with the cloth mesh (record.mesh=true,
the default in simulation). For each drag: how far the centroid of the towel's vertices moved
between the captures before and after it. A towel that only opens a ruck barely moves its
centroid; one carried along by the finger moves it by about the drag. Prints one line per
trial and a summary.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from flatten.errors import UsageError, fail
from flatten.record import read_mcap


def centroids(mcap: Path) -> np.ndarray:
    """(captures, 2) xy centroid of the cloth mesh at each recorded scene."""
    found = []
    for message in read_mcap(mcap).messages:
        if message.topic != "/scene":
            continue
        cloth = [e for e in message.data.entities if e.id == "cloth" and e.triangles]
        if cloth:
            found.append(np.array([[p.x, p.y] for p in cloth[0].triangles[0].points]).mean(axis=0))
    return np.array(found).reshape(-1, 2)


def main(argv: list[str]) -> None:
    options = dict(a.split("=", 1) for a in argv if "=" in a)
    paths = [Path(a) for a in argv if "=" not in a]
    if len(paths) != 1 or set(options) - {"drag_m"}:
        raise UsageError(f"usage: {__doc__.strip().splitlines()[2].strip()}")
    drag = float(options.get("drag_m", 0.08))
    files = sorted(paths[0].glob("*/trial_*/trial.mcap"))
    if not files:
        raise UsageError(f"no */trial_*/trial.mcap under {paths[0]}; give a method's sweep directory")
    moves = []
    for mcap in files:
        steps = json.loads((mcap.parent / "results.json").read_text())["steps"]
        c = centroids(mcap)
        if steps == 0 or len(c) < steps + 1:
            continue
        # the last steps + 1 captures: the wrinkled towel, then one after each drag
        moved = np.linalg.norm(np.diff(c[-(steps + 1):], axis=0), axis=1)
        moves.append(moved)
        print(f"{mcap.parent.parent.name} {mcap.parent.name}: {steps} drags, the towel moved "
              f"{' '.join(f'{100 * m:.1f}' for m in moved)} cm")
    if not moves:
        raise UsageError(f"no trial under {paths[0]} has a drag and its recorded mesh (record.mesh=true)")
    m = np.concatenate(moves)
    print(f"{len(m)} drags of {100 * drag:.0f} cm: the towel's centroid moved {100 * np.median(m):.1f} cm "
          f"(median; mean {100 * m.mean():.1f}), more than half the drag on {np.mean(m > drag / 2):.0%}, "
          f"more than 3/4 of it on {np.mean(m > 0.75 * drag):.0%}")


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except UsageError as err:
        fail(str(err))
