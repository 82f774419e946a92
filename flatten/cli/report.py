"""`python -m flatten.report DIR... [out=DIR]`: the paper's comparison over a sweep.

Reads every `results.json` under the DIRs, prints on a terminal the paper's table (per method:
the trials, the success rate, the mean steps on the easy tasks, the hard ones and all, the mean
final R) and writes, into `out` (default: the first DIR):

- `report.md` and `report.csv`: per method (then per operator, then per method and
  operator) the number of easy and hard tasks, the average steps on each (with the 95 %
  confidence interval of the mean; a trial that never got flat counts the protocol's maximum),
  the average and standard deviation of the steps, the success rate and the mean final R. Easy and hard are
  the paper's split: 2-means on the initial relative coverage R0 of all trials read
  (`flatten.metrics.classify_difficulty`), so one task has the same label for every method.
  Beside the paper's R > 0.99, the same for gym-cloth's R > 0.92: the steps until R first
  exceeded 0.92 (the protocol's maximum when it never did) and the share of trials that got there.
- a section of `report.md` naming the commits the trials ran from (results.json's `provenance`;
  "unknown (no provenance)" for older results), and a warning, also on stderr, when they are
  more than one or a tree had uncommitted changes.
- `paired.csv` (and a section of `report.md`): each pair of methods over the tasks both ran
  (same backend, operator, trial and seed, so the same wrinkled cloth): the mean difference in
  counted steps and in final R with its 95 % interval, and on how many tasks each needed fewer
  steps. Pairing removes the task-to-task spread that dominates the per-method intervals.
- from simulated trials (results.json's `cloth_in_view` and `cloth_relative_coverage`), a
  section of `report.md` on what the camera's view did to R: R / the share of the cloth in
  view (what a camera seeing the whole table would have measured), how often and in how many
  steps it got above 0.99, the final share in view and the whole cloth's own R (a cloth that
  slid partly out of the view is flat by the one and wrinkled by the camera).
- a table of how each method's trials ended (the kind of `stop_reason`: flat, max_steps,
  unreachable, ..., excluded ones included), in `report.md`.
- `steps_histogram.png`: how many steps each method needed (trials that never got flat in
  their own bar), and `coverage_per_step.png`: the mean R after each step with its spread
  (a trial that stopped keeps its last R), and dotted, the mean of R / the share of the cloth
  in view where the trials have it.

Trials stopped by an unstable simulation or a hardware fault (`stop_reason` sim_unstable: ...,
hardware: ...) or a view that was not of the cloth (bad_view: ...) say nothing about the
method: they are counted as `excluded` and left out of every figure. A trial stopped by
Ctrl-C or SIGTERM (interrupted: ...) is not complete (`complete: false`; the same sweep run
again redoes it). A file that cannot be read, is not a complete trial, or lacks a field is
named in a warning and left out; the exit code is then 2 (after writing the report from the
rest). No results at all: one line, exit 2.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from flatten.cli.args import exit_with_help, help_requested, parse_overrides
from flatten.errors import UsageError, fail
from flatten.report.table import terminal_table
from flatten.report.write import write_report

USAGE = "usage: python -m flatten.report DIR... [out=DIR]"


def main(argv: list[str]) -> dict[str, Any]:
    """Write the report of the trials under the folders `argv` names; what the summary line says
    (bad_files: how many results.json were left out). A user's mistake is a UsageError."""
    return report(argv)[0]


def report(argv: list[str]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """`main`'s summary, and the report's rows (flatten/report/table.py `table`)."""
    positional, options = parse_overrides(argv)
    unknown = sorted(set(options) - {"out"})
    if unknown:
        raise UsageError(f"unknown option {unknown[0]}; {USAGE}")
    if not positional:
        raise UsageError(USAGE)
    dirs = [Path(p) for p in positional]
    for d in dirs:
        if not d.exists():
            raise UsageError(f"{d} not found")
    out = Path(str(options.get("out") or dirs[0]))
    rows, bad = write_report(dirs, out, warn=lambda msg: print(msg, file=sys.stderr))
    return ({"trials": sum(r["trials"] + r["excluded"] for r in rows if r["group"] == "method"),
             "methods": [r["method"] for r in rows if r["group"] == "method"], "bad_files": len(bad),
             "report": str(out / "report.md")}, rows)


def command() -> None:
    """`python -m flatten.report`: on a terminal the paper's table (per method: trials, success,
    steps on the easy and the hard tasks), then the summary as JSON on stdout (only the JSON
    line where stdout is a pipe or a file: a program reads it); a user's mistake as one line;
    exit code 2 when a results.json was left out (the report is written from the rest)."""
    if help_requested(sys.argv[1:]):
        exit_with_help(__doc__)
    try:
        summary, rows = report(sys.argv[1:])
    except UsageError as err:
        fail(str(err))
    if sys.stdout.isatty():
        print(terminal_table(rows) + f"\n(report.md has the rest: {summary['report']})\n", flush=True)
    print(json.dumps(summary), flush=True)
    if summary["bad_files"]:
        raise SystemExit(2)


if __name__ == "__main__":
    command()
