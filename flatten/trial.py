"""What a trial is, apart from how it runs: the protocol's parameters, the record of one
step, the trial's result, and the observers that watch it (the recorder, the step strip, the
progress lines). The environment (flatten/env.py), the procedure and the sinks all import
these from here, so none of them imports another to get them.
"""

from __future__ import annotations

import zlib
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from flatten.hal import Frame
from flatten.metrics import FLAT_THRESHOLD
from flatten.policies.base import Action


@dataclass(frozen=True)
class ProtocolParams:
    max_steps: int = 20
    drag_distance_m: float = 0.08
    flat_threshold: float = FLAT_THRESHOLD
    # R above this is not a flatter cloth but something else segmented as cloth (the camera
    # off its observe pose, an object in view): the trial stops as `bad_view`, never "flat".
    # The study's largest true R was 1.021.
    max_relative_coverage: float = 1.15
    # A drag the arm refuses (out of reach, off the table): "next" asks the policy again, with
    # the refused points in Observation.refused, up to max_refusals times a step (a method that
    # knows the arm's reach: the towel slides, and a 20-drag trial can take it to the reach's
    # edge); "stop" ends the trial as `unreachable` (the first studies' protocol).
    on_unreachable: str = "next"
    max_refusals: int = 10
    # False: a fixed horizon, every trial makes all max_steps drags whatever R is (data
    # collection, "drag the flat cloth once" checks); `success` is then whether the final R is
    # above flat_threshold (never for a bad view or a workcell in trouble), stop_reason max_steps.
    stop_at_flat: bool = True
    # Where the camera looks from at each capture (steps 2 and 6). "follow": the observe pose
    # moves, at its height, over the cloth's centre of mass in the image whenever that lies more
    # than follow_tolerance_m from the view's centre, and captures again: a towel slides whole
    # under a drag (a finger's grip is ~30 x the table's), and with a fixed view it slid out and
    # counted as lost coverage (the proposed method's final share in view was 0.65 on SAPIEN).
    # "fixed": the backend's observe pose every time, as a camera fixed over the table sees. An
    # arm that cannot move its observe pose (the real cell's taught one) keeps it either way.
    view: str = "follow"
    follow_tolerance_m: float = 0.03

    def __post_init__(self) -> None:
        if self.max_steps < 1:
            raise ValueError(f"protocol.max_steps must be >= 1, got {self.max_steps}")
        if not self.drag_distance_m > 0:
            raise ValueError(f"protocol.drag_distance_m must be positive, got {self.drag_distance_m}")
        if not 0 < self.flat_threshold <= 1:
            raise ValueError(f"protocol.flat_threshold must be in (0, 1], got {self.flat_threshold}")
        if not self.max_relative_coverage > 1:
            raise ValueError(f"protocol.max_relative_coverage must be > 1, got {self.max_relative_coverage}")
        if self.on_unreachable not in ("stop", "next"):
            raise ValueError(f"protocol.on_unreachable must be stop or next, got {self.on_unreachable!r}")
        if self.max_refusals < 1:
            raise ValueError(f"protocol.max_refusals must be >= 1, got {self.max_refusals}")
        if not isinstance(self.stop_at_flat, bool):
            raise ValueError(f"protocol.stop_at_flat must be true or false, got {self.stop_at_flat!r}")
        if self.view not in ("follow", "fixed"):
            raise ValueError(f"protocol.view must be follow or fixed, got {self.view!r}")
        if not self.follow_tolerance_m > 0:
            raise ValueError(f"protocol.follow_tolerance_m must be positive, got {self.follow_tolerance_m}")


@dataclass
class StepRecord:
    step: int
    pixel: list[float]
    direction_px: list[float]
    start_base: list[float]
    direction_base: list[float]
    coverage: float
    relative_coverage: float
    max_normal_force: float
    drag_completed: bool = True
    fallback: str | None = None
    refused: int = 0  # operation points the arm refused before this one (on_unreachable: next)


@dataclass
class TrialResult:
    full_coverage: float
    initial_coverage: float
    coverage: list[float]  # step 0 (after wrinkling) first
    relative_coverage: list[float]
    steps: int
    success: bool
    stop_reason: str
    wall_time_s: float
    actions: list[StepRecord] = field(default_factory=list)
    # The whole cloth's R at each capture, as relative_coverage (Workcell.cloth_coverage: the
    # simulator's mesh, in view or not); empty where the workcell does not know it (a real cell).
    cloth_relative_coverage: list[float] = field(default_factory=list)
    # ... and the share of its projected area inside the camera's image at each capture
    # (flatten.metrics.share_in_view): R / share is what a camera seeing the whole table measures
    cloth_in_view: list[float] = field(default_factory=list)
    # The table point (x, y, base frame, m) under the image's centre at each capture: where the
    # camera looked from (protocol.view follow moves it with the cloth).
    view_centre: list[list[float]] = field(default_factory=list)
    # How deep (mm) the simulated cloth went through the table before each capture (the deepest
    # vertex since the last one; Workcell.truth.deepest_sink_mm): an engine's limit reported,
    # not hidden; empty where no cloth is simulated.
    table_penetration_mm: list[float] = field(default_factory=list)
    # How many moves the operator made to wrinkle the towel (the style's drawn ones and those it
    # added while the towel still looked flat: operator.until_coverage); None where not counted.
    wrinkling_moves: int | None = None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def trial_streams(rng: np.random.Generator) -> tuple[np.random.Generator, np.random.Generator]:
    """The wrinkling's and the method's generators of a trial drawn from `rng` (flatten.run's:
    `default_rng(seed)`), two streams, so that every method meets the same wrinkled cloth for
    the same seed."""
    wrinkle, policy = np.random.SeedSequence(int(rng.integers(2**63))).spawn(2)
    return np.random.default_rng(wrinkle), np.random.default_rng(policy)


def trial_seed(operator: str, trial: int) -> int:
    """The seed of trial `trial` of operator `operator` (flatten.run's `seed: null`)."""
    return zlib.crc32(f"{operator}:{trial}".encode())


class TrialObserver(Protocol):
    """Receives everything the procedure sees and does (recorders, the step strip)."""

    def on_frame(self, step: int, stage: str, frame: Frame, mask: np.ndarray) -> None: ...

    def on_action(self, step: int, decided_on: Frame, action: Action, record: StepRecord) -> None: ...


class NoObserver:
    def on_frame(self, step: int, stage: str, frame: Frame, mask: np.ndarray) -> None:
        pass

    def on_action(self, step: int, decided_on: Frame, action: Action, record: StepRecord) -> None:
        pass
