"""The report's tables: rows per method, per operator and per both (report.csv), the paired
comparisons (paired.csv), and report.md with its sections (provenance, the whole cloth in
simulation, how the trials ended, paired by task)."""

from __future__ import annotations

import csv
import io
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from flatten.report.results import GYM_CLOTH_THRESHOLD, LoadedTrial, stop_kind
from flatten.report.stats import summarize

CSV_COLUMNS = ("group", "method", "operator", "trials", "easy", "hard", "easy_steps_mean", "easy_steps_std",
               "easy_steps_ci95", "hard_steps_mean", "hard_steps_std", "hard_steps_ci95", "steps_mean", "steps_std",
               "steps_ci95", "steps_92_mean", "steps_92_std", "steps_92_ci95", "success_rate", "success_rate_92",
               "final_R_mean", "excluded", "cloth_trials", "final_cloth_R_mean", "view_trials",
               "final_in_view_mean", "success_rate_unbounded", "steps_unbounded_mean", "steps_unbounded_ci95",
               "easy_steps_unbounded_mean", "easy_steps_unbounded_ci95", "hard_steps_unbounded_mean",
               "hard_steps_unbounded_ci95", "final_unbounded_R_mean")
PAIRED_COLUMNS = ("method_a", "method_b", "tasks", "steps_diff_mean", "steps_diff_ci95", "final_R_diff_mean",
                  "final_R_diff_ci95", "a_fewer_steps", "b_fewer_steps")


def table(trials: list[LoadedTrial]) -> list[dict[str, Any]]:
    """Rows for the three groupings: by method, by operator, by method and operator."""
    rows: list[dict[str, Any]] = []
    methods = sorted({t.method for t in trials})
    operators = sorted({t.operator for t in trials})
    for m in methods:
        rows.append({"group": "method", "method": m, "operator": "all"} | summarize([t for t in trials if t.method == m]))
    for o in operators:
        rows.append({"group": "operator", "method": "all", "operator": o} | summarize([t for t in trials if t.operator == o]))
    for m in methods:
        for o in operators:
            subset = [t for t in trials if t.method == m and t.operator == o]
            if subset:
                rows.append({"group": "method+operator", "method": m, "operator": o} | summarize(subset))
    return rows


def _csv_value(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


def to_csv(rows: list[dict[str, Any]], columns: Sequence[str] = CSV_COLUMNS) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _csv_value(r[k]) for k in columns})
    return buf.getvalue()


def _md(v: Any, digits: int = 2) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _with_ci(mean: float | None, ci: float | None, digits: int = 2) -> str:
    return _md(mean, digits) + (f" ± {_md(ci, digits)}" if ci is not None else "")


def whole_cloth_markdown(rows: list[dict[str, Any]]) -> list[str]:
    """What the camera's view did to R (simulation only): a cloth flat on the table but partly
    out of view counts as wrinkled by the camera, flat by R / the share of it in view."""
    shown = [r for r in rows if r["group"] == "method" and r["view_trials"]]
    if not shown:
        return []
    lines = ["", "## The whole cloth (simulation)", "",
             ("The simulator knows the whole cloth: the share of it inside the camera's image (projected as the camera "
              "draws it), and its own area seen from above over its flat area (mesh R, in view or not). R / share in view "
              "is the R a camera seeing the whole table would have measured; flat by it: the first capture at which it "
              "exceeded 0.99, where that camera would have stopped the trial (the same drags up to then; never: the "
              "protocol's maximum)."), "",
             "| method | trials | flat, whole cloth in view | steps (easy) | steps (hard) | steps | "
             "final R / share in view | final R, camera | final share in view | final mesh R |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in shown:
        lines.append(f"| {r['method']} | {r['view_trials']} | {100 * r['success_rate_unbounded']:.0f} % | "
                     f"{_with_ci(r['easy_steps_unbounded_mean'], r['easy_steps_unbounded_ci95'])} | "
                     f"{_with_ci(r['hard_steps_unbounded_mean'], r['hard_steps_unbounded_ci95'])} | "
                     f"{_with_ci(r['steps_unbounded_mean'], r['steps_unbounded_ci95'])} | "
                     f"{_md(r['final_unbounded_R_mean'], 3)} | {_md(r['final_R_mean'], 3)} | "
                     f"{_md(r['final_in_view_mean'], 3)} | {_md(r['final_cloth_R_mean'], 3)} |")
    return lines


def endings_markdown(trials: list[LoadedTrial]) -> list[str]:
    methods = sorted({t.method for t in trials})
    kinds = sorted({stop_kind(t.stop_reason) for t in trials}, key=lambda k: (k != "flat", k))
    lines = ["", "## How the trials ended", "", "Trials per method by the kind of `stop_reason` (the excluded ones too).", "",
             "| method | " + " | ".join(kinds) + " |", "|---|" + "---:|" * len(kinds)]
    for m in methods:
        counts = [sum(1 for t in trials if t.method == m and stop_kind(t.stop_reason) == k) for k in kinds]
        lines.append(f"| {m} | " + " | ".join(str(c) for c in counts) + " |")
    return lines


def origins(trials: list[LoadedTrial]) -> list[tuple[str, int]]:
    """(commit label, trials) for every distinct provenance, the most trials first."""
    return sorted(Counter(t.origin for t in trials).items(), key=lambda kv: (-kv[1], kv[0]))


def provenance_warning(trials: list[LoadedTrial]) -> str | None:
    """A line when the trials did not all run from one clean commit (unknown counts as one more
    commit beside known ones); None when they did, or when none says."""
    commits = {t.commit for t in trials}
    dirty = sum(1 for t in trials if t.dirty)
    parts = []
    if len(commits) > 1:
        parts.append(f"from {len(commits)} commits ({', '.join(f'{o} x{n}' for o, n in origins(trials))})")
    if dirty:
        parts.append(f"{dirty} from a tree with uncommitted changes")
    if not parts:
        return None
    return f"warning: trials {' and '.join(parts)}: they may not have run the same code"


def view_warning(trials: list[LoadedTrial]) -> str | None:
    """A line when the trials' cameras did not all look the same way (protocol.view), else None."""
    views = Counter(t.view for t in trials)
    if len(views) < 2:
        return None
    return (f"warning: trials with different camera views ({', '.join(f'{v} x{n}' for v, n in sorted(views.items()))}): "
            "a fixed view counts cloth that slid out of it as lost coverage, a following one does not")


def provenance_markdown(trials: list[LoadedTrial]) -> list[str]:
    lines = ["", "## Provenance", "", "The commit each trial ran from (results.json's `provenance`; +dirty: with "
             "uncommitted changes to tracked files).", "", "| commit | trials |", "|---|---:|"]
    lines += [f"| {o} | {n} |" for o, n in origins(trials)]
    views = Counter(t.view for t in trials)
    lines += ["", "The camera's view (`protocol.view`; results older than it ran with a fixed one): "
              + ", ".join(f"{v} x{n}" for v, n in sorted(views.items())) + "."]
    for warning in (provenance_warning(trials), view_warning(trials)):
        if warning:
            lines += ["", f"**{warning}**"]
    return lines


def paired_markdown(paired: list[dict[str, Any]]) -> list[str]:
    if not paired:
        return []
    lines = ["", "## Paired by task", "",
             ("Each pair of methods over the tasks both ran (the same wrinkled cloth): mean difference a - b "
              "± half-width of its 95 % interval (Student's t on the paired differences; an interval that "
              "excludes 0 is a difference the tasks' spread does not explain); fewer steps: on how many tasks "
              "each needed fewer (counted) steps, the rest tie."), "",
             "| a | b | tasks | steps a - b | final R a - b | a fewer steps | b fewer steps |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for r in paired:
        lines.append(f"| {r['method_a']} | {r['method_b']} | {r['tasks']} | "
                     f"{_with_ci(r['steps_diff_mean'], r['steps_diff_ci95'])} | "
                     f"{_with_ci(r['final_R_diff_mean'], r['final_R_diff_ci95'], 3)} | "
                     f"{r['a_fewer_steps']} | {r['b_fewer_steps']} |")
    return lines


def to_markdown(rows: list[dict[str, Any]], trials: list[LoadedTrial], bad: list[tuple[Path, str]], cut: float | None,
                sources: Sequence[Path], paired: list[dict[str, Any]]) -> str:
    kept = [t for t in trials if not t.excluded]
    lines = ["# Flattening report", ""]
    lines.append(f"{len(trials)} trials from {', '.join(str(s) for s in sources)}"
                 + (f" ({len(trials) - len(kept)} excluded: unstable simulation)" if len(kept) < len(trials) else "")
                 + (f"; {len(bad)} file(s) left out (see the warnings)" if bad else "") + ".")
    if cut is not None:
        lines.append(f"Easy / hard: 2-means on the initial relative coverage R0 of all {len(kept)} trials; "
                     f"easy when R0 > {cut:.4f}.")
    else:
        lines.append("Easy / hard: all trials fall into one cluster (easy).")
    lines.append("Steps: press-and-drags until R > 0.99 or the protocol's maximum (a trial that never got flat "
                 "counts its maximum); mean ± half-width of the 95 % confidence interval of the mean (Student's t); "
                 "sd: sample standard deviation.")
    lines.append(f"R > {GYM_CLOTH_THRESHOLD} (gym-cloth's threshold): the first step at which R exceeded it (0: "
                 "already at the wrinkled state; the protocol's maximum when never), and the share of trials that "
                 "got there.")
    lines += provenance_markdown(trials)
    header = ("| {key} | trials | easy | hard | steps (easy) | steps (hard) | steps | steps sd | success "
              f"| steps (R > {GYM_CLOTH_THRESHOLD}) | success (R > {GYM_CLOTH_THRESHOLD}) | final R |\n"
              "|{sep}---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for group, title, keys in (("method", "By method", ("method",)), ("operator", "By operator", ("operator",)),
                               ("method+operator", "By method and operator", ("method", "operator"))):
        lines += ["", f"## {title}", ""]
        lines.append(header.format(key=" | ".join(keys), sep="---|" * (len(keys) - 1)))
        for r in rows:
            if r["group"] != group:
                continue
            name = " | ".join(str(r[k]) for k in keys)
            easy_steps, hard_steps, all_steps, steps_92 = (_with_ci(r[f"{k}_mean"], r[f"{k}_ci95"])
                                                           for k in ("easy_steps", "hard_steps", "steps", "steps_92"))
            success, success_92 = (f"{100 * r[k]:.0f} %" if r[k] is not None else "–"
                                   for k in ("success_rate", "success_rate_92"))
            lines.append(f"| {name} | {r['trials']} | {r['easy']} | {r['hard']} | {easy_steps} | {hard_steps} | "
                         f"{all_steps} | {_md(r['steps_std'])} | {success} | {steps_92} | {success_92} | "
                         f"{_md(r['final_R_mean'], 3)} |")
    lines += whole_cloth_markdown(rows)
    lines += endings_markdown(trials)
    lines += paired_markdown(paired)
    lines += ["", "![steps](steps_histogram.png)", "", "![coverage](coverage_per_step.png)", ""]
    return "\n".join(lines)


def aligned(headers: Sequence[str], rows: Sequence[Sequence[Any]], numeric: Sequence[bool] | None = None) -> str:
    """A Markdown table padded into columns, for a terminal (and a .md file alike): numeric
    columns right-aligned."""
    cells = [[str(h) for h in headers]] + [[_md(v) if isinstance(v, float) else str(v) for v in r] for r in rows]
    numeric = list(numeric) if numeric is not None else [False] * len(headers)
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]

    def line(r: list[str]) -> str:
        return "| " + " | ".join(c.rjust(w) if num else c.ljust(w) for c, w, num in zip(r, widths, numeric)) + " |"

    rule = "|" + "|".join(("-" * (w + 1) + ":") if num else ("-" * (w + 2)) for w, num in zip(widths, numeric)) + "|"
    return "\n".join([line(cells[0]), rule] + [line(r) for r in cells[1:]])


def terminal_table(rows: list[dict[str, Any]]) -> str:
    """The paper's table, per method: the trials, the success rate, and the mean steps (± the
    95 % interval) on the easy tasks, the hard ones and all (a trial that never got flat counts
    the protocol's maximum), and the mean final R (and the trials excluded, where there are);
    report.md has the rest."""
    shown = [r for r in rows if r["group"] == "method"]
    excluded = any(r["excluded"] for r in shown)
    body = []
    for r in shown:
        success = f"{100 * r['success_rate']:.0f} %" if r["success_rate"] is not None else "–"
        body.append([r["method"], r["trials"], success, r["easy"],
                     _with_ci(r["easy_steps_mean"], r["easy_steps_ci95"], 1), r["hard"],
                     _with_ci(r["hard_steps_mean"], r["hard_steps_ci95"], 1),
                     _with_ci(r["steps_mean"], r["steps_ci95"], 1), _md(r["final_R_mean"], 4)]
                    + ([r["excluded"]] if excluded else []))
    headers = ["method", "trials", "success", "easy", "steps (easy)", "hard", "steps (hard)", "steps (all)", "final R"]
    return aligned(headers + (["excluded"] if excluded else []), body, [False] + [True] * (len(headers) - 1 + excluded))
