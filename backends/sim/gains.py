"""The gains of the Cartesian impedance law (backends/sim/control.py), numpy only: an arm's
settings are checked without loading the robot model."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

import numpy as np


@dataclass
class ImpedanceGains:
    """Gains of the Cartesian impedance law (SI units, base axes).

    stiffness: [kx, ky, kz] N/m and [krx, kry, krz] Nm/rad of the tool spring.
    damping_ratio: zeta of the factorisation-design damping; or give `damping` (6,) to
        use a fixed diagonal damping [N s/m, Nm s/rad] instead.
    nullspace_stiffness / nullspace_damping: joint-space posture spring (Nm/rad, Nm s/rad)
        projected into the task null space ("dynamic": dynamically consistent, "pinv":
        pseudo-inverse projector).
    max_force / max_moment: saturation of the norm of the linear / angular part of the
        commanded wrench; wrench_limit (6,) optionally clips each component as well (e.g. a
        small |Fz| for pressing).
    torque_scale: fraction of the URDF effort limits used as torque saturation.
    max_torque_rate: Nm/s limit on the change of commanded torque (Franka: 1000), needs dt.
    """

    stiffness: np.ndarray = field(
        default_factory=lambda: np.array([1500.0, 1500.0, 1500.0, 80.0, 80.0, 80.0]))
    damping_ratio: float = 1.0
    damping: np.ndarray | None = None
    nullspace_stiffness: float = 5.0
    nullspace_damping: float | None = None  # default 2 sqrt(k_n) (unit inertia)
    nullspace: Literal["dynamic", "pinv"] = "dynamic"
    max_force: float = 60.0
    max_moment: float = 10.0
    wrench_limit: np.ndarray | None = None
    torque_scale: float = 1.0
    max_torque_rate: float | None = 1000.0

    def __post_init__(self) -> None:
        self.stiffness = np.asarray(self.stiffness, float).reshape(6)
        if self.damping is not None:
            self.damping = np.asarray(self.damping, float).reshape(6)
        if self.wrench_limit is not None:
            self.wrench_limit = np.asarray(self.wrench_limit, float).reshape(6)
        if np.any(self.stiffness < 0):
            raise ValueError(f"stiffness must be >= 0, got {self.stiffness}")
        if self.nullspace not in ("dynamic", "pinv"):
            raise ValueError(f"nullspace must be 'dynamic' or 'pinv', got {self.nullspace!r}")

    def replace(self, **changes) -> ImpedanceGains:
        return dataclasses.replace(self, **changes)
