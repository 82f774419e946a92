"""One Recorder, fed by the procedure at every step, writing to its sinks (Rerun, MCAP).

The Recorder is a `TrialObserver`: `run_trial` calls `on_frame` for every capture and
`on_action` after every press-and-drag. It turns those into neutral events (a `Capture`,
a `Decision`, a step end) once, encoding each image a single time, and hands them to every
sink. Workcell state the procedure does not pass on (the tool pose, the arm's joints, the
cloth mesh in simulation) is read from the workcell given at construction.

Steps: step 0 is the wrinkled cloth (its flat capture comes first); step k is the state
after k press-and-drags. Step k ends when its action k is known (`on_action(k)`); step 0
ends with the wrinkled capture. Each sink makes a step end durable (MCAP closes a chunk
and flushes it), so a killed process loses at most the step in flight.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from flatten.hal import Frame, Workcell
from flatten.metrics import coverage as coverage_of
from flatten.overlay import draw_overlay
from flatten.policies.base import Action
from flatten.record.config import RecordConfig
from flatten.record.events import Capture, Decision, Sink
from flatten.stop_signals import uninterrupted
from flatten.trial import StepRecord


class Recorder:
    """Records a trial into `out_dir/trial.rrd` and `out_dir/trial.mcap` (per `config`).

    meta: who the trial is (backend, method, operator, trial, seed...), written into both
    files; resolved_config: the full config, attached to the MCAP and shown in Rerun.
    """

    def __init__(self, out_dir: Path | str, config: RecordConfig | None = None, *,
                 workcell: Workcell | None = None, meta: dict[str, Any] | None = None,
                 resolved_config: dict[str, Any] | None = None, drag_distance_m: float | None = None,
                 overlays: Overlays | None = None) -> None:
        self.config = config or RecordConfig()
        self.overlays = overlays or Overlays()
        self.out_dir = Path(out_dir)
        self.workcell = workcell
        self.meta = dict(meta or {})
        self.drag_distance_m = drag_distance_m
        self.sinks: list[Sink] = []
        self.paths: dict[str, Path] = {}
        self._captures: dict[int, Capture] = {}  # id(frame) -> its capture (kept for decisions)
        self._count = 0
        self._full: float | None = None
        self._last: Capture | None = None
        self._closed = False
        self.timing_s: dict[str, float] = {"capture": 0.0, "decision": 0.0, "sinks": 0.0}
        if not (self.config.mcap or self.config.rerun):
            return
        self.out_dir.mkdir(parents=True, exist_ok=True)
        if self.config.mcap:
            from flatten.record.mcap_sink import McapSink

            self.paths["mcap"] = self.out_dir / "trial.mcap"
            self.sinks.append(McapSink(self.paths["mcap"]))
        if self.config.rerun:
            from flatten.record.rerun_sink import RerunSink

            self.paths["rerun"] = self.out_dir / "trial.rrd"
            self.sinks.append(RerunSink(self.paths["rerun"], connect=self.config.rerun_url))
        for sink in self.sinks:
            sink.start(self.meta, resolved_config)

    @property
    def enabled(self) -> bool:
        return bool(self.sinks)

    # --- TrialObserver -------------------------------------------------------------------
    def on_frame(self, step: int, stage: str, frame: Frame, mask: np.ndarray) -> None:
        if not self.sinks:
            return
        t0 = time.perf_counter()
        cov = coverage_of(mask)
        if stage == "flat":
            self._full = cov
        c = Capture(
            index=self._count, step=step, stage=stage, stamp=float(frame.stamp), wall_ns=time.time_ns(),
            frame=frame, mask=mask, coverage=cov, full_coverage=self._full,
            jpeg=encode_jpeg(frame.rgb, self.config.jpeg_quality),
            mask_png=cv2.imencode(".png", np.asarray(mask, bool).astype(np.uint8) * 255)[1].tobytes(),
        )
        self._count += 1
        self._add_workcell_state(c)
        if self.config.depth and frame.depth is not None:
            d = np.nan_to_num(np.asarray(frame.depth, np.float64) * 1000.0, nan=0.0, posinf=0.0, neginf=0.0)
            c.depth_mm = np.clip(np.round(d), 0, 65535).astype(np.uint16)
        # Keep only the captures a later decision can refer to (the latest few).
        self._captures = {k: v for k, v in self._captures.items() if v.index >= c.index - 2}
        self._captures[id(frame)] = c
        self._last = c
        t1 = time.perf_counter()
        for sink in self.sinks:
            sink.capture(c)
        if stage == "wrinkled":
            for sink in self.sinks:
                sink.step_end(step, c)
        t2 = time.perf_counter()
        self.timing_s["capture"] += t1 - t0
        self.timing_s["sinks"] += t2 - t1

    def on_action(self, step: int, decided_on: Frame, action: Action, record: StepRecord) -> None:
        if not self.sinks:
            return
        t0 = time.perf_counter()
        source = self._captures.get(id(decided_on))
        if source is None:  # a frame this recorder never saw: record it now
            self.on_frame(step - 1, "decided_on", decided_on, action.info.get("mask", np.zeros(decided_on.rgb.shape[:2], bool)))
            source = self._captures[id(decided_on)]
        wm = action.info.get("wrinkle_map")
        com = wm.com if wm is not None else action.info.get("com")
        d = Decision(
            step=step, decided_on=source, action=action, record=record,
            overlay_jpeg=encode_jpeg(self.overlays(decided_on.rgb, action), self.config.jpeg_quality),
            wrinkle_map=wrinkle_map_dict(wm) if wm is not None else None,
            com=(float(com[0]), float(com[1])) if com is not None else None,
            wall_ns=time.time_ns(), drag_distance_m=self.drag_distance_m, after=self._last,
        )
        t1 = time.perf_counter()
        for sink in self.sinks:
            sink.decision(d)
        assert self._last is not None
        for sink in self.sinks:
            sink.step_end(step, self._last)
        t2 = time.perf_counter()
        self.timing_s["decision"] += t1 - t0
        self.timing_s["sinks"] += t2 - t1

    # --- end ---------------------------------------------------------------------------
    def close(self, result: dict[str, Any] | None = None, error: str | None = None) -> None:
        """Write the outcome (or the error that ended the trial) and finish the files (a
        Ctrl-C meanwhile waits until they are whole)."""
        if self._closed:
            return
        self._closed = True
        errors = []
        stats = {f"{k}_s": round(v, 6) for k, v in self.timing_s.items()} | {"captures": self._count}
        with uninterrupted():
            for sink in self.sinks:
                try:
                    sink.close(result, error, stats)
                except Exception as err:  # one sink failing must not lose the other's file
                    errors.append(f"{type(sink).__name__}: {err}")
        if errors:
            raise RuntimeError("recording could not be finished: " + "; ".join(errors))

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(error=None if exc is None else f"{type(exc).__name__}: {exc}")

    # --- workcell state ------------------------------------------------------------------
    def _add_workcell_state(self, c: Capture) -> None:
        cell = self.workcell
        if cell is None:
            return
        arm = cell.arm
        c.base_T_tool = np.asarray(arm.tool_pose(), float)
        c.tool_T_cam = np.asarray(cell.tool_T_cam, float)
        joints = arm.joint_state()
        if joints is not None:
            c.joint_names, c.joint_positions, c.skeleton = list(joints.names), joints.positions, joints.skeleton
        if self.config.mesh and cell.truth is not None:
            truth = cell.truth.ground_truth()
            if "vertices" in truth and "faces" in truth:
                c.mesh_vertices = np.asarray(truth["vertices"], np.float32)
                c.mesh_faces = np.asarray(truth["faces"], np.uint32).reshape(-1, 3)


class Observers:
    """Fan one procedure's callbacks out to several observers (the step strip, a recorder),
    each call `uninterrupted`: a Ctrl-C lands between the observers' writes, not inside one."""

    def __init__(self, *observers: Any) -> None:
        self.observers = [o for o in observers if o is not None]

    def on_frame(self, step: int, stage: str, frame: Frame, mask: np.ndarray) -> None:
        with uninterrupted():
            for o in self.observers:
                o.on_frame(step, stage, frame, mask)

    def on_action(self, step: int, decided_on: Frame, action: Action, record: StepRecord) -> None:
        with uninterrupted():
            for o in self.observers:
                o.on_action(step, decided_on, action, record)


# --- helpers ------------------------------------------------------------------------------
class Overlays:
    """`draw_overlay(rgb, action)` of a trial's decisions, drawn once for every observer that
    shows it (the step strip, the recorder): one per trial, handed to each of them."""

    def __init__(self) -> None:
        self._last: tuple[np.ndarray, Action, np.ndarray] | None = None

    def __call__(self, rgb: np.ndarray, action: Action) -> np.ndarray:
        if self._last is not None and self._last[0] is rgb and self._last[1] is action:
            return self._last[2]
        image = draw_overlay(rgb, action)
        self._last = (rgb, action, image)
        return image


def encode_jpeg(rgb: np.ndarray, quality: int = 90) -> bytes:
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("could not encode the image as JPEG")
    return buf.tobytes()


def decode_jpeg(data: bytes) -> np.ndarray:
    """JPEG/PNG bytes -> RGB (H, W, 3) uint8 (or (H, W) for a single-channel image)."""
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError("could not decode the image")
    return img[..., ::-1].copy() if img.ndim == 3 else img


def wrinkle_map_dict(wm: Any) -> dict[str, Any]:
    """A WrinkleMap as JSON-ready lists (per block: magnitude, direction in radians,
    on_cloth, centre pixel), with the block grid's edges and the centre of mass."""
    return {
        "rows": int(wm.magnitude.shape[0]), "cols": int(wm.magnitude.shape[1]),
        "magnitude": np.round(np.asarray(wm.magnitude, float), 4).tolist(),
        "direction": np.round(np.asarray(wm.direction, float), 5).tolist(),
        "on_cloth": np.asarray(wm.on_cloth, bool).tolist(),
        "block_centers": np.round(np.asarray(wm.block_centers, float), 2).tolist(),
        "u_edges": np.asarray(wm.grid.u_edges).tolist(), "v_edges": np.asarray(wm.grid.v_edges).tolist(),
        "thetas": np.round(np.asarray(wm.thetas, float), 6).tolist(),
        "com": [float(wm.com[0]), float(wm.com[1])],
    }


__all__ = ["Observers", "Recorder", "Overlays", "decode_jpeg", "encode_jpeg", "wrinkle_map_dict"]
