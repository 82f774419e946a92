"""One line per task: how the same seeded task ended in two runs made at different commits
(the wrinkled towels may differ between them, so this is a record, not a paired comparison).

    .venv/bin/python experiments/paper-study/task_by_task.py LABEL=BEFORE_DIR LABEL=AFTER_DIR

Each DIR holds METHOD/OPERATOR/trial_N/results.json (a sweep's BACKEND folder, or the trials/
that run_study.sh keeps). Prints a markdown table of the tasks AFTER_DIR holds: method, task,
each run's ending (kind, drags, R wrinkled -> final, the share in view and mesh R where
recorded; "-" where BEFORE_DIR lacks the task),
AFTER's wall time and commit, then how AFTER's trials ended, by kind, and per method over the
tasks both hold: flat in each, and AFTER - BEFORE in steps and final R (mean +- the 95 %
half-width, Student's t over the tasks; where both runs met the same wrinkled towel, as when
only the protocol's view or the method changed, this is a paired comparison).
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from flatten.errors import UsageError, fail  # noqa: E402
from flatten.report.results import stop_kind  # noqa: E402
from flatten.report.stats import ci95, mean_or_none  # noqa: E402


def ending(result: dict) -> str:
    """Kind, drags, R wrinkled -> final; where recorded, the final share of the towel in view
    and its mesh R (a low R with the towel out of view is not a wrinkled towel)."""
    r = result["relative_coverage"]
    text = f"{stop_kind(result['stop_reason'])}, {result['steps']} drags, R {r[0]:.3f} -> {r[-1]:.3f}"
    in_view, mesh = (result.get("cloth_in_view") or [None])[-1], (result.get("cloth_relative_coverage") or [None])[-1]
    if in_view is not None and mesh is not None:
        text += f" (in view {in_view:.2f}, mesh R {mesh:.3f})"
    return text


def table(before: Path, after: Path, labels: tuple[str, str]) -> list[str]:
    found = sorted(after.glob("*/*/trial_*/results.json"))
    if not found:
        raise UsageError(f"no METHOD/OPERATOR/trial_N/results.json under {after}")
    out = [f"| method | task | {labels[0]} | {labels[1]} | wall time ({labels[1]}) | commit |",
           "|---|---|---|---|---:|---|"]
    kinds: Counter[str] = Counter()
    for path in found:
        new = json.loads(path.read_text())
        old_path = before / path.relative_to(after)
        old = json.loads(old_path.read_text()) if old_path.is_file() else None
        provenance = new.get("provenance") or {}
        commit = (provenance.get("commit") or "?")[:7] + ("+dirty" if provenance.get("dirty") else "")
        kinds[stop_kind(new["stop_reason"])] += 1
        out.append(f"| {new['method']} | {new['operator']} {new['trial']} | {ending(old) if old else '-'} | "
                   f"{ending(new)} | {new['wall_time_s']:.0f} s | {commit} |")
    endings = ", ".join(f"{kind} {n}" for kind, n in sorted(kinds.items()))
    out += ["", f"Endings of the {sum(kinds.values())} trials: {endings}"]
    return out + differences(before, after, found, labels)


def differences(before: Path, after: Path, found: list[Path], labels: tuple[str, str]) -> list[str]:
    """Per method, over the tasks both runs hold: flat in each, after - before in steps and final R."""
    pairs: dict[str, list[tuple[dict, dict]]] = {}
    for path in found:
        old_path = before / path.relative_to(after)
        if old_path.is_file():
            new = json.loads(path.read_text())
            pairs.setdefault(new["method"], []).append((json.loads(old_path.read_text()), new))
    if not pairs:
        return []
    out = ["", f"| method | tasks | flat ({labels[0]}) | flat ({labels[1]}) | steps {labels[1]} - {labels[0]} | "
           f"final R {labels[1]} - {labels[0]} |", "|---|---:|---:|---:|---:|---:|"]
    for method, both in sorted(pairs.items()):
        steps = [float(b["steps"] - a["steps"]) for a, b in both]
        final = [b["relative_coverage"][-1] - a["relative_coverage"][-1] for a, b in both]
        cells = []
        for xs, digits in ((steps, 2), (final, 3)):
            mean, half = mean_or_none(xs), ci95(xs)
            cells.append(f"{mean:+.{digits}f} ± {half:.{digits}f}" if mean is not None and half is not None else "–")
        out.append(f"| {method} | {len(both)} | {sum(bool(a['success']) for a, _ in both)} | "
                   f"{sum(bool(b['success']) for _, b in both)} | {cells[0]} | {cells[1]} |")
    return out


def main(argv: list[str]) -> None:
    if len(argv) != 2 or not all("=" in a for a in argv):
        raise UsageError("usage: task_by_task.py LABEL=BEFORE_DIR LABEL=AFTER_DIR")
    (label0, dir0), (label1, dir1) = (a.split("=", 1) for a in argv)
    for d in (dir0, dir1):
        if not Path(d).is_dir():
            raise UsageError(f"{d} is not a folder; give two trials folders (METHOD/OPERATOR/trial_N/results.json)")
    print("\n".join(table(Path(dir0), Path(dir1), (label0, label1))))


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except UsageError as err:
        fail(str(err))
