"""A report's files from the results.json under some folders (what `python -m flatten.report`
writes, flatten/cli/report.py): report.csv, paired.csv, report.md and the two figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from flatten.errors import UsageError
from flatten.report.figures import plot_coverage, plot_steps_histogram
from flatten.report.results import label_difficulty, load_all
from flatten.report.stats import paired_table
from flatten.report.table import PAIRED_COLUMNS, provenance_warning, table, to_csv, to_markdown, view_warning


def write_report(dirs: Sequence[Path], out: Path, warn=None) -> tuple[list[dict[str, Any]], list[tuple[Path, str]]]:
    trials, bad = load_all(dirs, warn)
    if not trials:
        where = ", ".join(str(d) for d in dirs)
        if bad:
            raise UsageError(f"no readable results.json under {where} ({len(bad)} bad file(s), first: {bad[0][0]}: {bad[0][1]})")
        raise UsageError(f"no results.json under {where}")
    for mixed in (provenance_warning(trials), view_warning(trials)):
        if mixed and warn is not None:
            warn(mixed)
    cut = label_difficulty(trials)
    rows, paired = table(trials), paired_table(trials)
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.csv").write_text(to_csv(rows))
    (out / "paired.csv").write_text(to_csv(paired, PAIRED_COLUMNS))
    (out / "report.md").write_text(to_markdown(rows, trials, bad, cut, dirs, paired))
    plot_steps_histogram(trials, out / "steps_histogram.png")
    plot_coverage(trials, out / "coverage_per_step.png")
    return rows, bad
