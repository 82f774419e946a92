"""What the Recorder hands its sinks (flatten/record/recorder.py): a `Capture` per camera
capture, a `Decision` per press-and-drag, and the `Sink` protocol each sink (MCAP, Rerun)
follows. The sinks and the recorder both import them from here, neither the other."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np

from flatten.hal import Frame
from flatten.policies.base import Action
from flatten.trial import StepRecord


@dataclass
class Capture:
    """One camera capture and the workcell state beside it."""

    index: int  # captures of the trial, 0 = flat
    step: int
    stage: str  # flat | wrinkled | after_drag
    stamp: float  # the workcell's clock (s)
    wall_ns: int  # when it was recorded (ns since the epoch)
    frame: Frame
    mask: np.ndarray
    coverage: float
    full_coverage: float | None
    jpeg: bytes
    mask_png: bytes
    base_T_tool: np.ndarray | None = None
    tool_T_cam: np.ndarray | None = None
    joint_names: list[str] | None = None
    joint_positions: np.ndarray | None = None
    skeleton: np.ndarray | None = None  # (n, 3) joint origins, base frame
    mesh_vertices: np.ndarray | None = None
    mesh_faces: np.ndarray | None = None
    depth_mm: np.ndarray | None = None  # uint16 millimetres, 0 = unknown

    @property
    def relative_coverage(self) -> float | None:
        return self.coverage / self.full_coverage if self.full_coverage else None

    def info(self) -> dict[str, Any]:
        return {"frame": self.index, "step": self.step, "stage": self.stage, "stamp": self.stamp,
                "coverage": self.coverage, "relative_coverage": self.relative_coverage}


@dataclass
class Decision:
    """Action `step` (the press-and-drag that led to state `step`), decided on capture
    `decided_on.index`, with what the policy saw."""

    step: int
    decided_on: Capture
    action: Action
    record: StepRecord
    overlay_jpeg: bytes
    wrinkle_map: dict[str, Any] | None
    com: tuple[float, float] | None
    wall_ns: int
    drag_distance_m: float | None = None
    after: Capture | None = None  # the capture of the state this action led to

    def info(self) -> dict[str, Any]:
        extra = {k: jsonable(v) for k, v in self.action.info.items()
                 if k not in ("wrinkle_map", "mask") and _is_small(v)}
        return asdict(self.record) | {
            "decided_on_frame": self.decided_on.index, "decided_on_stamp": self.decided_on.stamp,
            "com": list(self.com) if self.com is not None else None,
            "drag_distance_m": self.drag_distance_m, "info": extra,
        }


class Sink(Protocol):
    def start(self, meta: dict[str, Any], config: dict[str, Any] | None) -> None: ...

    def capture(self, c: Capture) -> None: ...

    def decision(self, d: Decision) -> None: ...

    def step_end(self, step: int, c: Capture) -> None: ...

    def close(self, result: dict[str, Any] | None, error: str | None, stats: dict[str, Any]) -> None: ...


def _is_small(v: Any) -> bool:
    if isinstance(v, (str, int, float, bool)) or v is None:
        return True
    if isinstance(v, (tuple, list)):
        return len(v) <= 16 and all(isinstance(x, (int, float, str, bool, type(None)))
                                    or (isinstance(x, (tuple, list)) and len(x) <= 4) for x in v)
    if isinstance(v, np.ndarray):
        return v.size <= 16
    return isinstance(v, np.generic)


def jsonable(v: Any) -> Any:
    """`v` as JSON can write it: numpy arrays and scalars as lists and numbers, tuples as lists,
    what JSON has no form for as its text (also `json.dumps`' `default` for the MCAP sink)."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (tuple, list)):
        return [jsonable(x) for x in v]
    if v is None or isinstance(v, (str, int, float, bool, dict)):
        return v
    return str(v)
