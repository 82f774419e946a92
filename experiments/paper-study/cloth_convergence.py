"""Whether the Warp towel's behaviour is the physics' or its discretisation's: the same checks
at the engine's substep and sweep count and at finer ones, for both bending models (the Warp
cloth alone, one core, ~2 min):

    .venv/bin/python experiments/paper-study/cloth_convergence.py [out=DIR] [bending=springs,hinges]

XPBD with one constraint sweep a substep converges to the cloth's own stiffness as the substep
shrinks or the sweeps grow; a check whose outcome changes between 1/2400 s, 1/4800 s and four
sweeps at 1/1200 s is the solver's, not the towel's. The checks (`hinge_bending.py` has them):

- push: a palm pushes the -x side 5 cm in while the other holds the +x side, on the flat towel
  and on one laid with a 2 mm bump; the ruck's height (mm) while held, 1 s after, and R then;
- flip 14 / 25: a corner carried 14 or 25 cm along the diagonal and laid down; R 3 s after;
- cantilever: Peirce's test on a 6 cm flap, the bending length c it reads (the towel's: 3 cm);
- hinges only, the plastic set's checks: the crease recovery of a 10 cm strip on a 10 mm grid
  (AATCC 66), and how far the tip of an 8.5 cm fold pressed by a palm moved once it lifted.

Prints the code it ran, then one JSON line a (bending, substep, sweeps); with out=DIR writes
DIR/convergence.jsonl and DIR/convergence.md (the table the READMEs quote).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

from hinge_bending import fold, push_towel, rounded, towel

from backends.warp_cloth.cantilever import hang_flap
from backends.warp_cloth.cloth import WarpCloth
from backends.warp_cloth.crease import crease_recovery, pressed_fold
from backends.warp_cloth.params import ClothParams
from flatten.cloth import ClothSpec, peirce_bending_length
from flatten.provenance import provenance

# (substeps a second, constraint sweeps a substep): the springs' default, a half, a quarter and an eighth of
# its substep, and four sweeps at it
DISCRETISATIONS = ((1200, 1), (2400, 1), (4800, 1), (9600, 1), (1200, 4))


def checks(bending: str, substeps: int, sweeps: int) -> dict:
    solver = {"substep_dt": 1.0 / substeps, "iterations": sweeps}
    start = time.perf_counter()
    line: dict = {"bending": bending, "substeps_per_s": substeps, "sweeps": sweeps}
    for name, bump in (("flat", 0.0), ("bump", 0.002)):
        held, after = push_towel(towel(bending, bump, **solver))
        line[f"push_{name}"] = {"held_mm": held["height_mm"], "after_mm": after["height_mm"], "R_after": after["R"]}
    for reach in (0.14, 0.25):
        line[f"flip_{round(reach * 100)}_R"] = fold(bending, reach, **solver)["R"]
    cloth = WarpCloth(ClothParams.from_spec(ClothSpec(), bending=bending, **solver), center_xy=(0.0, 0.0), table_z=0.0)
    cloth.reset_flat()
    free, angle = hang_flap(cloth, 0.06)
    line["cantilever_c_cm"] = peirce_bending_length(free, angle) * 100
    if bending == "hinges":  # the plastic set's checks (tests/backends/test_towel_plastic.py)
        strip = dataclasses.replace(ClothSpec(), size_m=0.1)
        crease = WarpCloth(ClothParams.from_spec(strip, bending=bending, resolution=11, gravity=0.0, **solver))
        crease.reset_flat()
        line["crease_recovery_deg"] = crease_recovery(crease)
        fold_cloth = WarpCloth(ClothParams.from_spec(ClothSpec(), bending=bending, **solver))
        fold_cloth.reset_flat()
        line["pressed_fold_tip_mm"] = pressed_fold(fold_cloth, 0.085) * 1000
    line["wall_s"] = time.perf_counter() - start
    return rounded(line)


def table(lines: list[dict]) -> str:
    rows = ["| bending | substep | sweeps | push, flat: held / 1 s after (mm) | push, 2 mm bump: held / after (mm) "
            "| flip 14 cm: R | flip 25 cm: R | cantilever c (cm; towel 3.0) | crease recovery, 10 mm grid (deg) "
            "| 8.5 cm fold pressed: tip moved (mm) | wall (s) |",
            "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for x in lines:
        rows.append(f"| {x['bending']} | 1/{x['substeps_per_s']} s | {x['sweeps']} "
                    f"| {x['push_flat']['held_mm']:.1f} / {x['push_flat']['after_mm']:.1f} "
                    f"| {x['push_bump']['held_mm']:.1f} / {x['push_bump']['after_mm']:.1f} "
                    f"| {x['flip_14_R']:.3f} | {x['flip_25_R']:.3f} | {x['cantilever_c_cm']:.2f} "
                    f"| {x.get('crease_recovery_deg', float('nan')):.1f} | {x.get('pressed_fold_tip_mm', float('nan')):.1f} "
                    f"| {x['wall_s']:.1f} |")
    return "\n".join(rows) + "\n"


def main(argv: list[str]) -> None:
    out = next((Path(a.split("=", 1)[1]) for a in argv if a.startswith("out=")), None)
    head = {"provenance": provenance()}
    print(json.dumps(head), flush=True)
    lines = []
    models = next((a.split("=", 1)[1].split(",") for a in argv if a.startswith("bending=")), ["springs", "hinges"])
    for bending in models:
        for substeps, sweeps in DISCRETISATIONS:
            lines.append(checks(bending, substeps, sweeps))
            print(json.dumps(lines[-1]), flush=True)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "convergence.jsonl").write_text("\n".join(json.dumps(x) for x in [head, *lines]) + "\n")
        commit = head["provenance"]["commit"][:7] + (" (uncommitted changes)" if head["provenance"]["dirty"] else "")
        (out / "convergence.md").write_text(
            f"# The Warp towel at finer discretisations\n\n`cloth_convergence.py` at {commit}: each check "
            "at the springs' 1/1200 s with one sweep a substep, at a half, a quarter and an eighth of that "
            "substep, and with four sweeps.\n\n" + table(lines))


if __name__ == "__main__":
    main(sys.argv[1:])
