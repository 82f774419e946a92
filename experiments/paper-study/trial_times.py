"""A kept study's trial wall times and where its towels ended, per operator (the figures the
study README quotes beside its tables):

    .venv/bin/python experiments/paper-study/trial_times.py TRIALS_DIR

TRIALS_DIR holds METHOD/OPERATOR/trial_N/results.json (the trials/ that run_study.sh keeps, or
a sweep's BACKEND folder: a trial still running is left out).
Prints a markdown table: per operator, the trials, their wall time's median (min-max) and sum,
and how many ended with less than 0.9 of the towel in the camera's view (R then reads the view,
not the towel), then the same over all of them.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from flatten.errors import UsageError, fail  # noqa: E402

OUT_OF_VIEW = 0.9  # the final share of the towel in view below which a trial counts as "left the view"


def row(label: str, trials: list[dict]) -> str:
    wall = np.array([t["wall_time_s"] for t in trials])
    left = sum(1 for t in trials if (t.get("cloth_in_view") or [1.0])[-1] < OUT_OF_VIEW)
    return (f"| {label} | {len(trials)} | {np.median(wall):.0f} s ({wall.min():.0f}-{wall.max():.0f}) | "
            f"{wall.sum() / 3600:.2f} h | {left} |")


def main(argv: list[str]) -> None:
    if len(argv) != 1:
        raise UsageError("usage: trial_times.py TRIALS_DIR")
    found = sorted(Path(argv[0]).glob("*/*/trial_*/results.json"))
    if not found:
        raise UsageError(f"no METHOD/OPERATOR/trial_N/results.json under {argv[0]}")
    trials = [t for t in (json.loads(p.read_text()) for p in found) if t.get("complete") is True]  # (not a running one)
    by_operator: dict[str, list[dict]] = {}
    for t in trials:
        by_operator.setdefault(t["operator"], []).append(t)
    lines = ["| operator | trials | wall time, median (range) | trial time in all | "
             f"towel in view < {OUT_OF_VIEW} at the end |", "|---|---:|---:|---:|---:|"]
    lines += [row(op, ts) for op, ts in sorted(by_operator.items())]
    lines.append(row("all", trials))
    print("\n".join(lines))


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except UsageError as err:
        fail(str(err))
