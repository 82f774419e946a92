"""The simulated Panda + finger in SAPIEN: the physics adapter of `backends.sim.impedance_arm.ImpedanceArm`
(the shared impedance control, motions and press_drag).

Every physics step: read q, qdot from PhysX -> the controller's torque -> `set_qf` ->
`scene.step()`. The contact with the table is whatever PhysX makes of it; the cloth lives
in the Warp simulation and follows the ball through a step hook.
"""

from __future__ import annotations

import numpy as np

from backends.sim.arm_config import ArmConfig, PressDragConfig
from backends.sim.impedance_arm import ImpedanceArm

from .scene import SapienWorkcellScene


class SapienArm(ImpedanceArm):
    """Panda + finger in a `SapienWorkcellScene`, under Cartesian impedance control."""

    def __init__(self, workcell: SapienWorkcellScene, config: ArmConfig | None = None,
                 press: PressDragConfig | None = None):
        self.robot = workcell.robot
        super().__init__(workcell, [j.name for j in self.robot.active_joints], "SAPIEN",
                         config, press)

    def q(self) -> np.ndarray:
        return np.asarray(self.robot.get_qpos(), float)

    def qd(self) -> np.ndarray:
        return np.asarray(self.robot.get_qvel(), float)

    def set_joint_state(self, q: np.ndarray) -> None:
        self.robot.set_qpos(np.asarray(q, np.float32))
        self.robot.set_qvel(np.zeros(self.model.nv, np.float32))

    def apply_torque(self, tau: np.ndarray) -> None:
        self.robot.set_qf(np.asarray(tau, np.float32))

    def ball_state(self) -> tuple[np.ndarray, np.ndarray]:
        link = self.workcell.tool_link
        return np.asarray(link.entity_pose.p, float), np.asarray(link.linear_velocity, float)

    def normal_force(self) -> float:
        return float(self.workcell.contact_force("finger_rod", "table")[2])
