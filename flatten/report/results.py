"""results.json files read back: one `LoadedTrial` each, with the figures the report counts
(steps to flat, R > 0.92, R over the share of the cloth in view), and the easy / hard split."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from flatten.metrics import FLAT_THRESHOLD, classify_difficulty

REQUIRED = ("method", "operator", "trial", "steps", "success", "stop_reason", "relative_coverage")
# gym-cloth's threshold, reported beside the paper's FLAT_THRESHOLD (0.99).
GYM_CLOTH_THRESHOLD = 0.92


@dataclass
class LoadedTrial:
    """One complete trial as its results.json holds it."""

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


def load_trial(path: Path) -> LoadedTrial:
    """One results.json; ValueError naming what is wrong."""
    try:
        data = json.loads(path.read_text())
    except OSError as err:
        raise ValueError(f"cannot read it ({err.strerror or err})") from None
    except ValueError as err:
        raise ValueError(f"not valid JSON ({err})") from None
    if not isinstance(data, dict):
        raise ValueError("not a JSON object")
    # an interrupted trial is written whole but not complete (a resumed sweep runs it again):
    # the report counts it among the excluded
    interrupted = str(data.get("stop_reason", "")).startswith("interrupted")
    if data.get("complete") is not True and not interrupted:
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
    return LoadedTrial(path=path, method=str(data["method"]), operator=str(data["operator"]), trial=int(data["trial"]),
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


def load_all(dirs: Sequence[Path], warn=None) -> tuple[list[LoadedTrial], list[tuple[Path, str]]]:
    trials, bad = [], []
    for path in find_results(dirs):
        try:
            trials.append(load_trial(path))
        except ValueError as err:
            bad.append((path, str(err)))
            if warn is not None:
                warn(f"warning: {path}: {err}; left out")
    return trials, bad


def label_difficulty(trials: list[LoadedTrial]) -> float | None:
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


def stop_kind(stop_reason: str) -> str:
    """`unreachable: the drag's end ...` -> `unreachable`."""
    return stop_reason.split(":", 1)[0].strip() or "?"
