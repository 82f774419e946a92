"""The simulated Panda + finger in PyBullet: the physics adapter of `backends.sim.impedance_arm.ImpedanceArm`
(the shared impedance control, motions and press_drag).

Every physics step: read q, qdot from Bullet -> the controller's torque ->
`setJointMotorControlArray(TORQUE_CONTROL)` -> `stepSimulation()` (the default velocity
motors are switched off once, in `BulletScene`). The contact with the table is Bullet's.
"""

from __future__ import annotations

import numpy as np

from backends.sim.arm_config import ArmConfig, PressDragConfig
from backends.sim.impedance_arm import ImpedanceArm

from .config import PRESS_DEFAULTS
from .scene import BulletScene


class BulletArm(ImpedanceArm):
    """Panda + finger in a `BulletScene`, under Cartesian impedance control (torque mode)."""

    def __init__(self, workcell: BulletScene, config: ArmConfig | None = None,
                 press: PressDragConfig | None = None):
        super().__init__(workcell, list(workcell.joint_names), "Bullet", config,
                         press or PressDragConfig(**PRESS_DEFAULTS))

    def q(self) -> np.ndarray:
        return self.workcell.q()

    def qd(self) -> np.ndarray:
        return self.workcell.qd()

    def set_joint_state(self, q: np.ndarray) -> None:
        self.workcell.set_q(q)

    def apply_torque(self, tau: np.ndarray) -> None:
        self.workcell.apply_torque(tau)

    def ball_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.workcell.ball_state()

    def normal_force(self) -> float:
        return self.workcell.contact_force()
