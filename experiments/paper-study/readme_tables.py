"""Writes the study README's tables from the report files, so no figure there is typed by hand:

    .venv/bin/python experiments/paper-study/readme_tables.py experiments/paper-study/README.md \
        sapien=experiments/paper-study/towel/sapien:experiments/paper-study/towel/sapien/trials

Each NAME=REPORT_DIR:TRIALS_DIR names an engine (or a family), the folder `flatten.report`
wrote (report.csv, paired.csv) and the trials it read (for the initial R per operator and the
endings: run_study.sh keeps their results.json in REPORT_DIR/trials). NAME's tables replace
what lies between `<!-- tables:NAME:begin -->` and `<!-- tables:NAME:end -->` in the README,
so each engine's tables are rebuilt on their own, when its study has run.
"""

from __future__ import annotations

import csv
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from flatten.report.results import find_results, load_trial, stop_kind

# The paper's real-robot result: average steps, easy / hard tasks (its Table I).
PAPER = {"random": (7.00, 9.36), "heuristic": (5.80, 9.50), "proposed": (7.00, 8.75), "human": (4.50, 6.45)}
def markers(name: str) -> tuple[str, str]:
    return f"<!-- tables:{name}:begin -->", f"<!-- tables:{name}:end -->"


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def _ci(mean: str, ci: str, digits: int = 2) -> str:
    if mean in ("", "None"):
        return "–"
    return f"{float(mean):.{digits}f}" + ("" if ci in ("", "None", "nan") else f" ± {float(ci):.{digits}f}")


def method_table(name: str, report: Path) -> list[str]:
    out = [f"**{name}** (`{report}/report.csv`): steps to R > 0.99 (mean ± 95 % half-width; a trial never "
           "flat counts 20), success at 0.99 and at 0.92 (gym-cloth's threshold), steps to R > 0.92.", "",
           "| method | trials (easy / hard) | steps easy | steps hard | paper easy / hard | success R > 0.99 | "
           "success R > 0.92 | steps to R > 0.92 | final R |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in _rows(report / "report.csv"):
        if r["group"] != "method":
            continue
        paper = PAPER.get(r["method"])
        out.append(f"| {r['method']} | {r['trials']} ({r['easy']} / {r['hard']}) | "
                   f"{_ci(r['easy_steps_mean'], r['easy_steps_ci95'])} | {_ci(r['hard_steps_mean'], r['hard_steps_ci95'])} | "
                   f"{f'{paper[0]:.2f} / {paper[1]:.2f}' if paper else '–'} | {float(r['success_rate']):.0%} | "
                   f"{float(r['success_rate_92']):.0%} | {_ci(r['steps_92_mean'], r['steps_92_ci95'])} | "
                   f"{float(r['final_R_mean']):.3f} |")
    return out


def whole_cloth_table(name: str, report: Path) -> list[str]:
    """What the camera's view did to R, where the report has it (simulated trials recording
    `cloth_in_view`)."""
    rows = [r for r in _rows(report / "report.csv") if r["group"] == "method" and r.get("view_trials") not in (None, "", "0")]
    if not rows:
        return []
    out = [f"**{name}**, the whole towel: R / the share of the towel inside the camera's image (what a camera seeing "
           "the whole table would have measured), the share of trials it got above 0.99 and the steps until it first "
           "did (never counts 20; easy / hard as in the table above); the final share in view; the towel's own area "
           "seen from above over its flat area (mesh R).", "",
           "| method | trials | flat, whole towel in view | steps easy | steps hard | paper easy / hard | "
           "final R / share in view | final R, camera | final share in view | final mesh R |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        paper = PAPER.get(r["method"])
        out.append(f"| {r['method']} | {r['view_trials']} | {float(r['success_rate_unbounded']):.0%} | "
                   f"{_ci(r['easy_steps_unbounded_mean'], r['easy_steps_unbounded_ci95'])} | "
                   f"{_ci(r['hard_steps_unbounded_mean'], r['hard_steps_unbounded_ci95'])} | "
                   f"{f'{paper[0]:.2f} / {paper[1]:.2f}' if paper else '–'} | "
                   f"{float(r['final_unbounded_R_mean']):.3f} | {float(r['final_R_mean']):.3f} | "
                   f"{float(r['final_in_view_mean']):.3f} | {float(r['final_cloth_R_mean']):.3f} |")
    return out


def paired_table(name: str, report: Path) -> list[str]:
    out = [f"**{name}**, paired over the same wrinkled towels (`paired.csv`): a - b, mean ± 95 % half-width.", "",
           "| a | b | tasks | steps a - b | final R a - b | a fewer | b fewer |", "|---|---|---:|---:|---:|---:|---:|"]
    for r in _rows(report / "paired.csv"):
        out.append(f"| {r['method_a']} | {r['method_b']} | {r['tasks']} | {_ci(r['steps_diff_mean'], r['steps_diff_ci95'])} | "
                   f"{_ci(r['final_R_diff_mean'], r['final_R_diff_ci95'], 3)} | {r['a_fewer_steps']} | {r['b_fewer_steps']} |")
    return out


def trial_tables(name: str, trials_dir: Path) -> list[str]:
    trials = [load_trial(p) for p in find_results([trials_dir])]
    initial: dict[str, dict[tuple[int, int | None], float]] = defaultdict(dict)
    endings: dict[str, Counter] = defaultdict(Counter)
    for t in trials:
        if t.relative_coverage:
            initial[t.operator][(t.trial, t.seed)] = t.relative_coverage[0]  # one task, whatever the method
        endings[t.method][stop_kind(t.stop_reason)] += 1
    out = [f"**{name}**: initial R per operator (one value a task), and how the trials ended.", "",
           "| operator | tasks | initial R median | min | max |", "|---|---:|---:|---:|---:|"]
    for op in sorted(initial):
        r0 = np.array(list(initial[op].values()))
        out.append(f"| {op} | {len(r0)} | {np.median(r0):.3f} | {r0.min():.3f} | {r0.max():.3f} |")
    kinds = sorted({k for c in endings.values() for k in c})
    out += ["", "| method | " + " | ".join(kinds) + " |", "|---|" + "---:|" * len(kinds)]
    for method in sorted(endings):
        out.append(f"| {method} | " + " | ".join(str(endings[method][k]) for k in kinds) + " |")
    return out


def main(argv: list[str]) -> None:
    if len(argv) < 2 or any("=" not in a or ":" not in a for a in argv[1:]):
        sys.exit("usage: readme_tables.py README.md NAME=REPORT_DIR:TRIALS_DIR [...]")
    readme = Path(argv[0])
    text = readme.read_text()
    for arg in argv[1:]:
        name, dirs = arg.split("=", 1)
        report, trials = (Path(d) for d in dirs.split(":", 1))
        begin, end = markers(name)
        if begin not in text or end not in text:
            sys.exit(f"error: {readme} has no {begin} ... {end} block to fill")
        if not (report / "report.csv").is_file() or not trials.is_dir():
            sys.exit(f"error: {report}/report.csv or {trials} not found; run flatten.report (run_study.sh) first")
        blocks: list[str] = []
        for part in (method_table(name, report), whole_cloth_table(name, report), paired_table(name, report),
                     trial_tables(name, trials)):
            if part:
                blocks += part + [""]
        head, rest = text.split(begin, 1)
        text = head + begin + "\n" + "\n".join(blocks) + end + rest.split(end, 1)[1]
    readme.write_text(text)


if __name__ == "__main__":
    main(sys.argv[1:])
