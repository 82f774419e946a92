"""trial.rrd: the trial for the Rerun viewer (`rerun trial.rrd`), optionally streamed live.

Timelines: `step` (0 = the wrinkled cloth, k = after k press-and-drags) and `time` (the
workcell's clock, seconds); Rerun adds `log_time` (wall clock) itself.

Entities (the base frame is `world`, z up):

  world/table, world/cloth          the table top; the cloth mesh (simulation only)
  world/arm                         joint origins as a line strip, where the arm has a model
  world/tool                        base_T_tool, with axes
  world/camera                      base_T_cam; world/camera/image its Pinhole and image
  world/camera/image/decision/*     on the image a decision was made on: block directions
                                    (coloured by wrinkle magnitude), centre of mass,
                                    operation point and drag direction
  world/drag                        the planned drag in 3D
  overlay                           the rendered overlay (heatmap, arrows, CoM, point)
  flat                              the flat cloth's image (the reference of R)
  metrics/*                         coverage, relative coverage R, the 0.99 threshold
  log                               one line per step

A decision for action k is logged at step k - 1: scrubbing to step s shows the image of
state s and what the policy chose on it.
"""

from __future__ import annotations

import socket
import sys
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import yaml

from flatten.record.events import Capture, Decision

ARROW_LENGTH_PX = 90.0
VIEWER_TIMEOUT_S = 1.0  # to find whether a viewer listens; Rerun's own wait is 5 s, with ERROR lines


def viewer_unreachable(url: str, timeout_s: float = VIEWER_TIMEOUT_S) -> str | None:
    """Why nothing takes a TCP connection at the viewer's address `url`, or None when something
    does. (Rerun's gRPC sink connects in the background and, finding no viewer, logs its own
    ERROR lines and holds the process 5 s at exit.)"""
    parts = urlsplit(url)
    host = parts.hostname or "127.0.0.1"
    port = parts.port or (443 if parts.scheme == "rerun+https" else 9876)
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return None
    except OSError as err:
        return err.strerror or type(err).__name__


def blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="Workcell", origin="/world"),
            rrb.Vertical(
                rrb.Tabs(
                    rrb.Spatial2DView(name="Camera + decision", origin="/world/camera/image"),
                    rrb.Spatial2DView(name="Overlay", origin="/overlay"),
                    rrb.Spatial2DView(name="Flat", origin="/flat"),
                ),
                rrb.TimeSeriesView(name="Coverage", origin="/metrics"),
                rrb.TextLogView(name="Steps", origin="/log"),
                row_shares=[3, 2, 1],
            ),
            column_shares=[1, 1],
        ),
        rrb.TimePanel(timeline="step"),
        collapse_panels=False,
    )


class RerunSink:
    def __init__(self, path: Path, connect: str | None = None) -> None:
        self.path = Path(path)
        self.connect = connect
        self.rec: rr.RecordingStream | None = None
        self._faces: np.ndarray | None = None
        self._table_logged = False

    def start(self, meta: dict[str, Any], config: dict[str, Any] | None) -> None:
        name = "_".join(str(meta[k]) for k in ("backend", "method", "operator") if k in meta)
        if "trial" in meta:
            name += f"_t{meta['trial']}"
        self.rec = rec = rr.RecordingStream("flatten", recording_id=None)
        sinks: list[Any] = [rr.FileSink(str(self.path))]
        if self.connect:
            problem = viewer_unreachable(self.connect)
            if problem:
                address = urlsplit(self.connect).netloc
                print(f"warning: no Rerun viewer at {address} ({problem}); the trial goes on, recorded to "
                      f"{self.path.name} only", file=sys.stderr, flush=True)
                self.connect = None
        if self.connect:
            sinks.append(rr.GrpcSink(self.connect))
        rec.set_sinks(*sinks, default_blueprint=blueprint())
        rec.send_recording_name(name or "trial")
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("metrics/threshold", rr.SeriesLines(colors=[[120, 120, 120]], names=["R = 0.99"], widths=[1.0]), static=True)
        rec.log("metrics/relative_coverage", rr.SeriesLines(colors=[[230, 60, 40]], names=["R = F / C"], widths=[2.5]),
                static=True)
        rec.log("metrics/coverage", rr.SeriesLines(colors=[[40, 110, 230]], names=["coverage F"], widths=[1.5]), static=True)
        text = "# trial\n\n" + "\n".join(f"- **{k}**: {v}" for k, v in meta.items())
        if config is not None:
            text += "\n\n## config\n\n```yaml\n" + yaml.safe_dump(config, sort_keys=False) + "```\n"
        rec.log("config", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)

    def _time(self, step: int, stamp: float) -> None:
        assert self.rec is not None
        self.rec.set_time("step", sequence=int(step))
        self.rec.set_time("time", duration=float(stamp))

    def capture(self, c: Capture) -> None:
        rec = self.rec
        assert rec is not None
        f = c.frame
        self._time(c.step, c.stamp)
        if c.stage == "flat":
            rec.log("flat", rr.EncodedImage(contents=c.jpeg, media_type="image/jpeg"))
            if not self._table_logged:
                self._log_table(c)
            return
        T = np.asarray(f.base_T_cam, float)
        rec.log("world/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        rec.log("world/camera/image", rr.Pinhole(image_from_camera=f.intrinsics.K,
                                                 resolution=[f.intrinsics.width, f.intrinsics.height],
                                                 camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.12))
        rec.log("world/camera/image", rr.EncodedImage(contents=c.jpeg, media_type="image/jpeg"))
        rec.log("world/camera/image/decision", rr.Clear(recursive=True))  # until this state's decision comes
        if c.depth_mm is not None:
            rec.log("world/camera/image/depth", rr.DepthImage(c.depth_mm, meter=1000.0))
        if c.base_T_tool is not None:
            P = c.base_T_tool
            rec.log("world/tool", rr.Transform3D(translation=P[:3, 3], mat3x3=P[:3, :3]), rr.TransformAxes3D(0.08))
        if c.skeleton is not None:
            rec.log("world/arm", rr.LineStrips3D([c.skeleton], colors=[[200, 200, 200]], radii=[0.012]),
                    rr.Points3D(c.skeleton, radii=[0.018], colors=[[90, 90, 90]]))
        if c.mesh_vertices is not None and c.mesh_faces is not None:
            if self._faces is not None and np.array_equal(self._faces, c.mesh_faces):
                # Same triangles: only the vertices move (latest-at keeps the indices).
                rec.log("world/cloth", rr.Mesh3D.from_fields(vertex_positions=c.mesh_vertices))
            else:
                self._faces = c.mesh_faces.copy()
                rec.log("world/cloth", rr.Mesh3D(vertex_positions=c.mesh_vertices, triangle_indices=c.mesh_faces,
                                                 albedo_factor=[40, 80, 215, 255]))
        rec.log("world/drag", rr.Clear(recursive=False))
        rec.log("metrics/coverage", rr.Scalars(c.coverage))
        if c.relative_coverage is not None:
            rec.log("metrics/relative_coverage", rr.Scalars(c.relative_coverage))
        rec.log("metrics/threshold", rr.Scalars(0.99))
        if c.stage == "wrinkled":
            text = f"step 0: wrinkled, coverage {c.coverage:.4f}, R = {c.relative_coverage or 0:.4f}"
            rec.log("log", rr.TextLog(text, level="INFO"))

    def _log_table(self, c: Capture) -> None:
        assert self.rec is not None
        self._table_logged = True
        if c.mesh_vertices is None:
            return
        v = c.mesh_vertices
        lo, hi = v.min(0), v.max(0)
        centre, size = (lo + hi) / 2, np.maximum(hi - lo, 0.05) * 2.2
        self.rec.log("world/table", rr.Boxes3D(centers=[[centre[0], centre[1], lo[2] - 0.003]],
                                               half_sizes=[[size[0] / 2, size[1] / 2, 0.002]],
                                               colors=[[170, 150, 120]], fill_mode="solid"), static=True)

    def decision(self, d: Decision) -> None:
        rec = self.rec
        assert rec is not None
        src = d.decided_on
        self._time(max(d.step - 1, 0), src.stamp)
        rec.log("overlay", rr.EncodedImage(contents=d.overlay_jpeg, media_type="image/jpeg"))
        base = "world/camera/image/decision"
        wm = d.wrinkle_map
        if wm is not None:
            on = np.asarray(wm["on_cloth"], bool)
            mag = np.asarray(wm["magnitude"], float)
            ang = np.asarray(wm["direction"], float)
            centers = np.asarray(wm["block_centers"], float)
            peak = float(mag[on].max()) if on.any() else 1.0
            level = np.clip(mag / (peak + 1e-12), 0, 1)
            colors = cv2.applyColorMap((level * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)[..., ::-1].reshape(-1, 3)
            half = 0.45 * float(np.min(np.diff(wm["u_edges"]))) * (0.25 + 0.75 * level)
            vec = np.stack([np.cos(ang), np.sin(ang)], -1) * half[..., None]
            sel = on.ravel()
            rec.log(f"{base}/blocks", rr.Arrows2D(origins=(centers.reshape(-1, 2) - vec.reshape(-1, 2))[sel],
                                                  vectors=(2 * vec.reshape(-1, 2))[sel], colors=colors[sel], radii=[1.5]))
        if d.com is not None:
            rec.log(f"{base}/com", rr.Points2D([d.com], radii=[8.0], colors=[[255, 255, 255]], labels=["CoM"]))
        p = np.asarray(d.action.pixel, float)
        rec.log(f"{base}/point", rr.Points2D([p], radii=[9.0], colors=[[255, 40, 40]], labels=[f"action {d.step}"]))
        rec.log(f"{base}/direction", rr.Arrows2D(origins=[p], vectors=[np.asarray(d.action.direction) * ARROW_LENGTH_PX],
                                                 colors=[[255, 40, 40]], radii=[3.0]))
        start = np.asarray(d.record.start_base, float)
        direction = np.asarray(d.record.direction_base, float)
        rec.log("world/drag", rr.Arrows3D(origins=[start], vectors=[direction * float(d.drag_distance_m or 0.08)],
                                          colors=[[255, 40, 40]], radii=[0.004]))
        # What the drag led to, on its own step.
        self._time(d.step, d.after.stamp if d.after is not None else src.stamp)
        fb = f" (fallback: {d.record.fallback})" if d.record.fallback else ""
        rec.log("log", rr.TextLog(
            f"step {d.step}: press at ({p[0]:.0f}, {p[1]:.0f}) px, "
            f"drag ({d.action.direction[0]:+.2f}, {d.action.direction[1]:+.2f}){fb}"
            f" -> coverage {d.record.coverage:.4f}, R = {d.record.relative_coverage:.4f}", level="INFO"))

    def step_end(self, step: int, c: Capture) -> None:
        # Push each finished step to disk, so a process killed later keeps it (the writer
        # thread would otherwise still hold it). Not while streaming: an unreachable viewer
        # would make every flush wait for its timeout.
        if self.rec is not None and not self.connect:
            try:
                self.rec.flush(timeout_sec=5.0)
            except Exception:  # a slow disk: the step still lands, later
                pass

    def close(self, result: dict[str, Any] | None, error: str | None, stats: dict[str, Any] | None = None) -> None:
        rec = self.rec
        if rec is None:
            return
        if error:
            rec.log("log", rr.TextLog(f"trial stopped: {error}", level="ERROR"))
        elif result is not None:
            rec.log("log", rr.TextLog(f"done: {result.get('stop_reason')}, {result.get('steps')} steps, "
                                      f"success {result.get('success')}", level="INFO"))
        self.rec = None
        try:
            rec.flush(timeout_sec=30.0)
        except Exception as err:  # the viewer streamed to is gone: the file still has it all
            if not self.connect:
                raise
            print(f"warning: the Rerun viewer at {self.connect} did not take the recording "
                  f"({str(err).splitlines()[0]}); {self.path} has it", file=sys.stderr, flush=True)
        finally:
            rec.disconnect()
