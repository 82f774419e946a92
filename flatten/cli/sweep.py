"""A sweep's table at its end (`-m`): method x operator (x backend and protocol where the sweep
has several): trials, how many got flat, the mean steps and the mean final R, printed on
stdout and written beside the sweep as summary.md and summary.csv.

A Hydra callback (conf/config.yaml `hydra.callbacks`). Each job, in whatever process the
launcher runs it (joblib's are others), adds its output folder to the sweep's `jobs.txt`;
the end reads those folders' results.json, so the table is of this sweep's jobs, those it
skipped as complete included, not of every trial under the sweep's folder.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig

from flatten.report.table import aligned

JOBS = "jobs.txt"  # the output folders of the sweep's jobs, one a line, in the order they ended


class SweepSummary(Callback):
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        sweep = Path(str(config.hydra.sweep.dir))
        sweep.mkdir(parents=True, exist_ok=True)
        (sweep / JOBS).write_text("")

    def on_job_end(self, config: DictConfig, job_return: Any = None, **kwargs: Any) -> None:
        if config.hydra.mode != RunMode.MULTIRUN:
            return
        sweep = Path(str(config.hydra.sweep.dir))
        with open(sweep / JOBS, "a") as f:  # (one short line, appended whole: jobs end side by side)
            f.write(str(config.hydra.runtime.output_dir) + "\n")

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep = Path(str(config.hydra.sweep.dir))
        try:
            jobs = [Path(line) for line in (sweep / JOBS).read_text().splitlines() if line.strip()]
        except OSError:
            return
        if not jobs:
            return
        text, table = summarize_jobs(jobs)
        (sweep / "summary.md").write_text(f"# Sweep summary\n\n{text}\n")
        (sweep / "summary.csv").write_text(to_csv(table))
        print(f"\n{text}\n(written to {sweep / 'summary.md'} and summary.csv)", flush=True)


COLUMNS = ("backend", "protocol", "method", "operator", "trials", "flat", "mean_steps", "mean_final_R")


def summarize_jobs(jobs: list[Path]) -> tuple[str, list[dict[str, Any]]]:
    """The table's text (Markdown, padded: a terminal reads it as well) and its rows, from the
    jobs' results.json; those without a complete one are named under the table."""
    groups: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    missing: list[str] = []
    for job in dict.fromkeys(jobs):
        try:
            record = json.loads((job / "results.json").read_text())
        except (OSError, ValueError):
            missing.append(f"{job} (no results.json)")
            continue
        if not isinstance(record, dict) or record.get("complete") is not True:
            missing.append(f"{job} ({record.get('stop_reason') if isinstance(record, dict) else 'not a record'})")
            continue
        protocol = str((record.get("config") or {}).get("protocol", {}).get("name", record.get("protocol", "")))
        key = (str(record.get("backend")), protocol, str(record.get("method")), str(record.get("operator")))
        groups.setdefault(key, []).append(record)
    table = []
    for (backend, protocol, method, operator), records in sorted(groups.items()):
        finals = [r["relative_coverage"][-1] for r in records if r.get("relative_coverage")]
        table.append({"backend": backend, "protocol": protocol, "method": method, "operator": operator,
                      "trials": len(records), "flat": sum(bool(r.get("success")) for r in records),
                      "mean_steps": sum(int(r.get("steps", 0)) for r in records) / len(records),
                      "mean_final_R": sum(finals) / len(finals) if finals else math.nan})
    shown = [c for c in COLUMNS if c not in ("backend", "protocol") or len({r[c] for r in table}) > 1]
    headers = {"mean_steps": "mean steps", "mean_final_R": "final R (mean)"}
    body = [[f"{r[c]:.1f}" if c == "mean_steps" else f"{r[c]:.4f}" if c == "mean_final_R" else r[c] for c in shown]
            for r in table]
    text = aligned([headers.get(c, c) for c in shown], body, [c in ("trials", "flat", "mean_steps", "mean_final_R")
                                                              for c in shown]) if table else ""
    if missing:
        text += ("\n\n" if text else "") + f"{len(missing)} job(s) without a complete results.json: " + "; ".join(missing)
    return text, table


def to_csv(table: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in table:
        writer.writerow({k: f"{v:.6g}" if isinstance(v, float) else v for k, v in row.items()})
    return buf.getvalue()
