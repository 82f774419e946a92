"""Writes the speed tables from the trial bench's JSON lines, so no figure there is typed:

    .venv/bin/python experiments/speed/speed_table.py --current experiments/speed/README.md experiments/speed/*.jsonl
    .venv/bin/python experiments/speed/speed_table.py experiments/speed/history.md experiments/speed/*.jsonl

Each file is the output of one `python -m flatten.bench trial ...` (its last line the trial's
summary with the commit it ran). The table replaces what lies between `<!-- speed:begin -->`
and `<!-- speed:end -->`: one column a file, seconds a stage, then the trial's figures; the
columns go SAPIEN first, then PyBullet, each in the order of their commits (git's commit time),
headed by engine and commit. `--current` keeps each engine's newest column only, headed by the
engine's name: the README says what holds now, its history.md when each column was measured.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from flatten.benchmarks.stage_clock import STAGES

BEGIN, END = "<!-- speed:begin -->", "<!-- speed:end -->"


def load(path: Path) -> tuple[dict[str, float], dict]:
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.startswith("{")]
    stages = {r["stage"]: r["wall_s"] for r in rows if "stage" in r}
    summary = next(r for r in rows if "stage" not in r)
    return stages, summary


def commit_time(commit: str | None) -> int:
    """Seconds since the epoch of `commit` in this repository (0 where git does not know it)."""
    if not commit:
        return 0
    done = subprocess.run(["git", "log", "-1", "--format=%ct", commit], capture_output=True, text=True)
    return int(done.stdout.strip()) if done.returncode == 0 and done.stdout.strip() else 0


def column(summary: dict, current: bool) -> str:
    """A column's head: the engine and the commit it ran (a + for uncommitted changes), or in the
    current table the engine alone."""
    if current:
        return summary["backend"] + (" (uncommitted changes)" if summary.get("dirty") else "")
    return f"{summary['backend']} {summary['commit'][:7] if summary.get('commit') else '?'}{'+' if summary.get('dirty') else ''}"


def table(paths: list[Path], current: bool = False) -> list[str]:
    runs = [(p, *load(p)) for p in paths]
    runs.sort(key=lambda run: (run[2]["backend"] != "sapien", commit_time(run[2].get("commit"))))
    if current:  # each engine's newest run (the last of its commits, as sorted above)
        runs = list({run[2]["backend"]: run for run in runs}.values())
    head = "| stage (s, one core) | " + " | ".join(column(s, current) for _, _, s in runs) + " |"
    files = ("the newest `BACKEND-COMMIT.jsonl` of each engine in `experiments/speed/`" if current
             else "files in `experiments/speed/`")
    out = [f"Trial bench, `{runs[0][2]['method']}` `{runs[0][2]['operator']}` trial {runs[0][2]['trial']}, "
           f"`protocol.stop_at_flat=false` ({files}):", "", head,
           "|---|" + "---:|" * len(runs)]
    for stage in STAGES:
        if any(stage in st for _, st, _ in runs):
            out.append(f"| {stage} | " + " | ".join(f"{st.get(stage, 0.0):.1f}" for _, st, _ in runs) + " |")
    for label, key in (("trial wall time", "wall_s"), ("drags", "steps"), ("wall s a drag", "per_step_s")):
        out.append(f"| **{label}** | " + " | ".join(f"**{s[key]}**" for _, _, s in runs) + " |")
    out.append("| ended | " + " | ".join(s["stop_reason"].split(":")[0] for _, _, s in runs) + " |")
    return out


def main(argv: list[str]) -> None:
    current = argv[:1] == ["--current"]
    argv = argv[1:] if current else argv
    if len(argv) < 2:
        sys.exit("usage: speed_table.py [--current] README.md BENCH.jsonl [...]")
    readme = Path(argv[0])
    text = readme.read_text()
    if BEGIN not in text or END not in text:
        sys.exit(f"error: {readme} has no {BEGIN} ... {END} block to fill")
    head, rest = text.split(BEGIN, 1)
    lines = table([Path(p) for p in argv[1:]], current)
    readme.write_text(head + BEGIN + "\n" + "\n".join(lines) + "\n" + END + rest.split(END, 1)[1])


if __name__ == "__main__":
    main(sys.argv[1:])
