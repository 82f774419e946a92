"""Where the simulated arm's tool goes, by its kinematics alone (no physics): the observe pose
(which protocol.view follow moves over the table), the tool turned down over a press point,
and which presses inverse kinematics reaches."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from backends.panda import robot_model
from backends.panda.kinematics import ArmModel, IKError
from backends.sim.arm_config import ArmConfig
from backends.sim_scene import SimSceneConfig
from flatten.geometry import rot_z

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


class ArmPoses:
    """The observe pose and the press poses of `model` on the table of `table` (the scene's
    config: table_top_z, table_x, table_y), the camera at `tool_T_cam`; `q_now` reads the
    joints (a seed of the reach checks)."""

    def __init__(self, model: ArmModel, config: ArmConfig, tool_T_cam: np.ndarray, table: SimSceneConfig,
                 q_now: Callable[[], np.ndarray]) -> None:
        self.model = model
        self.config = config
        self.tool_T_cam = tool_T_cam
        self.table = table
        self._q_now = q_now
        self._observe_xy = (float(config.observe_xy[0]), float(config.observe_xy[1]))  # move_over moves it
        self._q_observe: np.ndarray | None = None
        # the last drag press_yaw solved, ((start xy, end xy), yaw): press_drag follows press_refusal
        self._press_yaw_of: tuple[tuple, float | None] | None = None

    # --- the observe pose -----------------------------------------------------------------
    def camera_pose(self) -> np.ndarray:
        """base_T_cam wanted at the observe pose: straight down, `observe_height` up."""
        c = self.config
        p = [self._observe_xy[0], self._observe_xy[1], self.table.table_top_z + c.observe_height]
        return look_down_pose(p, c.observe_image_up)

    def move_over(self, xy: tuple[float, float] | None) -> str | None:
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
            self.configuration()
        except IKError:
            self._observe_xy, self._q_observe = kept
            return f"the observe pose over ({new[0]:.3f}, {new[1]:.3f}) m is out of the arm's reach"
        return None

    def tool_pose(self) -> np.ndarray:
        """base_T_tool of the observe pose."""
        return self.camera_pose() @ np.linalg.inv(self.tool_T_cam)

    def configuration(self) -> np.ndarray:
        """The joints of the observe pose (solved once per pose)."""
        if self._q_observe is None:
            seed = robot_model.Q_READY.copy()
            # yaw the wrist so the tool frame starts near the wanted orientation
            R0 = self.model.fk(seed)[:3, :3]
            R1 = self.tool_pose()[:3, :3]
            yaw = np.arctan2((R0.T @ R1)[1, 0], (R0.T @ R1)[0, 0])
            seed[6] = np.clip(seed[6] + yaw, self.model.q_lower[6] + 0.05,
                              self.model.q_upper[6] - 0.05)
            self._q_observe = self.model.solve_ik(self.tool_pose(), seed,
                                                  q_rest=robot_model.Q_READY)
        return self._q_observe.copy()

    # --- presses --------------------------------------------------------------------------
    def tool_down_pose(self, ball_centre, yaw: float = 0.0) -> np.ndarray:
        """base_T_tool with the ball centre at `ball_centre`, the observe orientation turned
        by `yaw` about the vertical."""
        T = self.tool_pose().copy()
        T[:3, :3] = rot_z(yaw) @ T[:3, :3]
        T[:3, 3] = ball_centre
        return T

    def reachable(self, base_T_tool: np.ndarray) -> bool:
        """IK converges within the joint limits from one of a few seeds (a local solver can
        miss a reachable pose from one seed: (0.29, 0.24) on the table failed from the
        observe configuration and solved from the ready one)."""
        target = np.asarray(base_T_tool, float)
        for seed in (self.configuration(), robot_model.Q_READY, self._q_now()):
            try:
                self.model.solve_ik(target, np.asarray(seed, float))
                return True
            except IKError:
                continue
        return False

    def press_yaw(self, start, end) -> float | None:
        """A turn of the tool about the vertical (PRESS_YAWS, smallest first) that reaches
        both ends of a drag, or None. The finger is round, so any turn presses alike, and
        the observe orientation alone ran into the wrist's joint limits on the table's sides
        (the drag's end (0.397, 0.284) m was refused)."""
        key = (tuple(np.round(np.asarray(start, float)[:2], 6)), tuple(np.round(np.asarray(end, float)[:2], 6)))
        if self._press_yaw_of is not None and self._press_yaw_of[0] == key:
            return self._press_yaw_of[1]  # press_refusal just solved this drag: press_drag reuses it
        return self._solve_press(start, end)[0]

    def press_refusal(self, start: np.ndarray, end: np.ndarray) -> str | None:
        """Both ends of the drag must be on the table and within the arm's reach: a press
        at the edge of the reach drives the arm into a singular pose and large forces."""
        (x0, x1), (y0, y1) = self.table.table_x, self.table.table_y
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
        return np.array([point[0], point[1], self.table.table_top_z + robot_model.BALL_RADIUS])
