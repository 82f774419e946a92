"""`python -m flatten.report DIR... [out=DIR]`: the paper's comparison over a sweep.

Reads every `results.json` under the DIRs and writes, into `out` (default: the first DIR):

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

Trials stopped by an unstable simulation, a hardware fault or Ctrl-C (`stop_reason`
sim_unstable: ..., hardware: ..., interrupted: ...) or a view that was not of the cloth
(bad_view: ...) say nothing
about the method: they are counted as `excluded` and left out of every figure. A file that
cannot be read, is not a complete trial, or lacks a field is named in a warning and left
out; the exit code is then 2 (after writing the report from the rest). No results at all:
one line, exit 2.
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flatten.cli.args import parse_overrides
from flatten.errors import UsageError, fail
from flatten.metrics import FLAT_THRESHOLD, classify_difficulty

USAGE = "usage: python -m flatten.report DIR... [out=DIR]"
REQUIRED = ("method", "operator", "trial", "steps", "success", "stop_reason", "relative_coverage")
CSV_COLUMNS = ("group", "method", "operator", "trials", "easy", "hard", "easy_steps_mean", "easy_steps_std",
               "easy_steps_ci95", "hard_steps_mean", "hard_steps_std", "hard_steps_ci95", "steps_mean", "steps_std",
               "steps_ci95", "steps_92_mean", "steps_92_std", "steps_92_ci95", "success_rate", "success_rate_92",
               "final_R_mean", "excluded", "cloth_trials", "final_cloth_R_mean", "view_trials",
               "final_in_view_mean", "success_rate_unbounded", "steps_unbounded_mean", "steps_unbounded_ci95",
               "easy_steps_unbounded_mean", "easy_steps_unbounded_ci95", "hard_steps_unbounded_mean",
               "hard_steps_unbounded_ci95", "final_unbounded_R_mean")
# gym-cloth's threshold, reported beside the paper's FLAT_THRESHOLD (0.99).
GYM_CLOTH_THRESHOLD = 0.92
PAIRED_COLUMNS = ("method_a", "method_b", "tasks", "steps_diff_mean", "steps_diff_ci95", "final_R_diff_mean",
                  "final_R_diff_ci95", "a_fewer_steps", "b_fewer_steps")


@dataclass
class Trial:
    path: Path
    method: str
    operator: str
    trial: int
    steps: int
    success: bool
    stop_reason: str
    relative_coverage: list[float]
    difficulty: str = ""
    max_steps: int | None = None  # the protocol's, from the stored config
    backend: str = ""
    seed: int | None = None
    has_provenance: bool = False  # results.json has `provenance` (older ones do not)
    commit: str | None = None
    dirty: bool | None = None
    view: str = "fixed"  # the protocol's camera view (protocol.view; results older than it: fixed)
    # the whole cloth's R at each capture (results.json's cloth_relative_coverage: a simulator's
    # mesh, in view or not) and the share of it in the camera's view (cloth_in_view); empty for a
    # real cell and for results older than the fields
    cloth_relative_coverage: list[float] = field(default_factory=list)
    cloth_in_view: list[float] = field(default_factory=list)

    @property
    def task(self) -> tuple[str, str, int, int | None]:
        """What makes two trials start from the same wrinkled cloth."""
        return self.backend, self.operator, self.trial, self.seed

    @property
    def counted_steps(self) -> int:
        """Steps to flat; a trial that never got flat (however it stopped: the maximum, the
        cloth pushed out of reach) counts the protocol's maximum, a lower bound on what it needed."""
        if self.success or self.max_steps is None:
            return self.steps
        return max(self.steps, self.max_steps)

    def first_above(self, threshold: float) -> int | None:
        """The first step k with relative_coverage[k] > threshold (0: the wrinkled state), or None."""
        return next((k for k, r in enumerate(self.relative_coverage) if r > threshold), None)

    @property
    def counted_steps_92(self) -> int:
        """Steps until R first exceeded 0.92; a trial that never got there counts as `counted_steps` does."""
        k = self.first_above(GYM_CLOTH_THRESHOLD)
        if k is not None:
            return k
        if self.max_steps is None:
            return self.steps
        return max(self.steps, self.max_steps)

    @property
    def success_92(self) -> bool:
        return self.first_above(GYM_CLOTH_THRESHOLD) is not None

    @property
    def unbounded_R(self) -> list[float]:
        """R / the share of the cloth in view, capture by capture: what a camera seeing the
        whole table would have measured (the same drags up to a stop; empty without the data;
        nan at a capture with no cloth in view at all)."""
        return [r / s if s > 0 else math.nan for r, s in zip(self.relative_coverage, self.cloth_in_view)]

    @property
    def flat_unbounded_at(self) -> int | None:
        """The first capture k at which unbounded_R > 0.99: where such a camera would have
        stopped the trial (the method's images after that would have differed); or None."""
        return next((k for k, r in enumerate(self.unbounded_R) if r > FLAT_THRESHOLD), None)

    @property
    def counted_steps_unbounded(self) -> int:
        """Steps until flat by unbounded_R; never: as `counted_steps` counts."""
        k = self.flat_unbounded_at
        if k is not None:
            return k
        return self.steps if self.max_steps is None else max(self.steps, self.max_steps)

    @property
    def origin(self) -> str:
        """The commit it ran from, short, for the report."""
        if not self.has_provenance:
            return "unknown (no provenance)"
        if self.commit is None:
            return "unknown (not a git checkout)"
        return self.commit[:7] + {True: "+dirty", False: "", None: " (dirty: unknown)"}[self.dirty]

    @property
    def initial_R(self) -> float:
        return self.relative_coverage[0]

    @property
    def final_R(self) -> float:
        return self.relative_coverage[-1]

    @property
    def excluded(self) -> bool:
        return self.stop_reason.startswith(("sim_unstable", "hardware", "interrupted", "bad_view"))


def load_trial(path: Path) -> Trial:
    """One results.json; ValueError naming what is wrong."""
    try:
        data = json.loads(path.read_text())
    except OSError as err:
        raise ValueError(f"cannot read it ({err.strerror or err})") from None
    except ValueError as err:
        raise ValueError(f"not valid JSON ({err})") from None
    if not isinstance(data, dict):
        raise ValueError("not a JSON object")
    if data.get("complete") is not True:
        raise ValueError("not a complete trial (no \"complete\": true)")
    missing = [k for k in REQUIRED if k not in data]
    if missing:
        raise ValueError(f"missing {', '.join(missing)}")
    rc = data["relative_coverage"]
    if not isinstance(rc, list) or not rc or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in rc):
        raise ValueError("relative_coverage is not a non-empty list of numbers")
    steps = data["steps"]
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 0:
        raise ValueError(f"steps is not a non-negative integer ({steps!r})")
    protocol = (data.get("config") or {}).get("protocol") or {}
    max_steps = protocol.get("max_steps") if isinstance(protocol, dict) else None
    view = protocol.get("view", "fixed") if isinstance(protocol, dict) else "fixed"
    whole, in_view = data.get("cloth_relative_coverage") or [], data.get("cloth_in_view") or []
    for key, values in (("cloth_relative_coverage", whole), ("cloth_in_view", in_view)):
        # (absent from older results and real cells)
        if not isinstance(values, list) or not all(isinstance(x, (int, float)) for x in values):
            raise ValueError(f"{key} is not a list of numbers")
    # a capture the simulator could not measure (a mesh past the camera, NaN): the trial stays
    # in every table but the whole-cloth one
    if not all(math.isfinite(x) for x in whole + in_view):
        whole, in_view = [], []
    provenance = data.get("provenance")  # (absent from older results: the trial stays, its commit unknown)
    prov = provenance if isinstance(provenance, dict) else {}
    commit, dirty = prov.get("commit"), prov.get("dirty")
    return Trial(path=path, method=str(data["method"]), operator=str(data["operator"]), trial=int(data["trial"]),
                 steps=steps, success=bool(data["success"]), stop_reason=str(data["stop_reason"]),
                 relative_coverage=[float(x) for x in rc],
                 max_steps=max_steps if isinstance(max_steps, int) and not isinstance(max_steps, bool) else None,
                 backend=str(data.get("backend", "")),
                 seed=data["seed"] if isinstance(data.get("seed"), int) else None,
                 has_provenance=isinstance(provenance, dict), commit=commit if isinstance(commit, str) and commit else None,
                 dirty=dirty if isinstance(dirty, bool) else None, view=str(view),
                 cloth_relative_coverage=[float(x) for x in whole], cloth_in_view=[float(x) for x in in_view])


def find_results(dirs: Sequence[Path]) -> list[Path]:
    paths: list[Path] = []
    for d in dirs:
        if d.is_file():
            paths.append(d)
        else:
            paths += sorted(d.rglob("results.json"))
    return paths


def load_all(dirs: Sequence[Path], warn=None) -> tuple[list[Trial], list[tuple[Path, str]]]:
    trials, bad = [], []
    for path in find_results(dirs):
        try:
            trials.append(load_trial(path))
        except ValueError as err:
            bad.append((path, str(err)))
            if warn is not None:
                warn(f"warning: {path}: {err}; left out")
    return trials, bad


def label_difficulty(trials: list[Trial]) -> float | None:
    """Sets each kept trial's `difficulty`; returns the R0 cut (easy: R0 >= cut), or None
    when every trial is in one cluster."""
    kept = [t for t in trials if not t.excluded]
    if not kept:
        return None
    for t, label in zip(kept, classify_difficulty([t.initial_R for t in kept])):
        t.difficulty = label
    easy = [t.initial_R for t in kept if t.difficulty == "easy"]
    hard = [t.initial_R for t in kept if t.difficulty == "hard"]
    return (max(hard) + min(easy)) / 2 if easy and hard else None


def mean_or_none(xs: Sequence[float]) -> float | None:
    return float(np.mean(xs)) if len(xs) else None


def _std(xs: Sequence[float]) -> float | None:
    """Sample standard deviation (n - 1); None below two values."""
    return float(np.std(xs, ddof=1)) if len(xs) >= 2 else None


def ci95(xs: Sequence[float]) -> float | None:
    """Half-width of the 95 % confidence interval of the mean (Student's t); None below two values."""
    if len(xs) < 2:
        return None
    from scipy.stats import t

    return float(t.ppf(0.975, len(xs) - 1) * np.std(xs, ddof=1) / math.sqrt(len(xs)))


def summarize(trials: list[Trial]) -> dict[str, Any]:
    kept = [t for t in trials if not t.excluded]
    easy = [t.counted_steps for t in kept if t.difficulty == "easy"]
    hard = [t.counted_steps for t in kept if t.difficulty == "hard"]
    steps = [t.counted_steps for t in kept]
    steps_92 = [t.counted_steps_92 for t in kept]
    whole = [t for t in kept if t.cloth_relative_coverage]
    seen = [t for t in kept if t.unbounded_R and math.isfinite(t.unbounded_R[-1])]
    steps_unbounded = [t.counted_steps_unbounded for t in seen]
    easy_unbounded = [t.counted_steps_unbounded for t in seen if t.difficulty == "easy"]
    hard_unbounded = [t.counted_steps_unbounded for t in seen if t.difficulty == "hard"]
    return {
        "trials": len(kept), "easy": len(easy), "hard": len(hard),
        "easy_steps_mean": mean_or_none(easy), "easy_steps_std": _std(easy), "easy_steps_ci95": ci95(easy),
        "hard_steps_mean": mean_or_none(hard), "hard_steps_std": _std(hard), "hard_steps_ci95": ci95(hard),
        "steps_mean": mean_or_none(steps), "steps_std": _std(steps), "steps_ci95": ci95(steps),
        "steps_92_mean": mean_or_none(steps_92), "steps_92_std": _std(steps_92), "steps_92_ci95": ci95(steps_92),
        "success_rate": mean_or_none([float(t.success) for t in kept]),
        "success_rate_92": mean_or_none([float(t.success_92) for t in kept]),
        "final_R_mean": mean_or_none([t.final_R for t in kept]),
        "excluded": len(trials) - len(kept),
        "cloth_trials": len(whole), "final_cloth_R_mean": mean_or_none([t.cloth_relative_coverage[-1] for t in whole]),
        "view_trials": len(seen), "final_in_view_mean": mean_or_none([t.cloth_in_view[-1] for t in seen]),
        "success_rate_unbounded": mean_or_none([float(t.flat_unbounded_at is not None) for t in seen]),
        "steps_unbounded_mean": mean_or_none(steps_unbounded), "steps_unbounded_ci95": ci95(steps_unbounded),
        "easy_steps_unbounded_mean": mean_or_none(easy_unbounded), "easy_steps_unbounded_ci95": ci95(easy_unbounded),
        "hard_steps_unbounded_mean": mean_or_none(hard_unbounded), "hard_steps_unbounded_ci95": ci95(hard_unbounded),
        "final_unbounded_R_mean": mean_or_none([t.unbounded_R[-1] for t in seen]),
    }


def table(trials: list[Trial]) -> list[dict[str, Any]]:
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


def paired_table(trials: list[Trial]) -> list[dict[str, Any]]:
    """Each pair of methods (a, b) over the tasks both kept: differences a - b."""
    by_method: dict[str, dict[tuple, Trial]] = {}
    for t in trials:
        if not t.excluded:
            by_method.setdefault(t.method, {})[t.task] = t
    rows = []
    methods = sorted(by_method)
    for i, a in enumerate(methods):
        for b in methods[i + 1:]:
            shared = sorted(set(by_method[a]) & set(by_method[b]), key=str)
            if not shared:
                continue
            pairs = [(by_method[a][k], by_method[b][k]) for k in shared]
            steps = [float(ta.counted_steps - tb.counted_steps) for ta, tb in pairs]
            final = [ta.final_R - tb.final_R for ta, tb in pairs]
            rows.append({"method_a": a, "method_b": b, "tasks": len(pairs),
                         "steps_diff_mean": mean_or_none(steps), "steps_diff_ci95": ci95(steps),
                         "final_R_diff_mean": mean_or_none(final), "final_R_diff_ci95": ci95(final),
                         "a_fewer_steps": sum(d < 0 for d in steps), "b_fewer_steps": sum(d > 0 for d in steps)})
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


def stop_kind(stop_reason: str) -> str:
    """`unreachable: the drag's end ...` -> `unreachable`."""
    return stop_reason.split(":", 1)[0].strip() or "?"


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


def endings_markdown(trials: list[Trial]) -> list[str]:
    methods = sorted({t.method for t in trials})
    kinds = sorted({stop_kind(t.stop_reason) for t in trials}, key=lambda k: (k != "flat", k))
    lines = ["", "## How the trials ended", "", "Trials per method by the kind of `stop_reason` (the excluded ones too).", "",
             "| method | " + " | ".join(kinds) + " |", "|---|" + "---:|" * len(kinds)]
    for m in methods:
        counts = [sum(1 for t in trials if t.method == m and stop_kind(t.stop_reason) == k) for k in kinds]
        lines.append(f"| {m} | " + " | ".join(str(c) for c in counts) + " |")
    return lines


def origins(trials: list[Trial]) -> list[tuple[str, int]]:
    """(commit label, trials) for every distinct provenance, the most trials first."""
    return sorted(Counter(t.origin for t in trials).items(), key=lambda kv: (-kv[1], kv[0]))


def provenance_warning(trials: list[Trial]) -> str | None:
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


def view_warning(trials: list[Trial]) -> str | None:
    """A line when the trials' cameras did not all look the same way (protocol.view), else None."""
    views = Counter(t.view for t in trials)
    if len(views) < 2:
        return None
    return (f"warning: trials with different camera views ({', '.join(f'{v} x{n}' for v, n in sorted(views.items()))}): "
            "a fixed view counts cloth that slid out of it as lost coverage, a following one does not")


def provenance_markdown(trials: list[Trial]) -> list[str]:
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


def to_markdown(rows: list[dict[str, Any]], trials: list[Trial], bad: list[tuple[Path, str]], cut: float | None,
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


def plot_steps_histogram(trials: list[Trial], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kept = [t for t in trials if not t.excluded]
    methods = sorted({t.method for t in kept})
    top = max([t.steps for t in kept] + [1])
    bins = list(range(0, top + 1))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * (top + 2) * max(1, len(methods)) ** 0.5), 3.8), dpi=110)
    width = 0.8 / max(1, len(methods))
    for i, m in enumerate(methods):
        mine = [t for t in kept if t.method == m]
        counts = [sum(1 for t in mine if t.success and t.steps == b) for b in bins] + [sum(1 for t in mine if not t.success)]
        x = np.arange(len(bins) + 1) + (i - (len(methods) - 1) / 2) * width
        ax.bar(x, counts, width=width, label=m)
    ax.set_xticks(np.arange(len(bins) + 1), [str(b) for b in bins] + ["not flat"])
    ax.set_xlabel("steps to flatten (R > 0.99)")
    ax.set_ylabel("trials")
    ax.yaxis.get_major_locator().set_params(integer=True)  # type: ignore[call-arg]  # a linear axis's AutoLocator (a MaxNLocator) takes it
    ax.legend(frameon=False)
    ax.set_title("Steps required per method")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def coverage_curves(trials: list[Trial], unbounded: bool = False) -> dict[str, np.ndarray]:
    """Per method: (trials, steps + 1) relative coverage, the last value carried forward; with
    `unbounded`, R / the share of the cloth in view, of the trials that have it."""
    kept = [t for t in trials if not t.excluded and (t.unbounded_R or not unbounded)]
    series = {id(t): t.unbounded_R if unbounded else t.relative_coverage for t in kept}
    length = max([len(r) for r in series.values()] + [1])
    out = {}
    for m in sorted({t.method for t in kept}):
        rows = [series[id(t)] + [series[id(t)][-1]] * (length - len(series[id(t)])) for t in kept if t.method == m]
        out[m] = np.array(rows, float)
    return out


def plot_coverage(trials: list[Trial], path: Path) -> None:
    """The camera's R per step (mean ± sd per method) and, from simulated trials, the mean of
    R / the share of the cloth in view dotted in the same colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=110)
    whole = coverage_curves(trials, unbounded=True)
    for m, curves in coverage_curves(trials).items():
        x = np.arange(curves.shape[1])
        mean = curves.mean(0)
        (line,) = ax.plot(x, mean, marker="o", ms=3, label=f"{m} (n={len(curves)})")
        if len(curves) > 1:
            sd = curves.std(0, ddof=1)
            ax.fill_between(x, mean - sd, mean + sd, color=line.get_color(), alpha=0.15, lw=0)
        if m in whole:
            ax.plot(np.arange(whole[m].shape[1]), whole[m].mean(0), color=line.get_color(), ls=":", lw=1.5)
    ax.axhline(FLAT_THRESHOLD, color="0.4", lw=1, ls="--", label="R = 0.99")
    if whole:
        ax.plot([], [], color="0.3", ls=":", lw=1.5, label="R / share in view (mean)")
    ax.set_xlabel("step")
    ax.set_ylabel("relative coverage R = F / C")
    ax.xaxis.get_major_locator().set_params(integer=True)  # type: ignore[call-arg]  # a linear axis's AutoLocator takes it
    ax.legend(frameon=False, loc="lower right")
    ax.set_title("Coverage per step (mean ± sd; dotted: the whole cloth in view)" if whole
                 else "Coverage per step (mean ± sd)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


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


def main(argv: list[str] | None = None) -> None:
    args = sys.argv[1:] if argv is None else argv
    try:
        positional, options = parse_overrides(args)
        unknown = sorted(set(options) - {"out"})
        if unknown:
            raise UsageError(f"unknown option {unknown[0]}; {USAGE}")
        if not positional or any(a in ("-h", "--help") for a in positional):
            raise UsageError(USAGE)
        dirs = [Path(p) for p in positional]
        for d in dirs:
            if not d.exists():
                raise UsageError(f"{d} not found")
        out = Path(str(options.get("out") or dirs[0]))
        rows, bad = write_report(dirs, out, warn=lambda msg: print(msg, file=sys.stderr))
    except UsageError as err:
        fail(str(err))
    summary = {"trials": sum(r["trials"] + r["excluded"] for r in rows if r["group"] == "method"),
               "methods": [r["method"] for r in rows if r["group"] == "method"], "bad_files": len(bad),
               "report": str(out / "report.md")}
    print(json.dumps(summary), flush=True)
    if bad:
        raise SystemExit(2)


if __name__ == "__main__":
    main()
