"""What the simulated workcells' scenes share (each backend's SceneConfig adds its own
renderer's lights and its physics step): the table, the floor, the eye-in-hand camera and
the robot. The same numbers on both engines, so that a trial sees the same cell."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from backends.panda import robot_model


@dataclass
class SimSceneConfig:
    # table: a box whose top face is at table_top_z, spanning table_x x table_y. A 1.6 m x 2.6 m
    # bench with the robot mounted on it (base at the origin): in front of the base the arm
    # presses up to 0.75 m out in x and in |y| (an IK sweep at press height), and a towel it can
    # still touch lies within its diagonal (0.5 m) of such a press, so no towel reaches an edge
    # (tests/backends/test_sapien_rigid.py checks it). A towel must not reach an edge: Bullet's
    # cloth blows up where it hangs over one (tests/backends/test_pybullet_towel.py; on a smaller
    # table every sim_unstable trial of a PyBullet study had the towel at an edge).
    table_top_z: float = 0.0
    table_x: tuple[float, float] = (-0.3, 1.3)
    table_y: tuple[float, float] = (-1.3, 1.3)
    table_rgb: tuple[float, float, float] = (0.74, 0.73, 0.70)  # pale, unsaturated grey
    finger_table_friction: float = 0.3  # the finger ball on the table (the cloth's frictions are its own simulation's)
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
