"""Two runs of one method on the same tasks, side by side: a variant against its baseline.

    .venv/bin/python experiments/paper-study/paired_variant.py BASELINE_SWEEP VARIANT_SWEEP [names=A,B]

Each argument is a sweep directory holding `*/trial_*/results.json` for the same operators and
trials (e.g. multirun/outline-false/paper/sapien/proposed). Prints a markdown table: per task
the initial R, each run's final R and steps, and a summary: tasks flat, mean final R, and the
paired difference of final R (variant - baseline) with a 95 % t-interval. Both runs must have
met the same wrinkled towel (equal initial R), and each run's commit is printed.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy import stats

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from flatten.errors import UsageError, fail


def load(sweep: Path) -> dict[tuple[str, int], dict]:
    found = {}
    for path in sorted(sweep.glob("*/trial_*/results.json")):
        record = json.loads(path.read_text())
        found[(record["operator"], int(record["trial"]))] = record
    if not found:
        raise UsageError(f"no */trial_*/results.json under {sweep}; give a method's sweep directory")
    return found


def main(argv: list[str]) -> None:
    options = dict(a.split("=", 1) for a in argv if "=" in a)
    paths = [Path(a) for a in argv if "=" not in a]
    if len(paths) != 2 or set(options) - {"names"}:
        raise UsageError(f"usage: {__doc__.strip().splitlines()[2].strip()}")
    names = options.get("names", "baseline,variant").split(",")
    base, variant = load(paths[0]), load(paths[1])
    tasks = sorted(set(base) & set(variant))
    if len(tasks) < len(set(base) | set(variant)):
        raise UsageError(f"the two sweeps hold different tasks ({len(base)} and {len(variant)}); run both on the same")
    for task in tasks:
        if abs(base[task]["relative_coverage"][0] - variant[task]["relative_coverage"][0]) > 1e-9:
            raise UsageError(f"task {task} starts from another towel in the two runs (initial R differs)")
    print(f"{names[0]}: commit {base[tasks[0]]['provenance']['commit'][:7]}; "
          f"{names[1]}: commit {variant[tasks[0]]['provenance']['commit'][:7]}\n")
    print(f"| operator | trial | initial R | {names[0]} final R (steps) | {names[1]} final R (steps) |")
    print("|---|---|---|---|---|")
    final = np.array([[r[t]["relative_coverage"][-1] for t in tasks] for r in (base, variant)])
    for k, task in enumerate(tasks):
        cells = [f"{final[i, k]:.3f} ({r[task]['steps']}{', flat' if r[task]['success'] else ''})"
                 for i, r in enumerate((base, variant))]
        print(f"| {task[0]} | {task[1]} | {base[task]['relative_coverage'][0]:.3f} | {cells[0]} | {cells[1]} |")
    diff = final[1] - final[0]
    half = stats.t.ppf(0.975, len(diff) - 1) * diff.std(ddof=1) / np.sqrt(len(diff)) if len(diff) > 1 else np.nan
    flat = [sum(r[t]["success"] for t in tasks) for r in (base, variant)]
    print(f"\nflat: {names[0]} {flat[0]}/{len(tasks)}, {names[1]} {flat[1]}/{len(tasks)}; "
          f"mean final R {final[0].mean():.3f} / {final[1].mean():.3f}; "
          f"paired difference {diff.mean():+.3f} +- {half:.3f} (95 %); "
          f"final R below the initial on {sum(final[0] < [base[t]['relative_coverage'][0] for t in tasks])} / "
          f"{sum(final[1] < [variant[t]['relative_coverage'][0] for t in tasks])} tasks")


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except UsageError as err:
        fail(str(err))
