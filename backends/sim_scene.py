"""What the simulated workcells' scenes share (each backend's SceneConfig adds its own
renderer's lights and its physics step): the table, the floor, the eye-in-hand camera and
the robot. The same numbers on both engines, so that a trial sees the same cell."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flatten import robot_model


@dataclass
class SimSceneConfig:
    # table: a box whose top face is at table_top_z, spanning table_x x table_y
    table_top_z: float = 0.0
    table_x: tuple[float, float] = (0.15, 0.95)
    table_y: tuple[float, float] = (-0.5, 0.5)
    table_rgb: tuple[float, float, float] = (0.74, 0.73, 0.70)  # pale, unsaturated grey
    table_friction: float = 0.3  # ball on table (the cloth's friction lives in the cloth's own simulation)
    floor_z: float = -0.75
    floor_rgb: tuple[float, float, float] = (0.30, 0.29, 0.28)
    shadows: bool = True
    # eye-in-hand camera (mounted on the URDF link `camera_optical`)
    width: int = 720
    height: int = 720
    fovy_deg: float = 60.0
    near: float = 0.02
    far: float = 4.0
    robot_urdf: str | None = None  # default: robot_model.panda_finger_urdf()
    q_init: np.ndarray = field(default_factory=lambda: robot_model.Q_READY.copy())
