"""What it takes to pull a pressed tuck open on the Warp towel, against what the table holds.

    .venv/bin/python experiments/paper-study/towel/plastic/tuck_pull.py [yields=67,85,120] [out=FILE]

A tuck of an 8 cm push (the operator's, `backends/sapien/workcell.py` slide_palms) is let go
and settles 2 s. Then the cloth beyond the tuck on the holding side (x > 0.10 m) is held where
it lies and the pushed side's last 5 cm (x < -0.125 m) is pulled outward (-x) at 2 cm/s by
0.8 of the length the tuck hides, (1 - R) x size (farther, the cloth goes taut and stretches):
the pull 1 cm in and the largest (`WarpCloth.pull_on`, N) and the coverage then, beside the whole
towel's table friction (0.26 x its weight): the force a press-and-drag can bring before the
towel slides. One line of JSON per yield curvature (1/m; 0: elastic hinges).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from backends.sapien.workcell import slide_palms
from backends.warp_cloth.cloth import WarpCloth
from backends.warp_cloth.params import ClothParams
from flatten.cloth import ClothSpec
from flatten.operators import CrumpleMotion, Palm, PalmGesture

DT = 1.0 / 60.0


def pull_open(yield_per_m: float) -> dict:
    spec = ClothSpec() if yield_per_m <= 0 else dataclasses.replace(ClothSpec(), bending_yield_curvature_per_m=yield_per_m)
    params = ClothParams.from_spec(spec, bending="hinges")
    if yield_per_m <= 0:
        params = dataclasses.replace(params, bend_yield_m=0.0)
    cloth = WarpCloth(params)
    cloth.reset_flat()
    slide_palms(cloth, PalmGesture("tuck", (Palm((0.15, 0.5), (0.08, 0.0)), Palm((0.85, 0.5)))), CrumpleMotion(),
                settle_s=2.0)
    tucked = cloth.coverage_area() / cloth.flat_area()
    x = cloth.positions()
    held = np.flatnonzero(x[:, 0] > 0.10)
    pulled = np.flatnonzero(x[:, 0] < x[:, 0].min() + 0.05)
    hidden = (1.0 - tucked) * params.size_m
    largest, steps = 0.0, max(1, round(0.8 * hidden / 0.02 / DT))
    at_10mm: float | None = None  # (None: nothing to pull that far)
    for k in range(1, steps + 1):
        target = x[pulled] - [0.02 * k * DT, 0.0, 0.0]
        cloth.grab(np.concatenate([held, pulled]), np.concatenate([x[held], target]))
        cloth.step(DT)
        largest = max(largest, cloth.pull_on(pulled))
        if k == round(0.010 / 0.02 / DT):
            at_10mm = cloth.pull_on(pulled)
    opened = cloth.coverage_area() / cloth.flat_area()
    weight = float(cloth.params.mass_kg) * 9.81
    return {"yield_per_m": yield_per_m, "tucked_R": round(tucked, 4),
            "pull_at_10mm_n": None if at_10mm is None else round(at_10mm, 3), "largest_pull_n": round(largest, 3),
            "pulled_m": round(steps * 0.02 * DT, 4), "pulled_R": round(opened, 4),
            "table_holds_towel_n": round(spec.friction_table * weight, 3), "health": cloth.health()}


def main(argv: list[str]) -> None:
    options = dict(a.split("=", 1) for a in argv)
    yields = [float(v) for v in options.get("yields", "0,67,85,120").split(",")]
    lines = []
    for y in yields:
        lines.append(json.dumps(pull_open(y)))
        print(lines[-1], flush=True)
    if "out" in options:
        Path(options["out"]).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
