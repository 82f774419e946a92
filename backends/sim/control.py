"""Cartesian impedance control on the Panda's Pinocchio model (backends/panda/kinematics.py).

Shared by the simulated arms: each backend reads joint positions and velocities from its
physics engine, asks `CartesianImpedanceController.torque` for joint torques and applies
them. Only numpy and Pinocchio here; the URDF comes in as a path
(`backends.panda.robot_model.panda_finger_urdf()` for the Panda with the finger).

Conventions: poses are 4x4 homogeneous matrices `base_T_frame` in the model's root frame
(the robot base); twists and wrenches are 6-vectors [linear; angular] in base axes, at the
controlled frame's origin (Pinocchio's LOCAL_WORLD_ALIGNED).

The control law (Albu-Schaeffer/Ott style, without inertia shaping):

    e   = [p_des - p ;  R log3(R^T R_des)]             pose error, base axes
    F   = sat(Lambda a_des + K e + D (xdot_des - J qdot))   wrench at the tool, saturated
    tau = J^T F + N^T (K_n (q_n - q) - D_n qdot) + C(q, qdot) qdot + g(q)
    tau = clip(tau, -tau_max, tau_max)  (+ an optional torque-rate limit)

with D from the damping-ratio "factorisation design" D = zeta (A K1 + K1 A), A = sqrt(Lambda),
K1 = sqrt(K), Lambda = (J M^-1 J^T)^-1 the task-space inertia, and N^T either the
dynamically consistent null-space projector I - J^T Lambda J M^-1 or the simple
I - J^T pinv(J)^T.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from backends.panda.kinematics import LWA, ArmModel, pose_error
from backends.sim.gains import ImpedanceGains


@dataclass
class ControllerState:
    """What the last `torque` call saw and commanded (for logs and tests)."""

    tool_pose: np.ndarray
    tool_twist: np.ndarray
    pose_error: np.ndarray
    wrench: np.ndarray
    tau: np.ndarray


class CartesianImpedanceController:
    """tau = J^T F + null-space posture + C qd + g, with wrench and torque saturation."""

    def __init__(self, model: ArmModel, gains: ImpedanceGains | None = None,
                 q_nullspace: np.ndarray | None = None):
        self.model = model
        self.gains = gains or ImpedanceGains()
        self.q_nullspace = None if q_nullspace is None else np.asarray(q_nullspace, float)
        self.state: ControllerState | None = None
        self._tau_prev: np.ndarray | None = None

    def reset(self) -> None:
        self._tau_prev = None
        self.state = None

    def torque(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        base_T_target: np.ndarray,
        target_twist: np.ndarray | None = None,
        dt: float | None = None,
        feedforward_wrench: np.ndarray | None = None,
        target_accel: np.ndarray | None = None,
    ) -> np.ndarray:
        """Joint torques (nv,) that pull the tool towards base_T_target (4x4).

        target_twist (6,) and target_accel (6,) are the target's velocity and acceleration
        (base axes); the acceleration enters as the feedforward Lambda a_des, so a moving
        target is tracked without lag even with a soft spring."""
        m, g = self.model, self.gains
        model, data = m.model, m.data
        q = np.asarray(q, float)
        qd = np.asarray(qd, float)

        # (Written for a 500 Hz loop in Python: a handful of small-matrix calls, no masks.)
        pin.computeAllTerms(model, data, q, qd)  # M, nle, Jacobians, kinematics
        pin.updateFramePlacements(model, data)
        base_T_tool = data.oMf[m.tool_id].homogeneous
        J = pin.getFrameJacobian(model, data, m.tool_id, LWA)
        M = data.M  # upper triangle filled: mirror it
        M[m.lower] = M.T[m.lower]
        Minv_Jt = np.linalg.solve(M, J.T)
        Lambda = np.linalg.inv(J @ Minv_Jt + 1e-6 * np.eye(6))

        e = pose_error(base_T_tool, base_T_target)
        xd = J @ qd
        if g.damping is not None:
            D = np.diag(g.damping)
        else:
            w, v = np.linalg.eigh(Lambda)  # D = zeta (sqrt(Lambda) K1 + K1 sqrt(Lambda)), K1 = sqrt(K)
            A = (v * np.sqrt(np.maximum(w, 0.0))) @ v.T
            k1 = np.sqrt(g.stiffness)
            D = g.damping_ratio * (A * k1 + k1[:, None] * A)
        F = g.stiffness * e - D @ xd
        if target_twist is not None:
            F += D @ np.asarray(target_twist, float)
        if target_accel is not None:
            F += Lambda @ np.asarray(target_accel, float)
        if feedforward_wrench is not None:
            F += np.asarray(feedforward_wrench, float)
        F = self.saturate_wrench(F)

        tau = J.T @ F
        if g.nullspace_stiffness > 0 or g.nullspace_damping:
            q_n = self.q_nullspace if self.q_nullspace is not None else q
            kn = g.nullspace_stiffness
            dn = 2.0 * np.sqrt(kn) if g.nullspace_damping is None else g.nullspace_damping
            tau0 = kn * (q_n - q) - dn * qd
            if g.nullspace == "dynamic":
                tau += tau0 - J.T @ (Lambda @ (Minv_Jt.T @ tau0))  # (I - J^T Lambda J M^-1) tau0
            else:
                J_pinv = np.linalg.pinv(J, rcond=1e-4)
                tau += tau0 - J.T @ (J_pinv.T @ tau0)
        tau += data.nle

        tau_max = g.torque_scale * m.effort_limit
        if dt is not None and g.max_torque_rate is not None and self._tau_prev is not None:
            step = g.max_torque_rate * dt
            tau = np.minimum(np.maximum(tau, self._tau_prev - step), self._tau_prev + step)
        tau = np.minimum(np.maximum(tau, -tau_max), tau_max)
        self._tau_prev = tau.copy()
        self.state = ControllerState(base_T_tool.copy(), xd, e, F, tau.copy())
        return tau

    def saturate_wrench(self, F: np.ndarray) -> np.ndarray:
        g = self.gains
        F = F.copy()
        if g.wrench_limit is not None:
            F = np.clip(F, -g.wrench_limit, g.wrench_limit)
        for sl, limit in ((slice(0, 3), g.max_force), (slice(3, 6), g.max_moment)):
            n = np.linalg.norm(F[sl])
            if n > limit:
                F[sl] *= limit / n
        return F


def joint_impedance_torque(model: ArmModel, q: np.ndarray, qd: np.ndarray, q_des: np.ndarray,
                           stiffness: float | np.ndarray = 200.0,
                           damping: float | np.ndarray | None = None,
                           qd_des: np.ndarray | None = None) -> np.ndarray:
    """tau = K (q_des - q) + D (qd_des - qd) + C qd + g, clipped to the effort limits."""
    k = np.broadcast_to(np.asarray(stiffness, float), (model.nv,))
    d = 2.0 * np.sqrt(k) if damping is None else np.broadcast_to(np.asarray(damping, float),
                                                                 (model.nv,))
    qd_des = np.zeros(model.nv) if qd_des is None else np.asarray(qd_des, float)
    tau = k * (np.asarray(q_des) - q) + d * (qd_des - qd) + model.nle(q, qd)
    return np.clip(tau, -model.effort_limit, model.effort_limit)
