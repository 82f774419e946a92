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

Each physics step runs inside the arm's `timer` (flatten/timing.py): near the cloth while the
ball's bottom is within NEAR_TABLE_M of the table, else in free space.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from backends.panda import robot_model
from backends.panda.kinematics import ArmModel, IKError, pose_error
from backends.panda.motion import min_jerk
from backends.sim.arm_config import ArmConfig, PressDragConfig
from backends.sim.arm_poses import ArmPoses
from backends.sim.control import CartesianImpedanceController, ControllerState, joint_impedance_torque
from backends.sim.drag_result import APPROACH, DESCEND_AND_PRESS, DRAG, LIFT, RETURN, SimulatedDragResult
from flatten import hal
from flatten.timing import ARM_FREE_SPACE, ARM_NEAR_CLOTH, NEAR_TABLE_M, REACH_CHECKS, NoTimer, StageTimer

# A return that ended within this of the observe configuration is the same posture (another
# IK branch of the redundant arm lies radians away): it is snapped onto it.
SNAP_TOLERANCE_RAD = 1e-4

StepHook = Callable[[float, np.ndarray, np.ndarray], None]


class ImpedanceArm(hal.Arm):
    """Panda + finger under Cartesian impedance control, on any physics engine.

    `scene` (kept as `self.workcell`) is the engine's rigid world: urdf_path, step() (one
    physics step), time, timestep (s), table_top_z (m, base frame). A subclass implements
    the joint-level adapter below."""

    timer: StageTimer = NoTimer()  # the workcell's set_timer hands a bench's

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
        cfg = config or ArmConfig()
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
        self._phase = APPROACH
        self.steps = 0
        q = self.q()
        self.target = self.model.fk(q)
        self.target_twist = np.zeros(6)
        self.target_accel = np.zeros(6)
        self.controller.q_nullspace = q.copy()
        self.poses = ArmPoses(self.model, cfg, self.tool_T_cam, scene.config, self.q)

    @property
    def config(self) -> ArmConfig:
        """The arm's settings (the observe pose's among them: `poses` reads the same)."""
        return self.poses.config

    @config.setter
    def config(self, config: ArmConfig) -> None:
        self.poses.config = config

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

    def _physics_stage(self) -> str:
        """The stage a physics step counts as: near the cloth while the ball's bottom was within
        NEAR_TABLE_M of the table at the controller's last step, else free space."""
        state = self.controller.state
        if state is not None and state.tool_pose[2, 3] - robot_model.BALL_RADIUS - self.table_top_z < NEAR_TABLE_M:
            return ARM_NEAR_CLOTH
        return ARM_FREE_SPACE

    def step(self, n: int = 1) -> None:
        """n physics steps with the controller in the loop, target held fixed."""
        for _ in range(n):
            with self.timer.stage(self._physics_stage()):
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
        """Teleport the arm to q (default: the observe configuration), at rest, its step count
        back to 0: the cloth's hooks then fall on the same steps of every trial, so a trial
        does not depend on what the workcell did before it."""
        q = self.observe_configuration() if q is None else np.asarray(q, float)
        self.set_joint_state(q)
        self._hold_at(q)
        self.steps = 0

    def _hold_at(self, q: np.ndarray) -> None:
        """Hold the Cartesian target where the joints `q` put the tool, at rest, the null-space
        posture at `q`."""
        self.target = self.model.fk(q)
        self._stop_target()
        self.controller.q_nullspace = q.copy()
        self.controller.reset()

    # --- poses (the kinematics alone: backends/sim/arm_poses.py) ----------------------------
    def observe_camera_pose(self) -> np.ndarray:
        """base_T_cam wanted at the observe pose: straight down, `observe_height` up."""
        return self.poses.camera_pose()

    def observe_over(self, xy: tuple[float, float] | None) -> str | None:
        """hal.Arm.observe_over: the observe pose over `xy`, taken into the config's
        observe_region (where the view does not take in the robot), if inverse kinematics
        reaches it."""
        return self.poses.move_over(xy)

    def observe_pose(self) -> np.ndarray:
        """base_T_tool of the observe pose."""
        return self.poses.tool_pose()

    def observe_configuration(self) -> np.ndarray:
        return self.poses.configuration()

    def tool_down_pose(self, ball_centre, yaw: float = 0.0) -> np.ndarray:
        """base_T_tool with the ball centre at `ball_centre`, the observe orientation turned
        by `yaw` about the vertical."""
        return self.poses.tool_down_pose(ball_centre, yaw)

    def press_yaw(self, start, end) -> float | None:
        """A turn of the tool about the vertical that reaches both ends of a drag, or None."""
        return self.poses.press_yaw(start, end)

    def reachable(self, base_T_tool: np.ndarray) -> bool:
        return self.poses.reachable(base_T_tool)

    def press_refusal(self, start, direction, distance: float) -> str | None:
        """Both ends of the drag must be on the table and within the arm's reach: a press
        at the edge of the reach drives the arm into a singular pose and large forces."""
        with self.timer.stage(REACH_CHECKS):
            start = np.asarray(start, float).reshape(3)
            direction = np.asarray(direction, float).reshape(3)
            return self.poses.press_refusal(start, start + distance * direction)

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
            self.target_accel = axis * (dds / duration**2) if feedforward == "acc" else np.zeros(6)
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
        with self.timer.stage(ARM_FREE_SPACE):
            n = max(1, int(np.ceil(duration / self.dt)))
            T0 = self.tool_pose()
            path = self._glide_path(T0, pose, n)
            if path is None:
                return False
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
            self._hold_at(q)
            return True

    def _glide_path(self, T0: np.ndarray, pose: np.ndarray, n: int) -> list[tuple[int, np.ndarray]] | None:
        """The joints by IK at each of the glide's `n` steps where a hook is due and at its
        end, [(step, q)], from the tool pose `T0` to `pose`; None when IK fails on the way."""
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
                return None
            path.append((j, q))
        return path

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
            with self.timer.stage(self._physics_stage()):
                self._advance(joint_impedance_torque(self.model, self.q(), self.qd(), q0 + s * dq, stiffness,
                                                     qd_des=dq * ds / (n * self.dt)))
        self._hold_at(np.asarray(q_goal, float))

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
            self._snap_to_observe()
            return error
        self.move_joints(self.observe_configuration())
        error = self.move_to(self.observe_pose())
        off = self.observe_pose_error()
        if off is not None:
            raise hal.BackendError(f"the arm did not get back to the observe pose: {off}")
        return error

    def _snap_to_observe(self) -> None:
        """A kinematic return ends on the observe configuration itself, not on the last IK
        solve of its path (which differs in the 7th digit with where the path began): every
        capture is then taken from the same joints, and a reset repeats its images exactly."""
        if self.config.free_space != "kinematic":
            return
        q = self.observe_configuration()
        if float(np.abs(q - self.q()).max()) < SNAP_TOLERANCE_RAD:
            self.set_joint_state(q)
            self._hold_at(q)

    # --- press and drag -------------------------------------------------------------------
    def press_drag(self, start, direction, distance: float,
                   config: PressDragConfig | None = None) -> SimulatedDragResult:
        """Press the ball down onto the table at `start` (base frame; x, y binding, z
        replaced by `config.surface_z` or the table top), drag it `distance` metres along
        the horizontal part of `direction`, lift, and (by default) return to the observe
        pose: approach, descend, touch down, press, drag, lift, return."""
        pc = config or self.press_defaults
        start, direction = self._press_line(start, direction, pc)
        yaw = self.press_yaw(start, start + distance * direction) or 0.0
        t_begin = self.time
        trace: dict[str, list] = {"t": [], "ball": [], "force_z": [], "phase": []}
        self._trace = trace
        try:
            self._approach(start, yaw, pc)
            contact = self._descend(start, yaw, pc) or self._touch_down(start, yaw, pc)
            ball0 = self.tool_pose()[:3, 3]
            if contact:
                ball0 = self._press(ball0, yaw, pc)
                self._drag(direction * distance, max(distance / pc.drag_speed, 0.2), pc.settle_time)
            ball1 = self.tool_pose()[:3, 3]
            self._lift(ball1, yaw, pc)
            if pc.return_to_observe:
                self._return()
        finally:
            self.controller.gains = self.base_gains
            self._trace = None
        message = "" if contact else f"no contact within {pc.max_overtravel * 1000:.0f} mm below z = {start[2]:.3f}"
        return SimulatedDragResult.from_trace(trace, self.dt, robot_model.BALL_RADIUS, ball0, ball1, contact, message,
                                              direction * distance, self.time - t_begin)

    def _press_line(self, start, direction, pc: PressDragConfig) -> tuple[np.ndarray, np.ndarray]:
        """The press point on the expected surface and the drag's horizontal unit direction."""
        start = np.asarray(start, float).reshape(3).copy()
        start[2] = self.table_top_z if pc.surface_z is None else pc.surface_z
        direction = np.asarray(direction, float).reshape(3).copy()
        direction[2] = 0.0
        if np.linalg.norm(direction) < 1e-9:
            raise ValueError("press_drag needs a direction with a horizontal component")
        direction /= np.linalg.norm(direction)
        return start, direction

    def _approach(self, start: np.ndarray, yaw: float, pc: PressDragConfig) -> None:
        """To `approach_height` above the press point, the tool turned by `yaw`."""
        self._phase = APPROACH
        above = start + np.array([0, 0, robot_model.BALL_RADIUS + pc.approach_height])
        self.move_to(self.tool_down_pose(above, yaw))

    def _descend(self, start: np.ndarray, yaw: float, pc: PressDragConfig) -> bool:
        """Soft along z and with a bounded z force from here on, down at `descend_speed` to
        rest `touch_gap` above the expected surface; True if the ball touched on the way."""
        self._phase = DESCEND_AND_PRESS
        self.controller.gains = self.base_gains.replace(
            stiffness=np.r_[self.base_gains.stiffness[:2], pc.z_stiffness, self.base_gains.stiffness[3:]],
            wrench_limit=np.array([np.inf, np.inf, pc.max_force, np.inf, np.inf, np.inf]))
        gap = start + np.array([0, 0, robot_model.BALL_RADIUS + pc.touch_gap])
        return self._follow(self.target.copy(), self.tool_down_pose(gap, yaw),
                            (pc.approach_height - pc.touch_gap) / pc.descend_speed,
                            stop=lambda: self.normal_force() > pc.contact_force)

    def _touch_down(self, start: np.ndarray, yaw: float, pc: PressDragConfig) -> bool:
        """Creep on down at `touch_speed`, at most `max_overtravel` below the expected surface,
        until the contact force exceeds `contact_force`; True if it did."""
        bottom = start + np.array([0, 0, robot_model.BALL_RADIUS - pc.max_overtravel])
        return self._follow(self.target.copy(), self.tool_down_pose(bottom, yaw),
                            (pc.touch_gap + pc.max_overtravel) / pc.touch_speed,
                            stop=lambda: self.normal_force() > pc.contact_force, profile="linear")

    def _press(self, ball: np.ndarray, yaw: float, pc: PressDragConfig) -> np.ndarray:
        """Command the penetration below the touching `ball` that gives `press_force` with the
        z spring, ramped over `press_ramp`, and hold; returns the ball's centre then."""
        press = self.tool_down_pose(ball - [0, 0, pc.press_force / pc.z_stiffness], yaw)
        self._follow(self.target.copy(), press, pc.press_ramp, feedforward="none")
        self.hold(0.1)
        return self.tool_pose()[:3, 3]

    def _drag(self, offset: np.ndarray, duration: float, settle_time: float) -> None:
        """Slide the pressed target by `offset` (base frame, m) over `duration`, then hold it
        `settle_time`."""
        self._phase = DRAG
        T_to = self.target.copy()
        T_to[:3, 3] += offset
        self._follow(self.target.copy(), T_to, duration, feedforward="vel")
        self.hold(settle_time)

    def _lift(self, ball: np.ndarray, yaw: float, pc: PressDragConfig) -> None:
        """Zero the z error at `ball` (the ball's centre where the drag ended), restore the
        stiffness, then go up `approach_height` at `lift_speed`."""
        self._phase = LIFT
        self._follow(self.target.copy(), self.tool_down_pose(ball, yaw), 0.1, feedforward="none")
        self.controller.gains = self.base_gains
        up = ball + np.array([0, 0, pc.approach_height])
        self._follow(self.target.copy(), self.tool_down_pose(up, yaw), pc.approach_height / pc.lift_speed)

    def _return(self) -> None:
        """Back to the observe pose."""
        self._phase = RETURN
        self.home()
