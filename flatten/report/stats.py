"""The report's statistics: means, standard deviations and 95 % confidence intervals per group
of trials, and the paired comparison of two methods over the tasks both ran."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from flatten.report.results import LoadedTrial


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


def summarize(trials: list[LoadedTrial]) -> dict[str, Any]:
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


def paired_table(trials: list[LoadedTrial]) -> list[dict[str, Any]]:
    """Each pair of methods (a, b) over the tasks both kept: differences a - b."""
    by_method: dict[str, dict[tuple, LoadedTrial]] = {}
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
