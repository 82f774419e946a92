"""The report's figures: steps_histogram.png (steps to flat per method, the trials that never got
flat in their own bar) and coverage_per_step.png (the mean R after each step with its spread)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flatten.metrics import FLAT_THRESHOLD
from flatten.report.results import LoadedTrial


def plot_steps_histogram(trials: list[LoadedTrial], path: Path) -> None:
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


def coverage_curves(trials: list[LoadedTrial], unbounded: bool = False) -> dict[str, np.ndarray]:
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


def plot_coverage(trials: list[LoadedTrial], path: Path) -> None:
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
