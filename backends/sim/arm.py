"""The simulated Panda + finger, engine-independent: Cartesian impedance control in the loop,
smooth target paths, press-and-drag, step hooks. The SAPIEN and PyBullet arms are thin
adapters over this class; press_drag means the same on both.

Every physics step: read q, qdot from the engine -> `CartesianImpedanceController.torque`
on the Pinocchio model of the same URDF -> `apply_torque` -> `step_physics` -> step hooks.
Motions (`move_to`, `press_drag`, `home`) only move the controller's target along smooth
(minimum-jerk) paths; the contact with the table is whatever the engine makes of it.

An adapter implements the physics side (`ImpedanceArm`'s abstract methods): q(), qd(),
set_joint_state(q), apply_torque(tau), ball_state(), normal_force(); the engine's scene
object offers urdf_path, step(), pass_time(seconds), time, timestep and table_top_z.

Free-space moves (`move_to`: above a press point, back to the observe pose, calibration
views) are kinematic by default (`ArmConfig.free_space`): nothing touches anything there, so
the tool follows the same min-jerk path by inverse kinematics, the hooks see it at their own
rate and time passes, but neither the controller nor the rigid world is integrated. Descent,
touch-down, press, drag and lift always run under the impedance controller.

Step hooks let the cloth simulation run alongside: `add_step_hook(fn, every=N)` calls
`fn(t, ball_pos, ball_vel)` every N physics steps with the ball centre position and
velocity in the base frame (m, m/s) and the simulated time t (s).
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
import pinocchio as pin

from backends.panda import robot_model
from backends.panda.kinematics import ArmModel, IKError, pose_error
from backends.panda.motion import min_jerk
from backends.sim.control import (
    CartesianImpedanceController,
    ControllerState,
    ImpedanceGains,
    joint_impedance_torque,
)
from flatten import hal
from flatten.checked_dataclass import dataclass_from
from flatten.cloth import ClothSpec
from flatten.errors import UsageError
from flatten.geometry import rot_z
from flatten.metrics import top_down_area
from flatten.operators import CrumpleMotion, CrumpleStyle, PalmGesture, plan_wrinkles

StepHook = Callable[[float, np.ndarray, np.ndarray], None]
# Turns of the tool about the vertical a press may use, smallest first (the finger is round).
PRESS_YAWS = (0.0, np.pi / 2, -np.pi / 2, np.pi)


def look_down_pose(position, image_up=(1.0, 0.0, 0.0)) -> np.ndarray:
    """base_T_frame with z pointing down (-z_base) and -y (image up) along `image_up`."""
    up = np.asarray(image_up, float)
    up = up - up[2] * np.array([0, 0, 1.0])
    up /= np.linalg.norm(up)
    z = np.array([0.0, 0.0, -1.0])
    y = -up
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = position
    return T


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


@dataclass(frozen=True)
class DragResult(hal.DragResult):
    """`hal.DragResult` (start/end: the ball's lowest point when it touched down and when
    the drag ended, base frame; max_normal_force: largest per-step contact force, N) plus
    what the simulation can tell."""

    requested: np.ndarray = field(default_factory=lambda: np.zeros(3))  # direction * distance
    displacement: np.ndarray = field(default_factory=lambda: np.zeros(3))  # end - start
    max_normal_force_filtered: float = 0.0  # 20 ms moving average (a load cell's view)
    mean_normal_force: float = 0.0  # mean over the drag
    duration: float = 0.0  # simulated seconds, approach to return
    log: dict = field(default_factory=dict)  # per physics step: t, ball (centre, world),
    # force_z (N), phase (0 approach, 1 descend + press, 2 drag, 3 lift, 4 return)

    @property
    def contact(self) -> bool:
        return self.completed

    @property
    def error(self) -> float:
        """Horizontal distance between the achieved and the requested displacement (m)."""
        return float(np.linalg.norm((self.displacement - self.requested)[:2]))


def tuples(d: dict[str, Any]) -> dict[str, Any]:
    """YAML lists -> tuples (the config dataclasses take tuples)."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


def backend_config_from(cls: type[Any], values: dict[str, Any], nested: dict[str, type[Any]]) -> Any:
    """A backend's frozen config dataclass from its YAML dict: the `nested` groups (e.g.
    cloth, crumple) parsed into their own dataclasses first, every error one line."""
    values = dict(values)
    parsed: dict[str, Any] = {key: dataclass_from(target, values.pop(key, {}) or {}, f"backend.{key}")
              for key, target in nested.items()}
    return replace(dataclass_from(cls, values, "backend"), **parsed)


OLD_CLOTH_SECTION = ("backend.cloth is gone: the cloth's physics is cloth.* (conf/cloth/, e.g. cloth.friction_table=0.5), "
                     "the engine's own settings backend.solver.* (e.g. backend.solver.resolution=20)")


def solver_params_from(cls: type[Any], spec: ClothSpec, solver: dict[str, Any], physical: dict[str, str]) -> Any:
    """An engine's cloth parameters: `cls.from_spec(spec, **solver)`, where `solver` is the
    backend's `solver:` section (the engine's own settings) and `physical` maps the fields that
    follow from the cloth to the cloth.* key that sets them. A null setting is the engine's
    own default (the YAML lists a key whose default depends on another). Every error is one line."""
    solver = {key: value for key, value in (solver or {}).items() if value is not None}
    allowed = {f.name for f in fields(cls)} - set(physical)
    defaults = {f.name: f.default for f in fields(cls)}
    for key in sorted(solver):
        if key in physical:
            raise UsageError(f"backend.solver.{key} follows from the cloth: set cloth.{physical[key]} instead "
                             "(conf/cloth/)")
        if key not in allowed:
            raise UsageError(f"unknown key backend.solver.{key}; backend.solver takes: {', '.join(sorted(allowed))}")
        # from_spec computes with some settings (the grid's spacing from resolution) before the
        # dataclass checks them, so a word where a number belongs is refused here, by the default's kind
        default, value = defaults.get(key), solver[key]
        if isinstance(default, int) and not isinstance(default, bool) and (isinstance(value, bool)
                                                                           or not isinstance(value, int)):
            raise UsageError(f"backend.solver.{key} must be an integer, got {value!r}")
        if isinstance(default, float) and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise UsageError(f"backend.solver.{key} must be a number, got {value!r}")
    try:
        return cls.from_spec(spec, **tuples(solver))
    except (TypeError, ValueError) as err:
        raise UsageError(str(err).replace(f"{cls.__name__}.", "backend.solver.")) from None


def simulated_config_from(cls: type[Any], values: dict[str, Any], cloth: ClothSpec | None, params_cls: type[Any],
                          physical: dict[str, str]) -> Any:
    """A simulated backend's config from its YAML dict: `crumple` parsed, and the `solver:`
    section with `cloth` (default: the towel) made into the engine's cloth parameters."""
    values = dict(values)
    solver = values.pop("solver", None)
    if "cloth" in values:
        raise UsageError(OLD_CLOTH_SECTION)
    config = backend_config_from(cls, values, {"crumple": CrumpleMotion})
    return replace(config, cloth=solver_params_from(params_cls, cloth or ClothSpec(), solver, physical))


def check_override_keys(config: Any, targets: dict[str, type]) -> None:
    """Refuse an unknown key in the dict fields of a backend config (`scene`, `arm`,
    `press`, ...) in one line naming it."""
    for key, target in targets.items():
        allowed = {f.name for f in fields(target)}
        unknown = sorted(set(getattr(config, key)) - allowed)
        if unknown:
            raise UsageError(f"unknown key backend.{key}.{unknown[0]}; it takes: {', '.join(sorted(allowed))}")
        try:  # the values' own checks (e.g. backend.arm.free_space), before anything starts
            target(**tuples(getattr(config, key)))
        except (TypeError, ValueError) as err:
            raise UsageError(str(err)) from None


class ImpedanceArm(hal.Arm):
    """Panda + finger under Cartesian impedance control, on any physics engine.

    `scene` (kept as `self.workcell`) is the engine's rigid world: urdf_path, step() (one
    physics step), time, timestep (s), table_top_z (m, base frame). A subclass implements
    the joint-level adapter below."""

    # --- the physics adapter --------------------------------------------------------------
    @abstractmethod
    def q(self) -> np.ndarray: ...

    @abstractmethod
    def qd(self) -> np.ndarray: ...

    @abstractmethod
    def set_joint_state(self, q: np.ndarray) -> None:
        """Teleport the joints to q, at rest."""

    @abstractmethod
    def apply_torque(self, tau: np.ndarray) -> None: ...

    @abstractmethod
    def ball_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Ball centre position and velocity in the world (= base) frame."""

    @abstractmethod
    def normal_force(self) -> float:
        """Upward contact force on the finger ball from the table in the last step (N)."""

    def step_physics(self) -> None:
        self.workcell.step()

    @property
    def time(self) -> float:
        return self.workcell.time

    @property
    def timestep(self) -> float:
        return self.workcell.timestep

    @property
    def table_top_z(self) -> float:
        return self.workcell.table_top_z

    # --- set-up ---------------------------------------------------------------------------
    def __init__(self, scene: Any, joint_names: list[str], engine: str,
                 config: ArmConfig | None = None, press: PressDragConfig | None = None):
        self.workcell = scene
        self.press_defaults = press or PressDragConfig()
        self.config = cfg = config or ArmConfig()
        self.model = ArmModel(scene.urdf_path, robot_model.TOOL_FRAME)
        if list(joint_names) != self.model.joint_names:
            raise RuntimeError(f"joint order differs: {engine} {list(joint_names)}, Pinocchio "
                               f"{self.model.joint_names}")
        self.controller = CartesianImpedanceController(self.model, cfg.gains)
        self.base_gains = cfg.gains
        self.dt = self.timestep
        self.tool_T_cam = robot_model.tool_T_cam()
        self._hooks: list[tuple[StepHook, int]] = []
        self._trace: dict[str, list] | None = None  # filled by step() during press_drag
        self._phase = 0
        # the last drag press_yaw solved, ((start xy, end xy), yaw): press_drag follows press_refusal
        self._press_yaw_of: tuple[tuple, float | None] | None = None
        self.steps = 0
        q = self.q()
        self.target = self.model.fk(q)
        self.target_twist = np.zeros(6)
        self.target_accel = np.zeros(6)
        self.controller.q_nullspace = q.copy()
        self._observe_xy = (float(cfg.observe_xy[0]), float(cfg.observe_xy[1]))  # observe_over moves it
        self._q_observe: np.ndarray | None = None

    # --- state ----------------------------------------------------------------------------
    def joint_state(self) -> hal.JointState:
        q = self.q()
        return hal.JointState(list(self.model.joint_names), np.asarray(q, float),
                              np.vstack([self.model.joint_origins(q), self.tool_pose()[:3, 3]]))

    def tool_pose(self) -> np.ndarray:
        """base_T_tool (4x4): the ball centre frame `finger_tip`."""
        return self.model.fk(self.q())

    def camera_pose(self) -> np.ndarray:
        """base_T_cam (4x4, OpenCV optical frame) = base_T_tool @ tool_T_cam."""
        return self.tool_pose() @ self.tool_T_cam

    # --- hooks and stepping ---------------------------------------------------------------
    def add_step_hook(self, hook: StepHook, every: int = 1) -> None:
        """Call hook(t, ball_pos_world, ball_vel_world) every `every` physics steps."""
        self._hooks.append((hook, max(1, int(every))))

    def remove_step_hook(self, hook: StepHook) -> None:
        self._hooks = [(h, n) for h, n in self._hooks if h is not hook]

    def step(self, n: int = 1) -> None:
        """n physics steps with the controller in the loop, target held fixed."""
        for _ in range(n):
            self._advance(self.controller.torque(self.q(), self.qd(), self.target, self.target_twist,
                                                 dt=self.dt, target_accel=self.target_accel))

    def _advance(self, tau: np.ndarray) -> None:
        """One physics step under joint torques `tau`, traced and hooked."""
        self.apply_torque(tau)
        self.step_physics()
        self.steps += 1
        if self._trace is not None:
            self._trace["t"].append(self.time)
            self._trace["ball"].append(self.ball_state()[0])
            self._trace["force_z"].append(self.normal_force())
            self._trace["phase"].append(self._phase)
        for hook, every in self._hooks:
            if self.steps % every == 0:
                pos, vel = self.ball_state()
                hook(self.time, pos, vel)

    def hold(self, duration: float) -> None:
        self._stop_target()
        self.step(max(1, round(duration / self.dt)))

    def reset(self, q: np.ndarray | None = None) -> None:
        """Teleport the arm to q (default: the observe configuration), at rest."""
        q = self.observe_configuration() if q is None else np.asarray(q, float)
        self.set_joint_state(q)
        self.target = self.model.fk(q)
        self._stop_target()
        self.controller.q_nullspace = q.copy()
        self.controller.reset()

    # --- poses ----------------------------------------------------------------------------
    def observe_camera_pose(self) -> np.ndarray:
        """base_T_cam wanted at the observe pose: straight down, `observe_height` up."""
        c = self.config
        p = [self._observe_xy[0], self._observe_xy[1], self.table_top_z + c.observe_height]
        return look_down_pose(p, c.observe_image_up)

    def observe_over(self, xy: tuple[float, float] | None) -> str | None:
        """hal.Arm.observe_over: the observe pose over `xy`, taken into the config's
        observe_region (where the view does not take in the robot), if inverse kinematics
        reaches it."""
        c = self.config
        if xy is None:
            new = (float(c.observe_xy[0]), float(c.observe_xy[1]))
        else:
            new = (float(np.clip(xy[0], *c.observe_region_x)), float(np.clip(xy[1], *c.observe_region_y)))
            if new == self._observe_xy and new != (float(xy[0]), float(xy[1])):
                return (f"the observe pose is already at the edge of backend.arm.observe_region, over "
                        f"({new[0]:.3f}, {new[1]:.3f}) m")
        if new == self._observe_xy:
            return None
        kept = self._observe_xy, self._q_observe
        self._observe_xy, self._q_observe = new, None
        try:
            self.observe_configuration()
        except IKError:
            self._observe_xy, self._q_observe = kept
            return f"the observe pose over ({new[0]:.3f}, {new[1]:.3f}) m is out of the arm's reach"
        return None

    def observe_pose(self) -> np.ndarray:
        """base_T_tool of the observe pose."""
        return self.observe_camera_pose() @ np.linalg.inv(self.tool_T_cam)

    def observe_configuration(self) -> np.ndarray:
        if self._q_observe is None:
            seed = robot_model.Q_READY.copy()
            # yaw the wrist so the tool frame starts near the wanted orientation
            R0 = self.model.fk(seed)[:3, :3]
            R1 = self.observe_pose()[:3, :3]
            yaw = np.arctan2((R0.T @ R1)[1, 0], (R0.T @ R1)[0, 0])
            seed[6] = np.clip(seed[6] + yaw, self.model.q_lower[6] + 0.05,
                              self.model.q_upper[6] - 0.05)
            self._q_observe = self.model.solve_ik(self.observe_pose(), seed,
                                                  q_rest=robot_model.Q_READY)
        return self._q_observe.copy()

    def tool_down_pose(self, ball_centre, yaw: float = 0.0) -> np.ndarray:
        """base_T_tool with the ball centre at `ball_centre`, the observe orientation turned
        by `yaw` about the vertical."""
        T = self.observe_pose().copy()
        T[:3, :3] = rot_z(yaw) @ T[:3, :3]
        T[:3, 3] = ball_centre
        return T

    def press_yaw(self, start, end) -> float | None:
        """A turn of the tool about the vertical (PRESS_YAWS, smallest first) that reaches
        both ends of a drag, or None. The finger is round, so any turn presses alike, and
        the observe orientation alone ran into the wrist's joint limits on the table's sides
        (the drag's end (0.397, 0.284) m was refused)."""
        key = (tuple(np.round(np.asarray(start, float)[:2], 6)), tuple(np.round(np.asarray(end, float)[:2], 6)))
        if self._press_yaw_of is not None and self._press_yaw_of[0] == key:
            return self._press_yaw_of[1]  # press_refusal just solved this drag: press_drag reuses it
        return self._solve_press(start, end)[0]

    def _solve_press(self, start, end) -> tuple[float | None, Callable[[int, float], bool]]:
        """(the first turn in PRESS_YAWS that reaches both ends or None, reaches(end 0|1, turn)),
        each end and turn solved by IK at most once; the turn is kept for press_drag."""
        ends = (np.asarray(start, float), np.asarray(end, float))
        solved: dict[tuple[int, float], bool] = {}

        def reaches(k: int, yaw: float) -> bool:
            if (k, yaw) not in solved:
                solved[k, yaw] = self.reachable(self.tool_down_pose(self._ball_on_table(ends[k]), yaw))
            return solved[k, yaw]

        found = next((yaw for yaw in PRESS_YAWS if reaches(0, yaw) and reaches(1, yaw)), None)
        self._press_yaw_of = ((tuple(np.round(ends[0][:2], 6)), tuple(np.round(ends[1][:2], 6))), found)
        return found, reaches

    def _ball_on_table(self, point) -> np.ndarray:
        return np.array([point[0], point[1], self.table_top_z + robot_model.BALL_RADIUS])

    # --- motions --------------------------------------------------------------------------
    def _follow(self, T0: np.ndarray, T1: np.ndarray, duration: float,
                stop: Callable[[], bool] | None = None, profile: str = "min_jerk",
                feedforward: str = "acc") -> bool:
        """Move the target from T0 to T1 along a min-jerk (or constant-speed) path;
        True if `stop` fired (the target then stays where it was).

        feedforward: "acc" passes the path's velocity and acceleration (Lambda a) to the
        controller, right in free space; "vel" only the velocity (sliding in contact);
        "none" neither (pressing: the blocked mass must not be pushed by feedforward)."""
        n = max(1, int(np.ceil(duration / self.dt)))
        dp = T1[:3, 3] - T0[:3, 3]
        w = pin.log3(T0[:3, :3].T @ T1[:3, :3])
        duration = n * self.dt
        for i in range(1, n + 1):
            s, ds, dds = min_jerk(i / n) if profile == "min_jerk" else (i / n, 1.0, 0.0)
            T = np.eye(4)
            T[:3, :3] = T0[:3, :3] @ pin.exp3(s * w)
            T[:3, 3] = T0[:3, 3] + s * dp
            axis = np.concatenate([dp, T0[:3, :3] @ w])  # constant: rotation about a fixed axis
            self.target = T
            self.target_twist = axis * (ds / duration) if feedforward != "none" else np.zeros(6)
            self.target_accel = axis * (dds / duration**2) if feedforward == "acc" \
                else np.zeros(6)
            self.step()
            if stop is not None and stop():
                self._stop_target()
                return True
        self._stop_target()
        return False

    def _stop_target(self) -> None:
        self.target_twist = np.zeros(6)
        self.target_accel = np.zeros(6)

    def settle(self, timeout: float | None = None) -> float:
        """Hold the target until the tool is within tolerance and still; returns |dp| (m)."""
        c = self.config
        timeout = c.settle_timeout if timeout is None else timeout
        self._stop_target()
        for _ in range(max(1, int(timeout / self.dt))):
            self.step()
            state = self._control_state()
            e, v = state.pose_error, state.tool_twist
            if (np.linalg.norm(e[:3]) < c.settle_pos_tol and np.linalg.norm(e[3:]) <
                    c.settle_rot_tol and np.linalg.norm(v[:3]) < c.settle_vel_tol):
                break
        return float(np.linalg.norm(self._control_state().pose_error[:3]))

    def _control_state(self) -> ControllerState:
        """The impedance controller's state at its last step (there is one once step() ran)."""
        state = self.controller.state
        if state is None:
            raise RuntimeError("the impedance controller has not stepped yet")
        return state

    def move_to(self, pose: np.ndarray, duration: float | None = None,
                settle: bool = True) -> float:
        """Move the tool (base_T_tool, 4x4) to `pose` along a Cartesian min-jerk path;
        the null-space posture is pulled towards an IK solution of the goal. Returns the
        remaining position error (m)."""
        c = self.config
        pose = np.asarray(pose, float)
        T0 = self.target.copy()
        try:
            self.controller.q_nullspace = self.model.solve_ik(pose, self.q())
        except IKError:
            self.controller.q_nullspace = self.q()
        if duration is None:
            dist = np.linalg.norm(pose[:3, 3] - T0[:3, 3])
            ang = np.linalg.norm(pin.log3(T0[:3, :3].T @ pose[:3, :3]))
            duration = max(dist / c.move_speed, ang / c.turn_speed, 0.2)
        if c.free_space == "kinematic" and self._glide(pose, duration):
            return 0.0
        self._follow(T0, pose, duration)
        return self.settle() if settle else float(np.linalg.norm(
            self._control_state().pose_error[:3]))

    def _glide(self, pose: np.ndarray, duration: float) -> bool:
        """The kinematic move_to: the tool pose follows the min-jerk path from where it is to
        `pose` over `duration` (whole physics steps), the joints from IK at each step where a
        hook is due (called as `_advance` would call it) and at the end, which it reaches at
        rest exactly. False, with nothing moved, when IK fails anywhere on the path."""
        n = max(1, int(np.ceil(duration / self.dt)))
        T0 = self.tool_pose()
        dp = pose[:3, 3] - T0[:3, 3]
        w = pin.log3(T0[:3, :3].T @ pose[:3, :3])
        due = sorted({j for _, every in self._hooks for j in range(every - self.steps % every, n + 1, every)} | {n})
        q = self.q()
        path = []
        for j in due:
            s = min_jerk(j / n)[0]
            T = np.eye(4)
            T[:3, :3] = T0[:3, :3] @ pin.exp3(s * w)
            T[:3, 3] = T0[:3, 3] + s * dp
            try:
                q = self.model.solve_ik(T, q, max_iters=100)
            except IKError:
                return False
            path.append((j, q))
        done, ball = 0, T0[:3, 3]
        for j, q in path:
            self.set_joint_state(q)
            self.workcell.pass_time((j - done) * self.dt)
            self.steps += j - done
            new_ball = self.model.fk(q)[:3, 3]
            velocity = (new_ball - ball) / ((j - done) * self.dt)
            for hook, every in self._hooks:
                if self.steps % every == 0:
                    hook(self.time, new_ball, velocity)
            done, ball = j, new_ball
        q = path[-1][1]  # at rest: min-jerk ends with zero velocity (set_joint_state zeroes qd)
        self.target = self.model.fk(q)
        self._stop_target()
        self.controller.q_nullspace = q.copy()
        self.controller.reset()
        return True

    def reachable(self, base_T_tool: np.ndarray) -> bool:
        """IK converges within the joint limits from one of a few seeds (a local solver can
        miss a reachable pose from one seed: (0.29, 0.24) on the table failed from the
        observe configuration and solved from the ready one)."""
        target = np.asarray(base_T_tool, float)
        for seed in (self.observe_configuration(), robot_model.Q_READY, self.q()):
            try:
                self.model.solve_ik(target, np.asarray(seed, float))
                return True
            except IKError:
                continue
        return False

    def press_refusal(self, start, direction, distance: float) -> str | None:
        """Both ends of the drag must be on the table and within the arm's reach: a press
        at the edge of the reach drives the arm into a singular pose and large forces."""
        start = np.asarray(start, float).reshape(3)
        direction = np.asarray(direction, float).reshape(3)
        end = start + distance * direction
        (x0, x1), (y0, y1) = self.workcell.config.table_x, self.workcell.config.table_y
        for name, point in (("start", start), ("end", end)):
            if not (x0 <= point[0] <= x1 and y0 <= point[1] <= y1):
                return f"the drag's {name} ({point[0]:.3f}, {point[1]:.3f}) m lies off the table"
        found, reaches = self._solve_press(start, end)
        if found is not None:
            return None
        for k, (name, point) in enumerate((("start", start), ("end", end))):
            if not any(reaches(k, yaw) for yaw in PRESS_YAWS):
                return f"the drag's {name} ({point[0]:.3f}, {point[1]:.3f}) m is out of the arm's reach"
        return (f"the drag from ({start[0]:.3f}, {start[1]:.3f}) to ({end[0]:.3f}, {end[1]:.3f}) m is out of the "
                "arm's reach with the finger in any one orientation")

    def move_joints(self, q_goal: np.ndarray) -> None:
        """Move along a min-jerk path in joint space to `q_goal` (joint impedance), then hold
        the Cartesian target where that leaves the tool."""
        c = self.config
        q0 = self.q()
        dq = np.asarray(q_goal, float) - q0
        duration = max(float(np.abs(dq).max()) / c.joint_speed, 0.5)
        n = max(1, int(np.ceil(duration / self.dt)))
        stiffness = np.asarray(c.joint_stiffness, float)
        for i in range(1, n + 1):
            s, ds, _ = min_jerk(i / n)
            self._advance(joint_impedance_torque(self.model, self.q(), self.qd(), q0 + s * dq, stiffness,
                                                 qd_des=dq * ds / (n * self.dt)))
        self.target = self.model.fk(np.asarray(q_goal, float))
        self._stop_target()
        self.controller.q_nullspace = np.asarray(q_goal, float).copy()
        self.controller.reset()

    def observe_pose_error(self) -> str | None:
        """How far the tool is from the observe pose, when beyond the tolerances; else None."""
        c = self.config
        e = pose_error(self.tool_pose(), self.observe_pose())
        moved, turned = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
        if moved <= c.observe_pos_tol and turned <= c.observe_rot_tol:
            return None
        return f"{moved * 1000:.1f} mm and {np.degrees(turned):.1f} deg off (joints {np.round(self.q(), 2).tolist()})"

    def home(self) -> float:
        """Go to the observe pose (the home of this workcell). A Cartesian return that ends
        elsewhere (PyBullet: after a hard press near the base, joint 6 past its limit left the
        camera 66 deg askew; the view of the table's edge read as R = 2.2, "flat") goes again
        in joint space to the observe configuration; still off is a BackendError."""
        error = self.move_to(self.observe_pose())
        if self.observe_pose_error() is None:
            return error
        self.move_joints(self.observe_configuration())
        error = self.move_to(self.observe_pose())
        off = self.observe_pose_error()
        if off is not None:
            raise hal.BackendError(f"the arm did not get back to the observe pose: {off}")
        return error

    def press_drag(self, start, direction, distance: float,
                   config: PressDragConfig | None = None) -> DragResult:
        """Press the ball down onto the table at `start` (base frame; x, y binding, z
        replaced by `config.surface_z` or the table top), drag it `distance` metres along
        the horizontal part of `direction`, lift, and (by default) return to the observe
        pose."""
        pc = config or self.press_defaults
        start = np.asarray(start, float).reshape(3).copy()
        start[2] = self.table_top_z if pc.surface_z is None else pc.surface_z
        direction = np.asarray(direction, float).reshape(3).copy()
        direction[2] = 0.0
        if np.linalg.norm(direction) < 1e-9:
            raise ValueError("press_drag needs a direction with a horizontal component")
        direction /= np.linalg.norm(direction)
        r = robot_model.BALL_RADIUS
        yaw = self.press_yaw(start, start + distance * direction) or 0.0

        def down(ball: np.ndarray) -> np.ndarray:
            return self.tool_down_pose(ball, yaw)

        t_begin = self.time
        trace: dict[str, list] = {"t": [], "ball": [], "force_z": [], "phase": []}
        self._trace = trace
        try:
            # 0. above the point
            self._phase = 0
            above = start + np.array([0, 0, r + pc.approach_height])
            self.move_to(down(above))

            # 1. descend, soft along z and with a bounded z force, until the ball touches
            self._phase = 1
            self.controller.gains = self.base_gains.replace(
                stiffness=np.r_[self.base_gains.stiffness[:2], pc.z_stiffness,
                                self.base_gains.stiffness[3:]],
                wrench_limit=np.array([np.inf, np.inf, pc.max_force, np.inf, np.inf, np.inf]))

            def touching() -> bool:
                return self.normal_force() > pc.contact_force

            gap = start + np.array([0, 0, r + pc.touch_gap])
            bottom = start + np.array([0, 0, r - pc.max_overtravel])
            contact = self._follow(self.target.copy(), down(gap),
                                   (pc.approach_height - pc.touch_gap) / pc.descend_speed,
                                   stop=touching)
            if not contact:
                contact = self._follow(self.target.copy(), down(bottom),
                                       (pc.touch_gap + pc.max_overtravel) / pc.touch_speed,
                                       stop=touching, profile="linear")
            ball0 = self.tool_pose()[:3, 3]
            if contact:
                # press: command the penetration that gives press_force with the z spring
                press = down(ball0 - [0, 0, pc.press_force / pc.z_stiffness])
                self._follow(self.target.copy(), press, pc.press_ramp, feedforward="none")
                self.hold(0.1)
                ball0 = self.tool_pose()[:3, 3]

                # 2. drag
                self._phase = 2
                T_to = self.target.copy()
                T_to[:3, 3] += direction * distance
                self._follow(self.target.copy(), T_to, max(distance / pc.drag_speed, 0.2),
                             feedforward="vel")
                self.hold(pc.settle_time)
            ball1 = self.tool_pose()[:3, 3]

            # 3. lift: first zero the z error, then restore the stiffness, then go up
            self._phase = 3
            self._follow(self.target.copy(), down(ball1), 0.1,
                         feedforward="none")
            self.controller.gains = self.base_gains
            up = ball1 + np.array([0, 0, pc.approach_height])
            self._follow(self.target.copy(), down(up),
                         pc.approach_height / pc.lift_speed)
            # 4. return
            if pc.return_to_observe:
                self._phase = 4
                self.home()
        finally:
            self.controller.gains = self.base_gains
            self._trace = None

        log = {k: np.asarray(v) for k, v in trace.items()}
        phase, force = log["phase"], log["force_z"]
        in_contact = force[(phase >= 1) & (phase <= 3)]
        kernel = max(1, round(0.02 / self.dt))
        filtered = np.convolve(in_contact, np.ones(kernel) / kernel, mode="valid") \
            if len(in_contact) >= kernel else in_contact
        drag_forces = force[phase == 2]
        ball_to_contact = np.array([0.0, 0.0, r])
        return DragResult(
            start=ball0 - ball_to_contact,
            end=ball1 - ball_to_contact,
            max_normal_force=float(in_contact.max(initial=0.0)),
            completed=bool(contact),
            message="" if contact else (
                f"no contact within {pc.max_overtravel * 1000:.0f} mm below z = {start[2]:.3f}"),
            requested=direction * distance,
            displacement=ball1 - ball0,
            max_normal_force_filtered=float(filtered.max(initial=0.0)),
            mean_normal_force=float(drag_forces.mean()) if len(drag_forces) else 0.0,
            duration=self.time - t_begin,
            log=log,
        )


class SimulatedWorkcell(hal.Workcell):
    """The protocol steps every simulated workcell shares. A subclass sets `self.cloth`
    (reset_flat(), health()), `self.operator` (a `CrumpleStyle`) and implements
    `pick_lift_drop(move)` and `slide_palms(gesture)`; `arm` is an `ImpedanceArm`."""

    # Set by the subclass (declared here, not dataclass fields: this class is no dataclass).
    arm: ImpedanceArm
    cloth: Any  # the engine's cloth: params (ClothParams-like), reset_flat(), health(), positions(), faces(), flat_area()
    operator: CrumpleStyle
    config: Any  # the backend's config: crumple.palm_radius_m among its fields

    def make_flat(self) -> None:
        self.cloth.reset_flat()
        self.arm.reset()

    def make_wrinkles(self, rng: np.random.Generator) -> None:
        for move in plan_wrinkles(self.operator, rng, self.cloth.params.size_m, self.config.crumple.palm_radius_m):
            if isinstance(move, PalmGesture):
                self.slide_palms(move)
            else:
                self.pick_lift_drop(move)
            if self.health():
                return

    @abstractmethod
    def slide_palms(self, gesture: PalmGesture) -> None:
        """Hold the patch under each palm on the table and slide (and turn) it along the
        gesture's path, release, settle (cloth only; the arm waits at the observe pose)."""

    @abstractmethod
    def pick_lift_drop(self, move: Any) -> None:
        """Grab the patch at `move.grasp`, lift, carry, lower, release, settle (cloth only;
        the arm waits at the observe pose, as the operator's hands do the work)."""

    def true_tool_T_cam(self) -> np.ndarray:
        return robot_model.tool_T_cam()

    def cloth_coverage(self) -> float:
        # one raster for every engine and for results backfilled from a recording
        return top_down_area(self.cloth.positions(), self.cloth.faces()) / float(self.cloth.flat_area())
