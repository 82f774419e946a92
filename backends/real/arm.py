"""The real arm behind `flatten.hal.Arm`: every command passes the safety envelope first,
then goes to a driver (franky-control or panda-python).

Motions: `home()` is a joint motion to the observe configuration (the taught one, or the
one `observe_over` moved sideways over the cloth); `press_drag`
and `move_to` stream minimum-jerk Cartesian targets to the robot's Cartesian impedance
controller (stiff in x, y, a softer spring along z whose target lies `press_depth` below
the measured surface, the normal force bounded by `press_force`). Each motion is logged
(`self.log`) with the poses the robot reported while it ran.

Trouble (a lost connection, a refused command, Ctrl-C) is kept in `self.trouble`; the
workcell's `health()` reports it so the procedure ends the trial with what it recorded,
and no motion is sent after it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from backends.panda import robot_model
from backends.panda.motion import min_jerk
from flatten import hal
from flatten.geometry import invert, ray_plane

from .config import RealConfig
from .drivers import ArmDriver, ConnectionLost, ImpedanceSession, Interrupted, Reading, Reflex
from .safety import Envelope, PressDragPlan, SafetyError

if TYPE_CHECKING:
    from backends.panda.kinematics import ArmModel


@dataclass
class Trouble:
    kind: str  # "hardware", "safety" or "interrupted": the stop_reason's prefix
    message: str


@dataclass
class MotionRecord:
    """One commanded motion and what the robot reported while it ran (tool point, base)."""

    kind: str  # home, move_to, press_drag
    commanded: dict[str, Any]
    dry_run: bool = False
    samples: list[tuple[float, str, float, float, float, float]] = field(default_factory=list)
    # (t, phase, x, y, z, normal force) of the tool point; t on the robot's clock (RealArm.clock)
    q_end: np.ndarray | None = None
    outcome: str = "ok"

    def phase(self, name: str) -> np.ndarray:
        """(n, 3) reported tool points during phase `name`."""
        rows = [s[2:5] for s in self.samples if s[1] == name]
        return np.array(rows).reshape(-1, 3)


HOME_TOLERANCE_RAD = 0.003


class RealArm(hal.Arm):
    def __init__(self, driver: ArmDriver, config: RealConfig, envelope: Envelope) -> None:
        self.driver, self.config, self.envelope = driver, config, envelope
        r = config.robot
        self.flange_T_tool = (np.asarray(r.flange_T_tool, float) if r.flange_T_tool is not None
                              else robot_model.flange_T_tool())
        reading = driver.read()
        # libfranka reports O_T_EE (the end effector set in Desk); the tool is the ball centre
        self.EE_T_tool = invert(reading.F_T_EE) @ self.flange_T_tool
        self.tool_T_EE = invert(self.EE_T_tool)
        self.observe_q = np.asarray(r.observe_q, dtype=float)  # taught
        self._observe_q_now = self.observe_q.copy()  # where home() goes: moved by observe_over
        # Set by the workcell: the camera's mounting on the tool as it stands (NaN until a
        # hand-eye calibration is loaded), and why the view cannot follow the cloth at all
        # (a played-back recording does not move with the arm), where it cannot.
        self.camera_mount: Callable[[], np.ndarray] = lambda: np.full((4, 4), np.nan)
        self.follow_refusal: str | None = None
        self.dry_run = config.dry_run
        self.log: list[MotionRecord] = []
        self.trouble: Trouble | None = None
        self.recoveries = 0
        self._t0 = time.perf_counter()
        self._robot_t0 = reading.robot_time_s
        self._observe_checked = False
        self._model: ArmModel | None = None  # built when first asked for (kinematics())
        if not self.dry_run:
            driver.set_collision(r.collision_torque_nm, r.collision_force_n)

    # --- state ------------------------------------------------------------------------
    def clock(self, reading: Reading) -> float:
        """Seconds since this arm connected, on the robot's clock where the driver has one."""
        if reading.robot_time_s is None or self._robot_t0 is None:
            return time.perf_counter() - self._t0
        return reading.robot_time_s - self._robot_t0

    def tool_pose(self) -> np.ndarray:
        return self.driver.read().O_T_EE @ self.EE_T_tool

    def q(self) -> np.ndarray:
        return self.driver.read().q

    def kinematics(self) -> ArmModel:
        """The Panda/FR3 model of backends.panda.robot_model (backends.sim.control.ArmModel), built
        when first asked for."""
        from backends.panda.kinematics import ArmModel

        if self._model is None:
            self._model = ArmModel(robot_model.panda_finger_urdf(), robot_model.TOOL_FRAME)
        return self._model

    def joint_state(self) -> hal.JointState:
        model = self.kinematics()
        reading = self.driver.read()  # (one reading: the joints and the tool of the same instant)
        tool = reading.O_T_EE @ self.EE_T_tool
        return hal.JointState(list(model.joint_names), np.asarray(reading.q, float),
                              np.vstack([model.joint_origins(reading.q), tool[:3, 3]]))

    def reachable(self, base_T_tool: np.ndarray) -> bool:
        try:
            self.envelope.check_pose(base_T_tool, "move_to")
        except SafetyError:
            return False
        return True

    def press_refusal(self, start: np.ndarray, direction: np.ndarray, distance: float) -> str | None:
        """The envelope's one-line reason to refuse this press-and-drag, or None (the
        procedure asks before step 5; press_drag checks again whatever it is asked)."""
        try:
            self.envelope.plan_press_drag(np.asarray(start, dtype=float), np.asarray(direction, dtype=float),
                                          float(distance), self.config.press, self.config.robot.z_stiffness)
        except SafetyError as err:
            return str(err)
        return None

    # --- guards -----------------------------------------------------------------------
    def _refuse_if_troubled(self, what: str) -> None:
        if self.trouble is not None:
            raise hal.BackendError(f"{what} not sent: {self.trouble.kind}: {self.trouble.message}")

    def _check_observe_pose(self) -> None:
        """The observe configuration's tool point must lie in the workspace (FK on the
        Panda/FR3 model of backends.panda.robot_model, the same kinematics)."""
        if self._observe_checked:
            return
        self.envelope.check_pose(self.observe_tool_pose(), "home (backend.robot.observe_q)")
        self._observe_checked = True

    def observe_tool_pose(self, q: np.ndarray | None = None) -> np.ndarray:
        """base_T_tool at the taught observe configuration (or at `q`), by forward kinematics."""
        return self.kinematics().fk(self.observe_q if q is None else q, robot_model.FLANGE_FRAME) @ self.flange_T_tool

    def observe_over(self, xy: tuple[float, float] | None) -> str | None:
        """hal.Arm.observe_over: the taught observe pose moved sideways, at its height and
        orientation, so that the table point on the camera's optical axis (through the
        hand-eye calibration) comes over `xy`, taken into backend.robot.observe_region_x / _y.
        The moved configuration comes from inverse kinematics on the arm's model, seeded
        with the one it replaces, and the tool must stay in the envelope along the joint
        path between them (home() moves there in joint space)."""
        if xy is None:
            self._observe_q_now = self.observe_q.copy()
            return None
        if self.follow_refusal is not None:
            return self.follow_refusal
        mount = np.asarray(self.camera_mount(), dtype=float)
        if not np.all(np.isfinite(mount)):
            return "no hand-eye calibration loaded: the observe pose stays the taught one"
        r = self.config.robot
        taught = self.observe_tool_pose()
        taught_centre = ray_plane((taught @ mount)[:3, 3], (taught @ mount)[:3, 2], self.config.table_z)
        if taught_centre is None:
            return "the camera does not look down at the table from the taught observe pose"
        lower = np.array([r.observe_region_x[0], r.observe_region_y[0]])
        upper = np.array([r.observe_region_x[1], r.observe_region_y[1]])
        if np.any(taught_centre[:2] < lower - 1e-9) or np.any(taught_centre[:2] > upper + 1e-9):
            return (f"the taught observe pose looks at ({taught_centre[0]:.3f}, {taught_centre[1]:.3f}) m, outside "
                    "backend.robot.observe_region_x / _y: widen the region or teach observe_q over it")
        wanted = np.asarray(xy, dtype=float)
        target = np.clip(wanted, lower, upper)
        shift_now = self.observe_tool_pose(self._observe_q_now)[:2, 3] - taught[:2, 3]
        if np.allclose(target, taught_centre[:2] + shift_now, atol=1e-4):
            if not np.allclose(target, wanted):
                return (f"the observe pose is already at the edge of backend.robot.observe_region, over "
                        f"({target[0]:.3f}, {target[1]:.3f}) m")
            return None
        moved = taught.copy()
        moved[:2, 3] += target - taught_centre[:2]
        where = f"the observe pose over ({target[0]:.3f}, {target[1]:.3f}) m"
        q = self._observe_configuration(moved)
        if q is None:
            return f"{where} is out of the arm's reach"
        try:
            for s in (0.25, 0.5, 0.75, 1.0):
                self.envelope.check_pose(self.observe_tool_pose((1 - s) * self._observe_q_now + s * q), where)
        except SafetyError as err:
            return str(err)
        if self.dry_run:
            return f"dry run: {where} checks out, but the arm does not move"
        self._observe_q_now = q
        return None

    def _observe_configuration(self, base_T_tool: np.ndarray) -> np.ndarray | None:
        """Joint angles that put the tool at `base_T_tool` near the current observe
        configuration (the null space pulled towards the taught one), or None."""
        from backends.panda.kinematics import IKError

        try:
            return self.kinematics().solve_ik(base_T_tool @ invert(self.flange_T_tool), self._observe_q_now,
                                              frame=robot_model.FLANGE_FRAME, q_rest=self.observe_q)
        except IKError:
            return None

    # --- motions ----------------------------------------------------------------------
    def home(self) -> None:
        self._refuse_if_troubled("home")
        self._check_observe_pose()
        record = MotionRecord("home", {"q": self._observe_q_now.tolist()}, dry_run=self.dry_run)
        self.log.append(record)
        if self.dry_run:
            record.outcome = "dry_run"
            return
        for attempt in (1, 2):
            try:
                try:
                    self._go_home()
                    break
                except KeyboardInterrupt:
                    self.driver.stop()
                    raise Interrupted("Ctrl-C at the cell: the joint motion was stopped") from None
            except Reflex as err:  # recovered once, then tried again
                record.outcome = f"reflex: {err}"
                self._recover(err)
                if attempt == 2:
                    raise
            except (ConnectionLost, Interrupted) as err:
                record.outcome = str(err)
                self._set_trouble(err)
                raise
        record.q_end = self.driver.read().q

    def _go_home(self) -> None:
        self.driver.move_joints(self._observe_q_now, self.config.robot.joint_speed)
        # The motion generator can end before the arm has caught up (franky-sim: some
        # 0.01-0.04 rad at speed, settling over a few tenths of a second): wait for it to
        # settle, then correct once if it still is off.
        for _ in range(2):
            if self._settled_at(self._observe_q_now):
                return
            self.driver.move_joints(self._observe_q_now, self.config.robot.joint_speed)

    def _settled_at(self, q_target: np.ndarray, timeout: float = 0.6) -> bool:
        deadline = time.perf_counter() + timeout
        while True:
            if np.max(np.abs(self.driver.read().q - q_target)) <= HOME_TOLERANCE_RAD:
                return True
            if time.perf_counter() > deadline:
                return False
            time.sleep(0.02)

    def move_to(self, base_T_tool: np.ndarray) -> None:
        """A Cartesian move of the tool (calibration views): min-jerk at press.move_speed."""
        self._refuse_if_troubled("move_to")
        T1 = np.asarray(base_T_tool, dtype=float)
        self.envelope.check_pose(T1, "move_to")
        record = MotionRecord("move_to", {"pose": T1.tolist()}, dry_run=self.dry_run)
        self.log.append(record)
        if self.dry_run:
            record.outcome = "dry_run"
            return
        T0 = self.tool_pose()
        try:
            try:
                with _Session(self, record) as s:
                    s.go(T0, T1, self.config.press.move_speed, "move")
                    s.hold(T1, 0.3, "settle")
            except KeyboardInterrupt:
                self.driver.stop()
                raise Interrupted("Ctrl-C at the cell: the arm was stopped") from None
        except (ConnectionLost, Interrupted) as err:
            self._set_trouble(err)
            raise
        except Reflex as err:
            self._recover(err)
            raise hal.BackendError(f"move_to aborted by the robot ({err}); recovered") from None

    def press_drag(self, start: np.ndarray, direction: np.ndarray, distance: float) -> hal.DragResult:
        start = np.asarray(start, dtype=float)
        direction = np.asarray(direction, dtype=float)
        if self.trouble is not None:
            return hal.DragResult(start=start, end=start, max_normal_force=0.0, completed=False,
                                  message=f"not sent: {self.trouble.message}")
        try:
            plan = self.envelope.plan_press_drag(start, direction, distance, self.config.press,
                                                 self.config.robot.z_stiffness)
        except SafetyError as err:
            self.trouble = Trouble("safety", str(err))
            self.log.append(MotionRecord("press_drag", {"start": start.tolist(), "direction": direction.tolist(),
                                                        "distance": float(distance)}, outcome=f"refused: {err}"))
            return hal.DragResult(start=start, end=start, max_normal_force=0.0, completed=False, message=str(err))
        try:  # pressing keeps the tool's orientation: it must point down
            current = self.tool_pose()
            current[:3, 3] = plan.approach
            self.envelope.check_pose(current, "press_drag (tool orientation)")
        except SafetyError as err:
            self.trouble = Trouble("safety", str(err))
            return hal.DragResult(start=start, end=start, max_normal_force=0.0, completed=False, message=str(err))
        except (ConnectionLost, Interrupted) as err:
            self._set_trouble(err)
            return hal.DragResult(start=start, end=start, max_normal_force=0.0, completed=False, message=str(err))
        commanded = {"start": start.tolist(), "direction": direction.tolist(), "distance": float(distance),
                     **{k: getattr(plan, k).tolist() for k in ("approach", "touch", "press", "drag_end", "lift")},
                     "press_depth": plan.press_depth}
        record = MotionRecord("press_drag", commanded, dry_run=self.dry_run)
        self.log.append(record)
        end = start + distance * direction
        if self.dry_run:
            record.outcome = "dry_run"
            return hal.DragResult(start=start, end=end, max_normal_force=0.0, completed=False,
                                  message="dry run: no motion")
        try:
            try:
                return self._press_drag(plan, record)
            except KeyboardInterrupt:
                self.driver.stop()
                raise Interrupted("Ctrl-C at the cell: the arm was stopped") from None
        except (ConnectionLost, Interrupted) as err:
            record.outcome = str(err)
            self._set_trouble(err)
            return hal.DragResult(start=start, end=start, max_normal_force=_max_force(record), completed=False,
                                  message=str(err))
        except Reflex as err:
            record.outcome = f"reflex: {err}"
            self._recover(err)
            return hal.DragResult(start=start, end=start, max_normal_force=_max_force(record), completed=False,
                                  message=f"aborted by a reflex, recovered: {err}")

    def _press_drag(self, plan: PressDragPlan, record: MotionRecord) -> hal.DragResult:
        p = self.config.press
        T0 = self.tool_pose()
        down = T0.copy()  # keep the orientation of the observe pose
        def at(point: np.ndarray) -> np.ndarray:
            T = down.copy()
            T[:3, 3] = point
            return T
        with _Session(self, record) as s:
            s.go(T0, at(plan.approach), p.move_speed, "approach")
            s.go(at(plan.approach), at(plan.touch), p.descend_speed, "descend")
            s.go(at(plan.touch), at(plan.press), p.descend_speed, "press")
            s.hold(at(plan.press), p.press_time, "press")
            touch = s.last_point.copy()
            s.go(at(plan.press), at(plan.drag_end), p.drag_speed, "drag")
            s.hold(at(plan.drag_end), 0.1, "drag")
            lift_off = s.last_point.copy()
            s.go(at(plan.drag_end), at(plan.lift), p.move_speed, "lift")
            s.hold(at(plan.lift), 0.2, "lift")
        ball = np.array([0.0, 0.0, robot_model.BALL_RADIUS])
        return hal.DragResult(start=touch - ball, end=lift_off - ball, max_normal_force=_max_force(record),
                              completed=True)

    # --- trouble ----------------------------------------------------------------------
    def _set_trouble(self, err: Exception) -> None:
        if isinstance(err, Interrupted):
            self.trouble = Trouble("interrupted", str(err))
        else:
            self.trouble = Trouble("hardware", str(err))

    def _recover(self, err: Exception) -> None:
        """A reflex: libfranka's automatic error recovery, once."""
        try:
            ok = self.driver.recover()
        except hal.BackendError as again:
            self._set_trouble(again)
            raise again from None
        if not ok:
            self.trouble = Trouble("hardware", f"the robot did not recover from a reflex ({err})")
            raise hal.BackendError(self.trouble.message)
        self.recoveries += 1

    def stop(self) -> None:
        if not self.dry_run:
            self.driver.stop()

    def close(self) -> None:
        if self.trouble is None or self.trouble.kind != "hardware":
            self.stop()
        self.driver.close()


def _max_force(record: MotionRecord) -> float:
    forces = [s[5] for s in record.samples]
    return float(max(forces)) if forces else 0.0


class _Session:
    """Streams tool targets to one impedance controller; logs what the robot reports."""

    def __init__(self, arm: RealArm, record: MotionRecord) -> None:
        self.arm, self.record = arm, record
        r = arm.config.robot
        self.stiffness = np.array([r.translational_stiffness, r.translational_stiffness, r.z_stiffness,
                                   r.rotational_stiffness, r.rotational_stiffness, r.rotational_stiffness])
        # The spring acts on at most this error, so along z it never pushes harder than
        # safety.max_press_force, even where the cloth stands higher than the depth said;
        # nominally it pushes press_force (the target depth). franky only: panda-py has the
        # depth bound alone. (A clip at press_force itself leaves too little force to
        # overcome the joints' friction in free motion: franky-sim's FR3 stalls.)
        self.error_clip = np.array([0.02, 0.02, arm.config.safety.max_press_force / r.z_stiffness])
        self.period = r.control_period_s
        self.session: ImpedanceSession | None = None
        self.last_point = np.zeros(3)
        self.now: float | None = None  # the robot's clock at the last state read

    def __enter__(self) -> _Session:
        self.session = self.arm.driver.impedance(self.stiffness, self.error_clip, self.period, self.arm.observe_q,
                                                np.asarray(self.arm.config.robot.friction_coulomb_nm))
        self.now = self.arm.driver.read().robot_time_s
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.session is None:
            return
        if exc_type is None:
            self.session.close()
            return
        if exc_type in (ConnectionLost,):
            return  # nothing to stop
        try:
            self.arm.driver.stop()
        except Exception:
            pass

    def _tick(self, target_tool: np.ndarray, phase: str, twist: np.ndarray | None = None) -> None:
        assert self.session is not None
        self.session.set_target(target_tool @ self.arm.tool_T_EE, np.zeros(6) if twist is None else twist)
        try:
            reading = self.session.tick()
        except KeyboardInterrupt:
            self.arm.driver.stop()
            raise Interrupted("Ctrl-C at the cell: the arm was stopped") from None
        tool = reading.O_T_EE @ self.arm.EE_T_tool
        self.last_point = tool[:3, 3].copy()
        self.now = reading.robot_time_s
        x, y, z = (float(v) for v in self.last_point)
        self.record.samples.append((self.arm.clock(reading), phase, x, y, z, max(float(reading.wrench[2]), 0.0)))

    def _elapsed(self, start: float | None, ticks: int) -> float:
        """Seconds since `start` at the state the next target is for: on the robot's clock
        where the driver reports it (a client that falls behind, or a simulator slower than
        real time, then slows the path instead of speeding it up on the robot), else by ticks."""
        if start is None or self.now is None:
            return ticks * self.period
        return self.now - start + self.period

    def go(self, T0: np.ndarray, T1: np.ndarray, peak_speed: float, phase: str) -> None:
        """Minimum-jerk from T0 to T1 (position; the rotation follows by slerp) with the
        given peak speed (the min-jerk peak is 1.875 x the mean)."""
        from scipy.spatial.transform import Rotation, Slerp

        dist = float(np.linalg.norm(T1[:3, 3] - T0[:3, 3]))
        angle = float(Rotation.from_matrix(T0[:3, :3].T @ T1[:3, :3]).magnitude())
        duration = max(1.875 * dist / peak_speed, 1.875 * angle / 0.5, self.period)
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]])))
        rotvec = (Rotation.from_matrix(T1[:3, :3]) * Rotation.from_matrix(T0[:3, :3]).inv()).as_rotvec()
        start, ticks, tau = self.now, 0, 0.0
        while tau < 1.0:
            ticks += 1
            tau = min(self._elapsed(start, ticks) / duration, 1.0)
            s, ds, _ = min_jerk(tau)
            T = np.eye(4)
            # (the profile's polynomial overshoots 1 by ~1e-15 just short of tau = 1; Slerp refuses that)
            T[:3, :3] = slerp(min(s, 1.0)).as_matrix()
            T[:3, 3] = T0[:3, 3] + s * (T1[:3, 3] - T0[:3, 3])
            rate = ds / duration  # ds/dt
            self._tick(T, phase, np.r_[rate * (T1[:3, 3] - T0[:3, 3]), rate * rotvec])

    def hold(self, T: np.ndarray, seconds: float, phase: str) -> None:
        start, ticks = self.now, 0
        while ticks == 0 or self._elapsed(start, ticks) <= seconds:
            ticks += 1
            self._tick(T, phase)
