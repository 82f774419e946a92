"""trial.mcap: standard `foxglove.*` protobuf messages (Foxglove opens the file as it is)
plus JSON channels for what has no standard schema.

Topics (frames: `base` the robot base, `tool` the fingertip, `camera` the OpenCV optical frame):

  /camera/image        foxglove.CompressedImage   every capture, JPEG
  /camera/calibration  foxglove.CameraCalibration every capture
  /camera/mask         foxglove.CompressedImage   every capture, the cloth mask as PNG
  /camera/depth        foxglove.RawImage          every capture with record.depth (16UC1, mm)
  /overlay/image       foxglove.CompressedImage   every decision: heatmap, block arrows, CoM, point
  /tf                  foxglove.FrameTransforms   every capture: base->tool, tool->camera
  /tool/pose           foxglove.PoseInFrame       every capture, base_T_tool in `base`
  /arm/joints          foxglove.JointStates       every capture, where the arm reports q
  /scene               foxglove.SceneUpdate       the cloth mesh (simulation), the planned drag
  /trial/frame         json  per capture: frame index, step, stage, workcell stamp, coverage
  /trial/action        json  per decision: the StepRecord, pixel and base-frame action
  /trial/metrics       json  per step: coverage, relative coverage
  /perception/wrinkle_map json per decision of the proposed method: the block map
  /trial/step_end      json  {"step": k} once step k is complete (then the chunk is flushed)
  /trial/result        json  the outcome (results.json's content) or the error

The n-th message of /camera/image, /camera/calibration, /camera/mask, /tf and /tool/pose
belongs to the n-th /trial/frame. Message log times are wall-clock nanoseconds; the
workcell's own clock is `stamp` in /trial/frame. The resolved config is attached
(`config.yaml`), the trial's identity is the metadata record `trial`.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from foxglove_schemas_protobuf.ArrowPrimitive_pb2 import ArrowPrimitive
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.TriangleListPrimitive_pb2 import TriangleListPrimitive
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import register_schema

from flatten.record.events import Capture, Decision, jsonable

CHUNK_SIZE = 1 << 20  # a step's images are ~0.2-0.4 MB: one or two chunks a step
PROFILE = ""
JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    "/trial/frame": {"title": "flatten.Frame", "type": "object", "properties": {
        "frame": {"type": "integer"}, "step": {"type": "integer"}, "stage": {"type": "string"},
        "stamp": {"type": "number"}, "coverage": {"type": "number"}, "relative_coverage": {"type": ["number", "null"]}}},
    "/trial/action": {"title": "flatten.Action", "type": "object", "properties": {
        "step": {"type": "integer"}, "pixel": {"type": "array"}, "direction_px": {"type": "array"},
        "start_base": {"type": "array"}, "direction_base": {"type": "array"}, "coverage": {"type": "number"},
        "relative_coverage": {"type": "number"}, "decided_on_frame": {"type": "integer"}}},
    "/trial/metrics": {"title": "flatten.Metrics", "type": "object", "properties": {
        "step": {"type": "integer"}, "coverage": {"type": "number"}, "relative_coverage": {"type": ["number", "null"]},
        "full_coverage": {"type": ["number", "null"]}}},
    "/perception/wrinkle_map": {"title": "flatten.WrinkleMap", "type": "object", "properties": {
        "step": {"type": "integer"}, "magnitude": {"type": "array"}, "direction": {"type": "array"},
        "on_cloth": {"type": "array"}, "com": {"type": "array"}}},
    "/trial/step_end": {"title": "flatten.StepEnd", "type": "object", "properties": {"step": {"type": "integer"}}},
    "/trial/result": {"title": "flatten.Result", "type": "object"},
}
PERSON_COLOR = Color(r=0.95, g=0.2, b=0.15, a=1.0)


def _stamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method)."""
    m = np.asarray(R, float)
    t = m[0, 0] + m[1, 1] + m[2, 2]
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    quat = np.array(q)
    quat /= np.linalg.norm(quat)
    return quat if quat[3] >= 0 else -quat


def _set_pose(pose: Any, T: np.ndarray) -> None:
    q = _quat_xyzw(T[:3, :3])
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in T[:3, 3])
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (float(v) for v in q)


def _transform(parent: str, child: str, T: np.ndarray, ns: int) -> FrameTransform:
    m = FrameTransform(timestamp=_stamp(ns), parent_frame_id=parent, child_frame_id=child)
    q = _quat_xyzw(T[:3, :3])
    m.translation.x, m.translation.y, m.translation.z = (float(v) for v in T[:3, 3])
    m.rotation.x, m.rotation.y, m.rotation.z, m.rotation.w = (float(v) for v in q)
    return m


class McapSink:
    def __init__(self, path: Path, chunk_size: int = CHUNK_SIZE) -> None:
        self.path = Path(path)
        self._file = open(self.path, "wb")
        self._w = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._channels: dict[str, int] = {}
        self._proto_schemas: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self._last_ns = 0
        self._faces_sent: np.ndarray | None = None

    # --- channels ------------------------------------------------------------------------
    def _channel(self, topic: str, message: Any = None) -> int:
        cid = self._channels.get(topic)
        if cid is not None:
            return cid
        if message is None:  # JSON
            schema = JSON_SCHEMAS.get(topic, {"type": "object"})
            sid = self._w.register_schema(name=schema.get("title", "flatten.Json"), encoding="jsonschema",
                                          data=json.dumps(schema).encode())
            cid = self._w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        else:
            name = type(message).DESCRIPTOR.full_name
            if name not in self._proto_schemas:
                self._proto_schemas[name] = register_schema(self._w, type(message))
            cid = self._w.register_channel(topic=topic, message_encoding="protobuf", schema_id=self._proto_schemas[name])
        self._channels[topic] = cid
        return cid

    def _ns(self, ns: int) -> int:
        self._last_ns = max(int(ns), self._last_ns)  # log times never go back
        return self._last_ns

    def _write(self, topic: str, message: Any, ns: int) -> None:
        cid = self._channel(topic, message)
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        ns = self._ns(ns)
        self._w.add_message(channel_id=cid, log_time=ns, publish_time=ns, sequence=seq,
                            data=message.SerializeToString())

    def _json(self, topic: str, data: dict[str, Any], ns: int) -> None:
        cid = self._channel(topic)
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        ns = self._ns(ns)
        self._w.add_message(channel_id=cid, log_time=ns, publish_time=ns, sequence=seq,
                            data=json.dumps(data, separators=(",", ":"), default=jsonable).encode())

    # --- sink ----------------------------------------------------------------------------
    def start(self, meta: dict[str, Any], config: dict[str, Any] | None) -> None:
        from flatten import __name__ as lib

        self._w.start(profile=PROFILE, library=f"{lib} (mcap {_mcap_version()})")
        now = time.time_ns()
        self._w.add_metadata("trial", {str(k): str(v) for k, v in meta.items()})
        if config is not None:
            self._w.add_attachment(create_time=now, log_time=now, name="config.yaml", media_type="application/yaml",
                                   data=yaml.safe_dump(config, sort_keys=False).encode())
        self._w.flush()

    def capture(self, c: Capture) -> None:
        ns = c.wall_ns
        f = c.frame
        self._json("/trial/frame", c.info(), ns)
        self._write("/camera/image", CompressedImage(timestamp=_stamp(ns), frame_id="camera", data=c.jpeg, format="jpeg"), ns)
        K = f.intrinsics.K
        P = np.hstack([K, np.zeros((3, 1))])
        model = "plumb_bob" if f.intrinsics.model == "brown_conrady" else ""
        D = list(f.intrinsics.coeffs) if f.intrinsics.model == "brown_conrady" else []
        self._write("/camera/calibration", CameraCalibration(
            timestamp=_stamp(ns), frame_id="camera", width=f.intrinsics.width, height=f.intrinsics.height,
            distortion_model=model, D=D, K=K.ravel().tolist(), R=np.eye(3).ravel().tolist(), P=P.ravel().tolist()), ns)
        self._write("/camera/mask", CompressedImage(timestamp=_stamp(ns), frame_id="camera", data=c.mask_png, format="png"), ns)
        if c.depth_mm is not None:
            h, w = c.depth_mm.shape
            self._write("/camera/depth", RawImage(timestamp=_stamp(ns), frame_id="camera", width=w, height=h,
                                                  encoding="16UC1", step=2 * w, data=c.depth_mm.tobytes()), ns)
        base_T_cam = np.asarray(f.base_T_cam, float)
        if c.base_T_tool is not None:
            tool_T_cam = c.tool_T_cam if c.tool_T_cam is not None else np.linalg.inv(c.base_T_tool) @ base_T_cam
            tf = FrameTransforms(transforms=[_transform("base", "tool", c.base_T_tool, ns),
                                             _transform("tool", "camera", tool_T_cam, ns)])
            pose = PoseInFrame(timestamp=_stamp(ns), frame_id="base")
            _set_pose(pose.pose, c.base_T_tool)
        else:
            tf = FrameTransforms(transforms=[_transform("base", "camera", base_T_cam, ns)])
            pose = PoseInFrame(timestamp=_stamp(ns), frame_id="base")
            _set_pose(pose.pose, base_T_cam)  # no arm reported: the camera pose stands in
        self._write("/tf", tf, ns)
        self._write("/tool/pose", pose, ns)
        if c.joint_positions is not None and c.joint_names:
            self._write("/arm/joints", JointStates(timestamp=_stamp(ns), joints=[
                JointState(name=n, position=float(q)) for n, q in zip(c.joint_names, c.joint_positions)]), ns)
        entities = []
        if c.mesh_vertices is not None and c.mesh_faces is not None:
            tri = TriangleListPrimitive(color=Color(r=0.15, g=0.3, b=0.85, a=1.0))
            tri.pose.orientation.w = 1.0
            for x, y, z in c.mesh_vertices.astype(float):
                p = tri.points.add()
                p.x, p.y, p.z = x, y, z
            tri.indices.extend(c.mesh_faces.ravel().tolist())
            entities.append(SceneEntity(timestamp=_stamp(ns), frame_id="base", id="cloth", frame_locked=True, triangles=[tri]))
        if c.skeleton is not None:
            line = LinePrimitive(type=LinePrimitive.LINE_STRIP, thickness=0.02, color=Color(r=0.8, g=0.8, b=0.8, a=1.0))
            line.pose.orientation.w = 1.0
            for x, y, z in c.skeleton.astype(float):
                p = line.points.add()
                p.x, p.y, p.z = x, y, z
            entities.append(SceneEntity(timestamp=_stamp(ns), frame_id="base", id="arm", frame_locked=True, lines=[line]))
        if entities:
            self._write("/scene", SceneUpdate(entities=entities), ns)
        if c.stage in ("flat", "wrinkled"):
            self._json("/trial/metrics", {"step": c.step, "stage": c.stage, "coverage": c.coverage,
                                          "relative_coverage": c.relative_coverage, "full_coverage": c.full_coverage}, ns)

    def decision(self, d: Decision) -> None:
        ns = d.wall_ns
        self._json("/trial/action", d.info(), ns)
        overlay = CompressedImage(timestamp=_stamp(ns), frame_id="camera", data=d.overlay_jpeg, format="jpeg")
        self._write("/overlay/image", overlay, ns)
        if d.wrinkle_map is not None:
            self._json("/perception/wrinkle_map", {"step": d.step, "decided_on_frame": d.decided_on.index} | d.wrinkle_map, ns)
        self._json("/trial/metrics", {"step": d.step, "stage": "after_drag", "coverage": d.record.coverage,
                                      "relative_coverage": d.record.relative_coverage,
                                      "full_coverage": d.decided_on.full_coverage}, ns)
        start = np.asarray(d.record.start_base, float)
        direction = np.asarray(d.record.direction_base, float)
        n = float(np.linalg.norm(direction))
        if n > 0:
            direction = direction / n
            # ArrowPrimitive points along its pose's +x: rotate +x onto the drag direction.
            x = direction
            z = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
            y = np.cross(z, x)
            y /= np.linalg.norm(y)
            T = np.eye(4)
            T[:3, :3] = np.column_stack([x, y, np.cross(x, y)])
            T[:3, 3] = start
            arrow = ArrowPrimitive(shaft_length=float(d.drag_distance_m or 0.08), shaft_diameter=0.006,
                                   head_length=0.02, head_diameter=0.015, color=PERSON_COLOR)
            _set_pose(arrow.pose, T)
            self._write("/scene", SceneUpdate(entities=[SceneEntity(timestamp=_stamp(ns), frame_id="base", id="drag",
                                                                    frame_locked=True, arrows=[arrow])]), ns)

    def step_end(self, step: int, c: Capture) -> None:
        self._json("/trial/step_end", {"step": step}, time.time_ns())
        self._w.flush()  # closes the chunk and hands it to the OS: a SIGKILL now loses nothing

    def close(self, result: dict[str, Any] | None, error: str | None, stats: dict[str, Any] | None = None) -> None:
        try:
            if stats:  # what the recording cost the trial (seconds on the trial's thread)
                self._w.add_metadata("recording", {k: str(v) for k, v in stats.items()})
            if result is not None or error is not None:
                payload = {"error": error} if result is None else dict(result) | ({"error": error} if error else {})
                payload.pop("config", None)  # attached already
                self._json("/trial/result", payload, time.time_ns())
            self._w.finish()
        finally:
            self._file.close()


def _mcap_version() -> str:
    try:
        from importlib.metadata import version

        return version("mcap")
    except Exception:
        return "?"
