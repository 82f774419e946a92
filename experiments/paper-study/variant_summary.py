"""One line per method and variant: runs of the same tasks with a physical value changed, where
the wrinkled towels differ (so paired_variant.py, which pairs equal towels, does not apply).

    .venv/bin/python experiments/paper-study/variant_summary.py LABEL=TRIALS_DIR [LABEL=TRIALS_DIR ...]

TRIALS_DIR holds METHOD/OPERATOR/trial_N/results.json (a sweep's BACKEND folder, or the
trials/ that run_study.sh keeps). Prints a markdown table: tasks, initial R (median, min-max),
how many got flat (R > 0.99), the best R of a trial (mean), the final R and the final mesh R
(the towel's own area seen from above over its flat area), and how the trials ended.
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from flatten.errors import UsageError, fail  # noqa: E402
from flatten.report.results import stop_kind  # noqa: E402

FLAT = 0.99


def rows(label: str, trials_dir: Path) -> list[str]:
    records = [json.loads(p.read_text()) for p in sorted(trials_dir.glob("*/*/trial_*/results.json"))]
    if not records:
        raise UsageError(f"no METHOD/OPERATOR/trial_N/results.json under {trials_dir}")
    out = []
    for method in sorted({r["method"] for r in records}):
        mine = [r for r in records if r["method"] == method]
        r0 = np.array([r["relative_coverage"][0] for r in mine])
        best = np.array([max(r["relative_coverage"]) for r in mine])
        final = np.array([r["relative_coverage"][-1] for r in mine])
        mesh = [r["cloth_relative_coverage"][-1] for r in mine if r.get("cloth_relative_coverage")]
        commits = sorted({str((r.get("provenance") or {}).get("commit") or "?")[:7] for r in mine})
        endings = Counter(stop_kind(r["stop_reason"]) for r in mine)
        mesh_text = f"{np.mean(mesh):.3f}" if mesh else "–"
        out.append(f"| {label} | {method} | {len(mine)} | {np.median(r0):.3f} ({r0.min():.3f}-{r0.max():.3f}) | "
                   f"{int((final > FLAT).sum())} | {best.mean():.3f} | {final.mean():.3f} | {mesh_text} | "
                   f"{', '.join(f'{k} {v}' for k, v in sorted(endings.items()))} | {', '.join(commits)} |")
    return out


def main(argv: list[str]) -> None:
    if not argv or any("=" not in a for a in argv):
        raise UsageError("usage: variant_summary.py LABEL=TRIALS_DIR [LABEL=TRIALS_DIR ...]")
    lines = [line for arg in argv for line in rows(*_label_dir(arg))]  # (a bad folder: one line, no table)
    print("| variant | method | tasks | initial R median (min-max) | flat | best R (mean) | final R (mean) | "
          "final mesh R (mean) | ended | commit |")
    print("|---|---|---:|---|---:|---:|---:|---:|---|---|")
    print("\n".join(lines))


def _label_dir(arg: str) -> tuple[str, Path]:
    label, path = arg.split("=", 1)
    return label, Path(path)

if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except UsageError as err:
        fail(str(err))
