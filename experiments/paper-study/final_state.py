"""Where the flat area goes: the whole cloth's last mesh R split into the three ways a cloth
covers less of the table than when it lay flat, from each trial's recording:

    .venv/bin/python experiments/paper-study/final_state.py SWEEP_DIR [SWEEP_DIR ...] [out=FILE.md]

mesh R = (its triangles' own area / the flat area) x (their area seen from above / their own
area) x (the union seen from above / the sum seen from above):

- **in-plane**: the cloth itself shrank (stretch and shear constraints held compressed by
  friction, a cloth that ends smaller than it began);
- **tilt**: cloth that stands out of the table's plane (rucks, ripples, a fold's bend);
- **overlap**: cloth lying on cloth (a fold, a flipped corner), counted once from above.

`lifted` is the share of the vertices more than 2 thicknesses above where the flat cloth lay.
Reads every `trial.mcap` (record.mesh=true, the default in simulation) beside a results.json,
prints one line per trial and writes a table by method and operator (medians).
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))
sys.path.insert(0, str(HERE))

from backfill_view import captures  # noqa: E402 (the recording's reader, beside this script)

from flatten.errors import UsageError, fail  # noqa: E402
from flatten.metrics import top_down_area  # noqa: E402

FACTORS = ("mesh_R", "in_plane", "tilt", "overlap", "lifted")


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(each triangle's own area, its area seen from straight above), m^2."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    cross = np.cross(b - a, c - a)
    return 0.5 * np.linalg.norm(cross, axis=1), 0.5 * np.abs(cross[:, 2])


def split(flat: dict, last: dict, flat_area: float, thickness: float) -> dict[str, float]:
    """The factors of the module's docstring for the last capture, against the flat one."""
    own, above = triangle_areas(last["vertices"], last["faces"])
    union = top_down_area(last["vertices"], last["faces"])
    rest_z = float(np.median(flat["vertices"][:, 2]))
    return {"mesh_R": union / flat_area, "in_plane": float(own.sum()) / flat_area,
            "tilt": float(above.sum() / own.sum()), "overlap": union / float(above.sum()),
            "lifted": float((last["vertices"][:, 2] > rest_z + 2 * thickness).mean())}


def trial_split(results: Path) -> tuple[dict, dict[str, float]] | None:
    data = json.loads(results.read_text())
    mcap = results.parent / "trial.mcap"
    if not mcap.exists():
        return None
    seen = [c for c in captures(mcap) if "vertices" in c]
    if len(seen) < 2:
        return None
    cloth = (data.get("config") or {}).get("cloth") or {}
    size, thickness = cloth.get("size_m"), cloth.get("thickness_m", 0.003)
    flat_area = float(size) ** 2 if isinstance(size, (int, float)) else top_down_area(seen[0]["vertices"], seen[0]["faces"])
    return data, split(seen[0], seen[-1], flat_area, float(thickness))


def table(rows: list[tuple[dict, dict[str, float]]]) -> list[str]:
    groups: dict[tuple[str, str], list[dict[str, float]]] = defaultdict(list)
    for data, factors in rows:
        groups[data["method"], data["operator"]].append(factors)
    lines = ["| method | operator | trials | " + " | ".join(FACTORS) + " |",
             "|---|---|---:|" + "---:|" * len(FACTORS)]
    for (method, operator), found in sorted(groups.items()):
        medians = [float(np.median([f[k] for f in found])) for k in FACTORS]
        lines.append(f"| {method} | {operator} | {len(found)} | " + " | ".join(f"{m:.3f}" for m in medians) + " |")
    return lines


def main(argv: list[str]) -> None:
    out = next((Path(a.split("=", 1)[1]) for a in argv if a.startswith("out=")), None)
    dirs = [Path(a) for a in argv if not a.startswith("out=")]
    if not dirs:
        raise UsageError("usage: final_state.py SWEEP_DIR [SWEEP_DIR ...] [out=FILE.md]")
    for d in dirs:
        if not d.is_dir():
            raise UsageError(f"{d} is not a folder; pass the sweep folder that holds the trials' results.json")
    rows = []
    for results in sorted(p for d in dirs for p in d.rglob("results.json")):
        found = trial_split(results)
        if found is None:
            print(f"{results}: no recorded mesh, left out")
            continue
        rows.append(found)
        data, f = found
        print(f"{data['method']} {data['operator']} t{data['trial']}: " + ", ".join(f"{k} {f[k]:.3f}" for k in FACTORS))
    if not rows:
        raise UsageError(f"no trial.mcap with the cloth's mesh under {', '.join(map(str, dirs))}")
    lines = table(rows)
    print("\n".join(lines))
    if out is not None:
        out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except UsageError as err:
        fail(err)
