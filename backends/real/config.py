"""The real cell's configuration (`conf/backend/real.yaml`) and its validation.

Every value is checked against the safety envelope (`SafetyConfig`), and the envelope
against `HARD_LIMITS`, which no config can widen. A mistake is a one-line UsageError
naming `backend.KEY`, before anything connects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from flatten.checked_dataclass import dataclass_from
from flatten.errors import UsageError

# The observe pose of the simulated cells (camera 0.45 m above (0.5, 0), looking straight
# down, image up along +x): the Panda/FR3 kinematics are the same, so it is a sane start;
# teach your own with backend.robot.observe_q.
OBSERVE_Q = (-0.0452, -0.3864, 0.0409, -2.3731, 0.0168, 1.9869, 2.3421)

# Limits of the envelope itself: safety.* may tighten them, never widen them.
HARD_LIMITS = {
    "max_speed": 0.25,  # m/s, any Cartesian motion of the tool
    "max_joint_speed": 0.5,  # relative dynamics factor of joint motions
    "max_drag_distance": 0.30,  # m
    "max_press_depth": 0.02,  # m below the measured surface
    "max_press_force": 20.0,  # N
    "max_collision_torque_nm": 60.0,  # Nm, every joint
    "max_collision_force_n": 60.0,  # N (and Nm), every axis
    "max_tilt_deg": 45.0,  # tool axis from straight down
}


@dataclass(frozen=True)
class SafetyConfig:
    """The envelope: the tool point (finger ball centre) stays inside the box
    workspace_x x workspace_y x (table_z + workspace_z), in the robot base frame."""

    workspace_x: tuple[float, float] = (0.25, 0.75)
    workspace_y: tuple[float, float] = (-0.35, 0.35)
    workspace_z: tuple[float, float] = (0.0, 0.60)  # above the table top
    max_speed: float = 0.10
    max_joint_speed: float = 0.3
    max_drag_distance: float = 0.15
    max_press_depth: float = 0.01
    max_press_force: float = 10.0
    max_collision_torque_nm: float = 40.0
    max_collision_force_n: float = 40.0
    max_tilt_deg: float = 35.0

    def __post_init__(self) -> None:
        for key in ("workspace_x", "workspace_y", "workspace_z"):
            lo, hi = getattr(self, key)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"SafetyConfig.{key} must be [min, max] with min < max, got {[lo, hi]}")
        for key, hard in HARD_LIMITS.items():
            value = getattr(self, key)
            if not 0 < value <= hard:
                raise ValueError(f"SafetyConfig.{key} must be in (0, {hard}] (a hard limit), got {value}")


@dataclass(frozen=True)
class RobotConfig:
    driver: str = "franky"  # franky: FR3 (libfranka 0.21 protocol); panda_py: Panda FER (libfranka < 0.10)
    host: str = "172.16.0.2"
    realtime: str = "enforce"  # enforce (a PREEMPT_RT kernel) or ignore (franky-sim, a plain kernel)
    observe_q: tuple[float, ...] = OBSERVE_Q
    joint_speed: float = 0.15  # relative dynamics factor of the joint motion to the observe pose
    flange_T_tool: tuple[tuple[float, ...], ...] | None = None  # 4x4; None: data/finger/finger.urdf
    tool_T_cam: tuple[tuple[float, ...], ...] | None = None  # nominal camera mounting (4x4) for
    # calibration=ground_truth; None: a measured hand_eye.yaml is required
    translational_stiffness: float = 1500.0  # N/m, x and y of the Cartesian impedance
    z_stiffness: float = 1000.0  # N/m along z (the pressing spring)
    rotational_stiffness: float = 40.0  # Nm/rad
    friction_coulomb_nm: tuple[float, ...] = (0.0,) * 7  # joint friction feed-forward (franky), Nm
    collision_torque_nm: tuple[float, ...] = (20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0)
    collision_force_n: tuple[float, ...] = (20.0, 20.0, 20.0, 25.0, 25.0, 25.0)
    control_period_s: float = 0.01  # how often the Cartesian target is streamed
    # (protocol.view=follow) where the table point under the image's centre may go when the
    # observe pose moves over the cloth: keep it where the view does not take in the robot
    # (the simulated cells': x from 0.46 m). Each moved pose passes the envelope too.
    observe_region_x: tuple[float, float] = (0.46, 0.65)
    observe_region_y: tuple[float, float] = (-0.2, 0.2)

    def __post_init__(self) -> None:
        for key in ("observe_region_x", "observe_region_y"):
            region = getattr(self, key)
            try:
                lo, hi = (float(v) for v in region)
            except (TypeError, ValueError):
                lo = hi = math.nan
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"RobotConfig.{key} must be [min, max] in m with min <= max, got {region!r}")
        if self.driver not in ("franky", "panda_py"):
            raise ValueError(f"RobotConfig.driver must be franky or panda_py, got {self.driver!r}")
        if self.realtime not in ("enforce", "ignore"):
            raise ValueError(f"RobotConfig.realtime must be enforce or ignore, got {self.realtime!r}")
        if len(self.observe_q) != 7 or not all(math.isfinite(float(q)) for q in self.observe_q):
            raise ValueError(f"RobotConfig.observe_q must be 7 joint angles (rad), got {list(self.observe_q)}")
        for key in ("flange_T_tool", "tool_T_cam"):
            if getattr(self, key) is not None:
                check_pose_matrix(getattr(self, key), f"RobotConfig.{key}")
        for key in ("translational_stiffness", "z_stiffness", "rotational_stiffness", "control_period_s",
                    "joint_speed"):
            if not getattr(self, key) > 0:
                raise ValueError(f"RobotConfig.{key} must be positive, got {getattr(self, key)}")
        if len(self.friction_coulomb_nm) != 7 or not all(0 <= f <= 5 for f in self.friction_coulomb_nm):
            raise ValueError("RobotConfig.friction_coulomb_nm must be 7 values in [0, 5] Nm, "
                             f"got {list(self.friction_coulomb_nm)}")
        if len(self.collision_torque_nm) != 7 or len(self.collision_force_n) != 6:
            raise ValueError("RobotConfig.collision_torque_nm needs 7 values and collision_force_n 6")
        if not 0.001 <= self.control_period_s <= 0.05:
            raise ValueError(f"RobotConfig.control_period_s must be in [0.001, 0.05], got {self.control_period_s}")


@dataclass(frozen=True)
class PressConfig:
    """One press-and-drag: approach above the surface point, descend, press (the impedance
    target `press_depth` below the surface, the normal force bounded by `press_force`),
    drag at `drag_speed`, lift. Speeds are the peak speeds of minimum-jerk profiles."""

    approach_height: float = 0.05  # m, ball bottom above the surface before descending
    move_speed: float = 0.08  # m/s, approach and lift
    descend_speed: float = 0.02  # m/s, the last approach_height down to the surface
    press_depth: float = 0.004  # m, target below the measured surface
    press_force: float = 4.0  # N, bound of the commanded normal force
    press_time: float = 0.3  # s held at depth before the drag
    drag_speed: float = 0.03  # m/s
    lift_height: float = 0.05  # m above the surface after the drag

    def __post_init__(self) -> None:
        for f in fields(self):
            if not getattr(self, f.name) > 0:
                raise ValueError(f"PressConfig.{f.name} must be positive, got {getattr(self, f.name)}")


@dataclass(frozen=True)
class CameraConfig:
    serial: str = ""  # the D435's serial number; "" takes the only one connected
    playback: str | None = None  # a .db3 recording (SDK 2.58+) instead of a live camera
    width: int = 1280
    height: int = 720
    fps: int = 30
    warmup_frames: int = 30  # live: frames dropped at start while auto-exposure settles
    timeout_s: float = 5.0
    rehearsal: bool = False  # the dress rehearsal against franky-sim: frames drawn from the arm's pose
    rehearsal_latency_s: float = 0.07  # exposure to hand-over of a rehearsal frame (a D435 over USB)

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0 or self.fps <= 0:
            raise ValueError(f"CameraConfig.width, height, fps must be positive, got {self.width}, {self.height}, {self.fps}")
        if self.warmup_frames < 0 or not self.timeout_s > 0:
            raise ValueError("CameraConfig.warmup_frames must be >= 0 and timeout_s positive")
        if not isinstance(self.rehearsal, bool):
            raise ValueError(f"CameraConfig.rehearsal must be true or false, got {self.rehearsal!r}")
        if not 0 <= self.rehearsal_latency_s <= 1.0:
            raise ValueError(f"CameraConfig.rehearsal_latency_s must be in [0, 1] s, got {self.rehearsal_latency_s}")
        if self.rehearsal and self.playback is not None:
            raise ValueError("CameraConfig.rehearsal and playback exclude each other: pick one")
        if self.playback is not None and not str(self.playback).endswith(".db3"):
            raise ValueError(f"CameraConfig.playback must be a .db3 recording (SDK 2.58+), got {self.playback!r}")


@dataclass(frozen=True)
class RealConfig:
    dry_run: bool = False  # run everything (connect, perceive, check) but send no motion
    confirm: str = "ask"  # ask: the operator's steps wait for Enter; auto: unattended runs
    table_z: float = 0.0  # table top in the robot base frame (m)
    robot: RobotConfig = field(default_factory=RobotConfig)
    press: PressConfig = field(default_factory=PressConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)

    @classmethod
    def from_dict(cls, values: dict[str, Any], cloth: Any = None) -> RealConfig:
        """`cloth` (a simulator's ClothSpec) is not the real cell's to choose: whatever cloth
        lies on its table is the one (the registry hands every backend the same arguments)."""
        values = dict(values)
        nested: dict[str, Any] = {}
        for key, target in (("robot", RobotConfig), ("press", PressConfig), ("safety", SafetyConfig),
                            ("camera", CameraConfig)):
            raw = dict(values.pop(key, None) or {})
            for matrix_key in ("flange_T_tool", "tool_T_cam"):
                if isinstance(raw.get(matrix_key), list):
                    raw[matrix_key] = tuple(tuple(r) if isinstance(r, list) else r for r in raw[matrix_key])
            nested[key] = dataclass_from(target, raw, f"backend.{key}")
        config = replace(dataclass_from(cls, values, "backend"), **nested)
        if config.confirm not in ("ask", "auto"):
            raise UsageError(f"backend.confirm must be ask or auto, got {config.confirm!r}")
        if not isinstance(config.dry_run, bool):
            raise UsageError(f"backend.dry_run must be true or false, got {config.dry_run!r}")
        if not math.isfinite(config.table_z):
            raise UsageError(f"backend.table_z must be a number (m), got {config.table_z!r}")
        if config.camera.playback is not None and not Path(config.camera.playback).is_file():
            raise UsageError(f"backend.camera.playback: no such recording {config.camera.playback!r}")
        if config.camera.rehearsal:
            from .d435 import d435_intrinsics

            try:
                d435_intrinsics(config.camera.width, config.camera.height)
            except ValueError as err:
                raise UsageError(str(err)) from None
        check_within_envelope(config)
        return config


def check_pose_matrix(value: Any, name: str) -> np.ndarray:
    try:
        T = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 4x4 matrix of numbers") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]):
        raise ValueError(f"{name} must be a 4x4 homogeneous matrix")
    if not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-4) or np.linalg.det(T[:3, :3]) < 0:
        raise ValueError(f"{name}'s rotation is not orthonormal")
    return T


def check_within_envelope(config: RealConfig) -> None:
    """The motion settings must fit the envelope (one-line UsageError naming the key)."""
    s, p, r = config.safety, config.press, config.robot
    checks = [
        ("press.move_speed", p.move_speed, "safety.max_speed", s.max_speed),
        ("press.descend_speed", p.descend_speed, "safety.max_speed", s.max_speed),
        ("press.drag_speed", p.drag_speed, "safety.max_speed", s.max_speed),
        ("press.press_depth", p.press_depth, "safety.max_press_depth", s.max_press_depth),
        ("press.press_force", p.press_force, "safety.max_press_force", s.max_press_force),
        ("robot.joint_speed", r.joint_speed, "safety.max_joint_speed", s.max_joint_speed),
        ("robot.collision_torque_nm", max(r.collision_torque_nm), "safety.max_collision_torque_nm",
         s.max_collision_torque_nm),
        ("robot.collision_force_n", max(r.collision_force_n), "safety.max_collision_force_n",
         s.max_collision_force_n),
    ]
    for key, value, limit_key, limit in checks:
        if value > limit:
            raise UsageError(f"backend.{key}={value} exceeds backend.{limit_key}={limit} (the safety envelope)")
    if min(r.collision_torque_nm) <= 0 or min(r.collision_force_n) <= 0:
        raise UsageError("backend.robot.collision_torque_nm and collision_force_n must be positive")
    if r.collision_force_n[2] < 2 * p.press_force:
        raise UsageError(f"backend.robot.collision_force_n[2]={r.collision_force_n[2]} must be at least twice "
                         f"backend.press.press_force={p.press_force}, or every press trips the collision reflex")
    if p.approach_height + config.table_z > config.table_z + s.workspace_z[1]:
        raise UsageError(f"backend.press.approach_height={p.approach_height} leaves the workspace "
                         f"(backend.safety.workspace_z max {s.workspace_z[1]} above the table)")
