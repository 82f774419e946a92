"""The simulated Panda + finger in PyBullet, torque-driven by the shared Cartesian impedance law.

Every physics step: read q, qdot from Bullet -> `CartesianImpedanceController.torque` on the
Pinocchio model of the same URDF -> `setJointMotorControlArray(TORQUE_CONTROL)` ->
`stepSimulation()` -> step hooks (the default velocity motors are switched off once, in
`BulletScene`). Motions (`move_to`, `press_drag`, `home`) only move the controller's target
along smooth (minimum-jerk) paths; the contact with the table is Bullet's.

The motion logic is the SAPIEN arm's (backends/sapien/arm.py), so that press_drag means
the same on both backends; only the physics calls differ.

Step hooks let the cloth simulation run alongside: `add_step_hook(fn, every=N)` calls
`fn(t, ball_pos, ball_vel)` every N physics steps with the ball centre position and
velocity in the base frame (m, m/s) and the simulated time t (s).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from flatten import hal, robot_model
from flatten.control import (
    ArmModel,
    CartesianImpedanceController,
    IKError,
    ImpedanceGains,
)

from .scene import BulletScene

StepHook = Callable[[float, np.ndarray, np.ndarray], None]


def _min_jerk(tau: float) -> tuple[float, float, float]:
    """s, ds/dtau, d2s/dtau2 of the minimum-jerk profile on tau in [0, 1]."""
    tau = min(max(tau, 0.0), 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2
    dds = 60 * tau * (1 - tau) * (1 - 2 * tau)
    return s, ds, dds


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
    # looking straight down with the image's up direction along +x (away from the robot)
    observe_xy: tuple[float, float] = (0.5, 0.0)
    observe_height: float = 0.45
    observe_image_up: tuple[float, float, float] = (1.0, 0.0, 0.0)
    # point-to-point motions
    move_speed: float = 0.25  # m/s, mean speed along the path
    turn_speed: float = 1.0  # rad/s, mean angular speed
    settle_pos_tol: float = 5e-4  # m
    settle_rot_tol: float = 5e-3  # rad
    settle_vel_tol: float = 5e-3  # m/s
    settle_timeout: float = 2.0  # s


@dataclass
class PressDragConfig:
    approach_height: float = 0.06  # ball bottom above the expected surface before descending
    # The descent is a min-jerk move at `descend_speed` that comes to rest `touch_gap` above
    # the expected surface (start z); from there the target creeps down at `touch_speed`
    # until the contact force exceeds `contact_force`.
    surface_z: float | None = None  # expected surface height; None: the table top (the
    # rigid world only knows the table: the cloth lives in the cloth world)
    descend_speed: float = 0.05  # m/s
    touch_gap: float = 0.001  # m
    touch_speed: float = 0.004  # m/s (the cloth is stepped from pinch_gap on: a slow creep costs cloth time)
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


class BulletArm(hal.Arm):
    """Panda + finger in a `BulletScene`, under Cartesian impedance control (torque mode)."""

    def __init__(self, workcell: BulletScene, config: ArmConfig | None = None,
                 press: PressDragConfig | None = None):
        self.workcell = workcell
        self.press_defaults = press or PressDragConfig()
        self.config = cfg = config or ArmConfig()
        self.model = ArmModel(workcell.urdf_path, robot_model.TOOL_FRAME)
        names = list(workcell.joint_names)
        if names != self.model.joint_names:
            raise RuntimeError(f"joint order differs: Bullet {names}, Pinocchio "
                               f"{self.model.joint_names}")
        self.controller = CartesianImpedanceController(self.model, cfg.gains)
        self.base_gains = cfg.gains
        self.dt = workcell.timestep
        self.tool_T_cam = robot_model.tool_T_cam()
        self._hooks: list[tuple[StepHook, int]] = []
        self._trace: dict[str, list] | None = None  # filled by step() during press_drag
        self._phase = 0
        self.steps = 0
        q = self.q()
        self.target = self.model.fk(q)
        self.target_twist = np.zeros(6)
        self.target_accel = np.zeros(6)
        self.controller.q_nullspace = q.copy()
        self._q_observe: np.ndarray | None = None

    # --- state ------------------------------------------------------------------------
    def q(self) -> np.ndarray:
        return self.workcell.q()

    def qd(self) -> np.ndarray:
        return self.workcell.qd()

    def tool_pose(self) -> np.ndarray:
        """base_T_tool (4x4): the ball centre frame `finger_tip`."""
        return self.model.fk(self.q())

    def camera_pose(self) -> np.ndarray:
        """base_T_cam (4x4, OpenCV optical frame) = base_T_tool @ tool_T_cam."""
        return self.tool_pose() @ self.tool_T_cam

    def ball_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Ball centre position and velocity in the world frame (from Bullet)."""
        return self.workcell.ball_state()

    @property
    def time(self) -> float:
        return self.workcell.time

    # --- hooks and stepping -------------------------------------------------------------
    def add_step_hook(self, hook: StepHook, every: int = 1) -> None:
        """Call hook(t, ball_pos_world, ball_vel_world) every `every` physics steps."""
        self._hooks.append((hook, max(1, int(every))))

    def remove_step_hook(self, hook: StepHook) -> None:
        self._hooks = [(h, n) for h, n in self._hooks if h is not hook]

    def step(self, n: int = 1) -> None:
        """n physics steps with the controller in the loop, target held fixed."""
        for _ in range(n):
            tau = self.controller.torque(self.q(), self.qd(), self.target, self.target_twist,
                                         dt=self.dt, target_accel=self.target_accel)
            self.workcell.apply_torque(tau)
            self.workcell.step()
            self.steps += 1
            if self._trace is not None:
                self._trace["t"].append(self.workcell.time)
                self._trace["ball"].append(self.ball_state()[0])
                self._trace["force_z"].append(self.normal_force())
                self._trace["phase"].append(self._phase)
            for hook, every in self._hooks:
                if self.steps % every == 0:
                    pos, vel = self.ball_state()
                    hook(self.workcell.time, pos, vel)

    def hold(self, duration: float) -> None:
        self._stop_target()
        self.step(max(1, int(round(duration / self.dt))))

    def normal_force(self) -> float:
        """Upward contact force on the finger ball from the table in the last step (N)."""
        return self.workcell.contact_force()

    def reset(self, q: np.ndarray | None = None) -> None:
        """Teleport the arm to q (default: the observe configuration), at rest."""
        q = self.observe_configuration() if q is None else np.asarray(q, float)
        self.workcell.set_q(q)
        self.target = self.model.fk(q)
        self._stop_target()
        self.controller.q_nullspace = q.copy()
        self.controller.reset()

    # --- poses ----------------------------------------------------------------------------
    def observe_camera_pose(self) -> np.ndarray:
        """base_T_cam wanted at the observe pose: straight down, `observe_height` up."""
        c = self.config
        p = [c.observe_xy[0], c.observe_xy[1], self.workcell.table_top_z + c.observe_height]
        return look_down_pose(p, c.observe_image_up)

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

    def tool_down_pose(self, ball_centre) -> np.ndarray:
        """base_T_tool with the ball centre at `ball_centre`, the observe orientation."""
        T = self.observe_pose().copy()
        T[:3, 3] = ball_centre
        return T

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
            s, ds, dds = _min_jerk(i / n) if profile == "min_jerk" else (i / n, 1.0, 0.0)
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
            e = self.controller.state.pose_error
            v = self.controller.state.tool_twist
            if (np.linalg.norm(e[:3]) < c.settle_pos_tol and np.linalg.norm(e[3:]) <
                    c.settle_rot_tol and np.linalg.norm(v[:3]) < c.settle_vel_tol):
                break
        return float(np.linalg.norm(self.controller.state.pose_error[:3]))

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
        self._follow(T0, pose, duration)
        return self.settle() if settle else float(np.linalg.norm(
            self.controller.state.pose_error[:3]))

    def home(self) -> float:
        """Go to the observe pose (the home of this workcell)."""
        return self.move_to(self.observe_pose())

    def press_drag(self, start, direction, distance: float,
                   config: PressDragConfig | None = None) -> DragResult:
        """Press the ball down onto the table at `start` (base frame; x, y binding, z
        replaced by `config.surface_z` or the table top), drag it `distance` metres along
        the horizontal part of `direction`, lift, and (by default) return to the observe
        pose."""
        pc = config or self.press_defaults
        start = np.asarray(start, float).reshape(3).copy()
        start[2] = self.workcell.table_top_z if pc.surface_z is None else pc.surface_z
        direction = np.asarray(direction, float).reshape(3).copy()
        direction[2] = 0.0
        if np.linalg.norm(direction) < 1e-9:
            raise ValueError("press_drag needs a direction with a horizontal component")
        direction /= np.linalg.norm(direction)
        r = robot_model.BALL_RADIUS
        t_begin = self.time
        trace: dict[str, list] = {"t": [], "ball": [], "force_z": [], "phase": []}
        self._trace = trace
        try:
            # 0. above the point
            self._phase = 0
            above = start + np.array([0, 0, r + pc.approach_height])
            self.move_to(self.tool_down_pose(above))

            # 1. descend, soft along z and with a bounded z force, until the ball touches
            self._phase = 1
            self.controller.gains = self.base_gains.replace(
                stiffness=np.r_[self.base_gains.stiffness[:2], pc.z_stiffness,
                                self.base_gains.stiffness[3:]],
                wrench_limit=np.array([np.inf, np.inf, pc.max_force, np.inf, np.inf, np.inf]))
            touching = lambda: self.normal_force() > pc.contact_force
            gap = start + np.array([0, 0, r + pc.touch_gap])
            bottom = start + np.array([0, 0, r - pc.max_overtravel])
            contact = self._follow(self.target.copy(), self.tool_down_pose(gap),
                                   (pc.approach_height - pc.touch_gap) / pc.descend_speed,
                                   stop=touching)
            if not contact:
                contact = self._follow(self.target.copy(), self.tool_down_pose(bottom),
                                       (pc.touch_gap + pc.max_overtravel) / pc.touch_speed,
                                       stop=touching, profile="linear")
            ball0 = self.tool_pose()[:3, 3]
            if contact:
                # press: command the penetration that gives press_force with the z spring
                press = self.tool_down_pose(ball0 - [0, 0, pc.press_force / pc.z_stiffness])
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
            self._follow(self.target.copy(), self.tool_down_pose(ball1), 0.1,
                         feedforward="none")
            self.controller.gains = self.base_gains
            up = ball1 + np.array([0, 0, pc.approach_height])
            self._follow(self.target.copy(), self.tool_down_pose(up),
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
        kernel = max(1, int(round(0.02 / self.dt)))
        filtered = np.convolve(in_contact, np.ones(kernel) / kernel, mode="valid") \
            if len(in_contact) >= kernel else in_contact
        drag_forces = force[phase == 2]
        down = np.array([0.0, 0.0, r])
        return DragResult(
            start=ball0 - down,
            end=ball1 - down,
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
