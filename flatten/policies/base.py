"""What every policy sees and returns: an Observation in, an Action out."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from typing import Any, ClassVar, Protocol

import numpy as np

from flatten.images import check_mask, check_rgb
from flatten.perception import require_cloth
from flatten.perception.segmentation import SegmentParams, segment_cloth


@dataclass(frozen=True)
class Privileged:
    """What only a simulator knows, handed to a method that declares `needs_ground_truth`
    (the oracle): the workcell's ground truth (`Workcell.truth.ground_truth()`: the cloth mesh and
    its flat rest shape), the table's height, and the arm's reach check
    (`press_refusal(start, direction, distance)`: why a press would be refused, or None)."""

    ground_truth: dict[str, Any]
    table_z: float
    press_refusal: Callable[[np.ndarray, np.ndarray, float], str | None]


@dataclass(frozen=True, eq=False)
class Observation:
    """One top-down view. `mask` (bool H x W) is the cloth segmentation when the caller
    already has it; policies segment the image themselves otherwise. `refused`: operation
    points (u, v) already proposed for this view and refused by the arm (out of reach, off
    the table), when the protocol asks again (`protocol.on_unreachable: next`); a policy
    with a ranking of its own goes on down it, a random one simply draws again.
    `privileged`: the simulator's ground truth, only for a method that needs it."""

    rgb: np.ndarray
    depth: np.ndarray | None = None
    intrinsics: Any | None = None
    base_T_cam: np.ndarray | None = None
    mask: np.ndarray | None = None
    refused: tuple[tuple[float, float], ...] = ()
    privileged: Privileged | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        check_rgb(self.rgb)
        if self.mask is not None:
            object.__setattr__(self, "mask", check_mask(self.mask, self.rgb.shape[:2]))

    def __eq__(self, other: object) -> bool:
        """The same view: equal arrays (what Gymnasium's checker asks of an env's info), the
        privileged part aside."""
        if not isinstance(other, Observation):
            return NotImplemented
        for name in ("rgb", "depth", "base_T_cam", "mask"):
            a, b = getattr(self, name), getattr(other, name)
            if (a is None) != (b is None) or a is not None and not np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
                return False
        return self.intrinsics == other.intrinsics and self.refused == other.refused

    # (it holds arrays: no hash)
    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class Action:
    """Press at `pixel` (u, v) and drag along `direction` (du, dv), a unit vector in the
    image (u right, v down). `info` carries what the policy saw (for overlays and logs)."""

    pixel: tuple[float, float]
    direction: tuple[float, float]
    info: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        d = np.asarray(self.direction, dtype=float)
        n = float(np.hypot(*d))
        if d.shape != (2,) or not np.isfinite(n) or n == 0.0:
            raise ValueError(f"Action.direction must be a non-zero (du, dv), got {self.direction}")
        object.__setattr__(self, "direction", (float(d[0] / n), float(d[1] / n)))
        object.__setattr__(self, "pixel", (float(self.pixel[0]), float(self.pixel[1])))


class Policy(Protocol):
    """What the procedure uses of a method (PolicyBase declares all but `act`)."""

    name: str
    image_only: ClassVar[bool]
    needs_ground_truth: ClassVar[bool]

    def begin_trial(self, workcell: Any) -> None: ...

    def act(self, obs: Observation, rng: np.random.Generator) -> Action: ...

    def end_trial(self) -> None: ...


class PolicyBase:
    """The methods' base: `act` is theirs; the hooks do nothing unless a method needs them.

    - `begin_trial(workcell)`: once, before step 1 (a person's web page starts, a replay
      rewinds); `end_trial()`: when the trial ends, however it ends.
    - `image_only`: it decides from one image alone (so `flatten.perceive` can run it on a
      photograph); false for a method that needs a person, a recording or the simulator.
    - `needs_ground_truth`: it reads `Observation.privileged` (a simulator's cloth mesh), so
      it runs only on simulated backends.
    """

    image_only: ClassVar[bool] = True
    needs_ground_truth: ClassVar[bool] = False

    def check(self) -> None:
        """The checks of the parameters' values (one-line ValueError), reading at most what a
        parameter names (a file's header): a method's `__post_init__` runs them before it
        makes what it needs (a detector, a network, a server)."""

    @classmethod
    def check_params(cls, params: dict[str, Any]) -> None:
        """`check` on `params` without constructing the method: a trial's config is checked
        before anything starts, and the method is then built once."""
        if not is_dataclass(cls):
            raise TypeError(f"{cls.__name__} is not a dataclass")
        init = [f for f in fields(cls) if f.init]
        unknown = sorted(set(params) - {f.name for f in init})
        if unknown:
            raise TypeError(f"unexpected parameter {unknown[0]!r}")
        probe = object.__new__(cls)  # the fields alone, set as __init__ would set them
        for f in init:
            if f.name in params:
                value = params[f.name]
            elif f.default is not MISSING:
                value = f.default
            elif f.default_factory is not MISSING:
                value = f.default_factory()
            else:
                raise TypeError(f"missing parameter {f.name!r}")
            object.__setattr__(probe, f.name, value)
        probe.check()

    def begin_trial(self, workcell: Any) -> None:
        pass

    def end_trial(self) -> None:
        pass


class TrialStop(Exception):
    """Raised by `act` to end the trial cleanly, keeping the steps done so far: the
    trial's stop_reason becomes "KIND: message" (e.g. "timeout: no click in 300 s")."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


def random_unit(rng: np.random.Generator) -> tuple[float, float]:
    angle = rng.uniform(0.0, 2.0 * np.pi)
    return float(np.cos(angle)), float(np.sin(angle))


def away_from(com: tuple[float, float], point: tuple[float, float], rng: np.random.Generator) -> tuple[float, float]:
    """Unit vector from the centre of mass to `point`; a random one when they coincide
    (the drag then has no preferred side)."""
    d = np.subtract(point, com)
    n = float(np.hypot(*d))
    return (float(d[0] / n), float(d[1] / n)) if n > 1e-6 else random_unit(rng)


def nearest_cloth_pixel(mask: np.ndarray, point: tuple[float, float]) -> tuple[float, float]:
    """`point` itself when it lies on the cloth, else the closest cloth pixel."""
    u, v = int(round(point[0])), int(round(point[1]))
    h, w = mask.shape
    if 0 <= v < h and 0 <= u < w and mask[v, u]:
        return float(u), float(v)
    vs, us = np.nonzero(mask)
    k = int(np.argmin((us - point[0]) ** 2 + (vs - point[1]) ** 2))
    return float(us[k]), float(vs[k])


def cloth_mask(obs: Observation, segment: SegmentParams) -> np.ndarray:
    """The observation's mask, or the segmentation of its image; NoClothError if empty."""
    mask = obs.mask if obs.mask is not None else segment_cloth(obs.rgb, segment)
    require_cloth(mask)
    return mask
