"""The Panda + finger's kinematics on a Pinocchio model: forward kinematics, Jacobians,
dynamics terms and inverse kinematics. Shared by the simulated arms (their impedance
controller, backends/sim/control.py) and the real one (its reach checks and its taught
observe pose), so both cells agree on where the tool is.

Poses are 4x4 homogeneous matrices `base_T_frame` in the model's root frame (the robot
base); twists are 6-vectors [linear; angular] in base axes (Pinocchio's LOCAL_WORLD_ALIGNED).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class IKError(RuntimeError):
    """Inverse kinematics did not reach the target within tolerance."""


def pose_error(base_T_tool: np.ndarray, base_T_target: np.ndarray) -> np.ndarray:
    """6-vector [p_target - p ; R log3(R^T R_target)] in base axes (metres, radians)."""
    R = base_T_tool[:3, :3]
    e = np.empty(6)
    e[:3] = base_T_target[:3, 3] - base_T_tool[:3, 3]
    e[3:] = R @ pin.log3(R.T @ base_T_target[:3, :3])
    return e


class ArmModel:
    """A fixed-base Pinocchio model of an arm plus a named tool frame.

    q vectors have `nq` entries in the model's joint order (`joint_names`).
    """

    def __init__(self, urdf_path: str | Path, tool_frame: str = "finger_tip"):
        self.urdf_path = Path(urdf_path)
        self.model: pin.Model = pin.buildModelFromUrdf(str(self.urdf_path))
        self.data: pin.Data = self.model.createData()
        if not self.model.existFrame(tool_frame):
            raise ValueError(f"{urdf_path} has no frame {tool_frame!r}")
        self.tool_frame = tool_frame
        self.tool_id = self.model.getFrameId(tool_frame)
        self.nq, self.nv = self.model.nq, self.model.nv
        self.joint_names = [self.model.names[i] for i in range(1, self.model.njoints)]
        self.q_lower = np.array(self.model.lowerPositionLimit)
        self.q_upper = np.array(self.model.upperPositionLimit)
        self.effort_limit = np.array(self.model.effortLimit)
        self.lower = np.tril_indices(self.nv, -1)  # below the diagonal (mirroring Pinocchio's upper M)
        self._origins_data: pin.Data | None = None

    def joint_origins(self, q: np.ndarray) -> np.ndarray:
        """(njoints, 3) the base and each joint's origin in the base frame at `q` (forward
        kinematics on data of its own, so the controller's is left as it was)."""
        if self._origins_data is None:
            self._origins_data = self.model.createData()
        pin.forwardKinematics(self.model, self._origins_data, np.asarray(q, float))
        return np.vstack([np.zeros(3)] + [np.asarray(self._origins_data.oMi[i].translation)
                                          for i in range(1, self.model.njoints)])

    def frame_id(self, frame: str | None) -> int:
        return self.tool_id if frame is None else self.model.getFrameId(frame)

    def fk(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """base_T_frame (4x4) at configuration q; the tool frame by default."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        return self.data.oMf[self.frame_id(frame)].homogeneous.copy()

    def jacobian(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """6 x nv frame Jacobian, LOCAL_WORLD_ALIGNED (base axes, at the frame origin)."""
        q = np.asarray(q, float)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, self.frame_id(frame), LWA).copy()

    def tool_twist(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Tool twist [v; w] in base axes at the tool origin."""
        return self.jacobian(q) @ np.asarray(qd, float)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, float)).copy()

    def nle(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, qd) qd + g(q), Pinocchio's nonLinearEffects (the RNEA with zero acceleration)."""
        return pin.nonLinearEffects(self.model, self.data, np.asarray(q, float),
                                    np.asarray(qd, float)).copy()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        M = pin.crba(self.model, self.data, np.asarray(q, float))
        return np.triu(M) + np.triu(M, 1).T

    def clip_q(self, q: np.ndarray, margin: float = 0.0) -> np.ndarray:
        return np.clip(q, self.q_lower + margin, self.q_upper - margin)

    def solve_ik(
        self,
        target_pose: np.ndarray,
        q0: np.ndarray,
        *,
        frame: str | None = None,
        q_rest: np.ndarray | None = None,
        rest_weight: float = 0.05,
        damping: float = 1e-3,
        max_iters: int = 400,
        step: float = 1.0,
        tol_pos: float = 1e-5,
        tol_rot: float = 1e-4,
        limit_margin: float = 0.02,
        stall_iters: int = 40,
    ) -> np.ndarray:
        """Damped-least-squares IK: q with fk(q, frame) == target_pose (4x4 base_T_frame).

        Starts from q0; a small null-space pull towards q_rest (default q0) keeps the
        posture near the start. Joint limits (minus `limit_margin`) are enforced by
        clipping. Raises IKError if the tolerances are not met after `max_iters`, or as soon
        as `stall_iters` iterations take less than 5 % off the error (a target beyond reach or
        held off by a limit: a reach check over a few seeds and turns must not spend 400
        iterations on each miss).
        """
        model, data = self.model, self.data
        fid = self.frame_id(frame)
        target = pin.SE3(np.asarray(target_pose, float))
        q = self.clip_q(np.asarray(q0, float).copy(), limit_margin)
        q_rest = q.copy() if q_rest is None else np.asarray(q_rest, float)
        err = np.full(6, np.inf)
        size: list[float] = []  # |dp| + 0.1 m x |dR| per iteration
        for it in range(max_iters):
            pin.framesForwardKinematics(model, data, q)
            current = data.oMf[fid]
            err = pin.log6(current.actInv(target)).vector  # in the frame's own axes
            if np.linalg.norm(err[:3]) < tol_pos and np.linalg.norm(err[3:]) < tol_rot:
                return q
            size.append(float(np.linalg.norm(err[:3]) + 0.1 * np.linalg.norm(err[3:])))
            if it >= stall_iters and size[-1] > 0.95 * size[-1 - stall_iters]:
                break
            iMd = current.actInv(target)
            J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL)
            J = pin.Jlog6(iMd.inverse()) @ J  # d(err)/dq = -J
            J_pinv = J.T @ np.linalg.inv(J @ J.T + damping**2 * np.eye(6))
            dq = J_pinv @ err
            dq += (np.eye(self.nv) - J_pinv @ J) @ (rest_weight * (q_rest - q))
            q = self.clip_q(pin.integrate(model, q, step * dq), limit_margin)
        raise IKError(
            f"IK for frame {model.frames[fid].name!r} did not converge in {len(size)} iterations: "
            f"|dp| = {np.linalg.norm(err[:3]):.2e} m, |dR| = {np.linalg.norm(err[3:]):.2e} rad")


def solve_ik(model: ArmModel, target_pose: np.ndarray, q0: np.ndarray, **kwargs) -> np.ndarray:
    """Functional form of `ArmModel.solve_ik`."""
    return model.solve_ik(target_pose, q0, **kwargs)
