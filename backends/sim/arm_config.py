"""What the simulated arm can be told: `ArmConfig` (backend.arm: its gains, the observe pose,
point-to-point motions) and `PressDragConfig` (backend.press: the press-and-drag). Every value
error names the backend.* key; no engine is imported here."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from backends.sim.gains import ImpedanceGains


@dataclass
class ArmConfig:
    gains: ImpedanceGains = field(default_factory=lambda: ImpedanceGains(
        stiffness=np.array([2000.0, 2000.0, 2000.0, 100.0, 100.0, 100.0]),
        damping_ratio=1.0, nullspace_stiffness=5.0, max_force=60.0, max_moment=10.0))
    # observe pose: camera optical centre this high above the table, above this point,
    # looking straight down with the image's up direction along +x (away from the robot).
    # 0.6 m sees 0.69 m of table (60 deg): drags slide the cloth, and at 0.45 m (0.52 m of
    # table for a 0.35 m cloth) a slid cloth left the view, which counted as lost coverage.
    observe_xy: tuple[float, float] = (0.5, 0.0)
    observe_height: float = 0.6
    observe_image_up: tuple[float, float, float] = (1.0, 0.0, 0.0)
    # where protocol.view follow may move the observe pose (base frame, m; a point outside is
    # taken to the nearest inside): the 0.69 m view must not take in the robot's base, whose
    # link0 reaches ~0.11 m in front of the origin (x >= 0.46 keeps the view's near edge 1 cm
    # clear of it). Seen, the base is not the table's colour, so the segmentation counts it as
    # cloth: with the view at x = 0.39 a towel of mesh R 0.986 read R 1.086, "flat".
    observe_region_x: tuple[float, float] = (0.46, 0.9)
    observe_region_y: tuple[float, float] = (-0.6, 0.6)
    # point-to-point motions
    move_speed: float = 0.25  # m/s, mean speed along the path
    turn_speed: float = 1.0  # rad/s, mean angular speed
    settle_pos_tol: float = 5e-4  # m
    settle_rot_tol: float = 5e-3  # rad
    settle_vel_tol: float = 5e-3  # m/s
    settle_timeout: float = 2.0  # s
    # Coverage is compared between captures from the observe pose, so home() must end there
    # (the study's captures all came within 2 mm and 0.2 deg); off by more, it moves again in
    # joint space at `joint_speed` (rad/s, the fastest joint's mean) with `joint_stiffness`.
    observe_pos_tol: float = 3e-3  # m
    observe_rot_tol: float = 0.0175  # rad (1 deg)
    joint_speed: float = 0.5
    joint_stiffness: tuple[float, ...] = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)  # N m / rad
    # move_to in free space: "kinematic" (inverse kinematics along the path, ends at rest on the
    # pose; a pose the path cannot reach by IK falls back to "simulated") or "simulated" (the
    # impedance controller integrated at the physics rate, as a real arm tracks the path).
    free_space: str = "kinematic"

    def __post_init__(self) -> None:
        for name in ("observe_region_x", "observe_region_y"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ValueError(f"backend.arm.{name} must be [low, high] with low <= high, got [{lo}, {hi}]")
        if not (self.observe_region_x[0] <= self.observe_xy[0] <= self.observe_region_x[1]
                and self.observe_region_y[0] <= self.observe_xy[1] <= self.observe_region_y[1]):
            raise ValueError(f"backend.arm.observe_xy {list(self.observe_xy)} must lie in observe_region_x "
                             f"{list(self.observe_region_x)} and observe_region_y {list(self.observe_region_y)}")
        if self.free_space not in ("kinematic", "simulated"):
            raise ValueError(f"backend.arm.free_space must be kinematic or simulated, got {self.free_space!r}")


@dataclass
class PressDragConfig:
    approach_height: float = 0.06  # ball bottom above the expected surface before descending
    # The descent is a min-jerk move at `descend_speed` that comes to rest `touch_gap` above
    # the expected surface (start z); from there the target creeps down at `touch_speed`
    # until the contact force exceeds `contact_force`. Rigid contacts: the first step of
    # contact sees an impulse of about Lambda_zz * speed (Lambda_zz ~ 10 kg for this URDF),
    # i.e. ~4.5 N at 1 mm/s (PhysX). Pass the table plane (or the measured depth) as start
    # z: the farther the real surface lies below it, the longer the creep.
    surface_z: float | None = None  # expected surface height; None: the table top (the
    # rigid world only knows the table: the cloth lives in its own simulation)
    descend_speed: float = 0.05  # m/s
    touch_gap: float = 0.001  # m
    touch_speed: float = 0.001  # m/s (PyBullet's arm defaults to 4 mm/s: its cloth is
    # stepped from pinch_gap on, and a slow creep costs cloth time)
    max_overtravel: float = 0.03  # m below the expected surface before giving up
    contact_force: float = 0.5  # N: measured normal force that counts as touching
    press_force: float = 4.0  # N: commanded normal force while dragging
    max_force: float = 10.0  # N: saturation of the commanded normal force
    z_stiffness: float = 400.0  # N/m along z while in contact
    press_ramp: float = 0.3  # s to ramp the commanded penetration up
    drag_speed: float = 0.05  # m/s mean speed of the drag
    settle_time: float = 0.3  # s held at the end of the drag
    lift_speed: float = 0.08  # m/s
    return_to_observe: bool = True

    def __post_init__(self) -> None:
        positive = ("approach_height", "descend_speed", "touch_speed", "max_overtravel", "contact_force", "press_force",
                    "max_force", "z_stiffness", "press_ramp", "drag_speed", "lift_speed")
        for name in (*positive, "touch_gap", "settle_time"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"backend.press.{name} must be a number, got {value!r}")
            if value < 0 or (value == 0 and name in positive):
                raise ValueError(f"backend.press.{name} must be {'> 0' if name in positive else '>= 0'}, got {value}")
        if self.touch_gap >= self.approach_height:
            raise ValueError(f"backend.press.touch_gap ({self.touch_gap} m) must be below approach_height "
                             f"({self.approach_height} m): the descent ends touch_gap above the surface")
