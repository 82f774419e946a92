"""The rigid world of the PyBullet workcell: table, floor, the Panda + finger, the eye-in-hand
camera (TinyRenderer on the CPU) and a visual-only proxy of the cloth.

Frames: Bullet's world frame is the robot base frame (`panda_link0` at the origin); the
table top is the plane z = `table_top_z`. The camera is the URDF link `camera_optical`
(OpenCV: z forward, x right, y down); `capture()` renders it with an OpenGL view matrix
(GL camera = OpenCV camera rotated pi about x) and returns depth in metres along the
optical axis, linearised from the z-buffer, NaN where nothing was hit. Intrinsics come
from the projection matrix: fy = P11 H / 2, fx = P00 W / 2, and the principal point at
(W/2, H/2 - 1): TinyRenderer samples each pixel at its corner, not its centre, and flips
the rows, so its image sits half a pixel right and half a pixel up of the centre-sampled
pinhole (measured with markers and the chessboard's outline, at 720x720, 640x480 and
641x481; tests/backends/test_pybullet_calibration.py checks it).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from backends.panda import robot_model
from backends.sim.camera import SimulatedCamera
from flatten.hal import Frame, Intrinsics

from ._quiet import connect, p
from .config import SceneConfig

T = TypeVar("T")
GL_T_CV = np.diag([1.0, -1.0, -1.0, 1.0])  # pose of the OpenCV camera frame in the GL one (self-inverse)


def _quaternion(R: np.ndarray) -> list[float]:
    """(x, y, z, w) of a rotation matrix (Bullet's order)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(R, float)).as_quat().tolist()


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (unit; zero-area neighbourhoods get +z)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.where(norm > 1e-12, n / np.where(norm > 1e-12, norm, 1.0), [0.0, 0.0, 1.0])


class BulletScene:
    """Owns the rigid-world client (DIRECT mode, no module-level state)."""

    def __init__(self, config: SceneConfig | None = None) -> None:
        self.config = cfg = config or SceneConfig()
        self.client = c = connect()
        c.setGravity(0, 0, -9.81)
        c.setTimeStep(cfg.timestep)
        c.setPhysicsEngineParameter(deterministicOverlappingPairs=1)
        self.time = 0.0
        self._cache: dict[str, Any] = {}  # what was read from Bullet since the last step
        self.table = self._add_table()
        self._add_floor_and_pedestal()
        self.urdf_path = Path(cfg.robot_urdf or robot_model.panda_finger_urdf())
        self.robot = c.loadURDF(str(self.urdf_path), [0, 0, 0], [0, 0, 0, 1], useFixedBase=True,
                                flags=p.URDF_USE_INERTIA_FROM_FILE)
        self.links: dict[str, int] = {}
        self.joints: list[int] = []
        self.joint_names: list[str] = []
        for j in range(c.getNumJoints(self.robot)):
            info = c.getJointInfo(self.robot, j)
            self.links[info[12].decode()] = j
            if info[2] == p.JOINT_REVOLUTE:
                self.joints.append(j)
                self.joint_names.append(info[1].decode())
        for j in range(-1, c.getNumJoints(self.robot)):
            c.changeDynamics(self.robot, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)
        self.ball_link = self.links["finger_rod"]  # the only colliding finger part
        self.tool_link = self.links[robot_model.TOOL_FRAME]
        self.camera_link = self.links[robot_model.CAMERA_FRAME]
        c.changeDynamics(self.robot, self.ball_link, lateralFriction=cfg.finger_table_friction)
        # torque control: switch off the default velocity motors once
        c.setJointMotorControlArray(self.robot, self.joints, p.VELOCITY_CONTROL, forces=[0.0] * len(self.joints))
        self.set_q(cfg.q_init)
        self.cloth_body: int | None = None
        self.markers: list[int] = []  # visual-only bodies: chessboard, test markers
        aspect = cfg.width / cfg.height
        self.projection = c.computeProjectionMatrixFOV(cfg.fovy_deg, aspect, cfg.near, cfg.far)

    # --- construction ---------------------------------------------------------------
    def _add_table(self) -> int:
        cfg, c = self.config, self.client
        x0, x1 = cfg.table_x
        y0, y1 = cfg.table_y
        half = [(x1 - x0) / 2, (y1 - y0) / 2, (cfg.table_top_z - cfg.floor_z) / 2]
        centre = [(x0 + x1) / 2, (y0 + y1) / 2, (cfg.table_top_z + cfg.floor_z) / 2]
        col = c.createCollisionShape(p.GEOM_BOX, halfExtents=half)
        vis = c.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=list(cfg.table_rgb) + [1.0],
                                  specularColor=[0.05, 0.05, 0.05])
        table = c.createMultiBody(0, col, vis, centre)
        c.changeDynamics(table, -1, lateralFriction=cfg.finger_table_friction)
        return table

    def _add_floor_and_pedestal(self) -> None:
        cfg, c = self.config, self.client
        vis = c.createVisualShape(p.GEOM_BOX, halfExtents=[4, 4, 0.01], rgbaColor=list(cfg.floor_rgb) + [1.0])
        c.createMultiBody(0, -1, vis, [0, 0, cfg.floor_z - 0.01])
        h = (cfg.table_top_z - cfg.floor_z) / 2
        vis = c.createVisualShape(p.GEOM_BOX, halfExtents=[0.12, 0.12, h], rgbaColor=[0.2, 0.2, 0.22, 1.0])
        c.createMultiBody(0, -1, vis, [-0.02, 0, cfg.table_top_z - h])

    # --- state ------------------------------------------------------------------------
    @property
    def timestep(self) -> float:
        return self.config.timestep

    @property
    def table_top_z(self) -> float:
        return self.config.table_top_z

    # The controller reads q, qdot, the ball and the contact force several times per physics
    # step (torque, trace, step hooks); each is read from Bullet once per step and cached.
    def _cached(self, key: str, read: Callable[[], T]) -> T:
        value = self._cache.get(key)
        if value is None:
            value = self._cache[key] = read()
        return value

    def _joint_states(self) -> tuple[np.ndarray, np.ndarray]:
        states = self.client.getJointStates(self.robot, self.joints)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def q(self) -> np.ndarray:
        return self._cached("joints", self._joint_states)[0].copy()

    def qd(self) -> np.ndarray:
        return self._cached("joints", self._joint_states)[1].copy()

    def set_q(self, q, qd=None) -> None:
        qd = np.zeros(len(self.joints)) if qd is None else qd
        for j, a, v in zip(self.joints, q, qd):
            self.client.resetJointState(self.robot, j, float(a), float(v))
        self._cache.clear()

    def apply_torque(self, tau: np.ndarray) -> None:
        self.client.setJointMotorControlArray(self.robot, self.joints, p.TORQUE_CONTROL,
                                              forces=[float(t) for t in tau])

    def step(self) -> None:
        self.client.stepSimulation()
        self._cache.clear()
        self.time += self.config.timestep

    def pass_time(self, seconds: float) -> None:
        """The clock moves on with the world held still (the arm moved kinematically)."""
        self.time += seconds

    def link_pose(self, link: int) -> np.ndarray:
        s = self.client.getLinkState(self.robot, link, computeForwardKinematics=1)
        T = np.eye(4)
        T[:3, :3] = np.reshape(self.client.getMatrixFromQuaternion(s[5]), (3, 3))
        T[:3, 3] = s[4]
        return T

    def ball_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Ball centre (the tool frame) position and linear velocity, world = base frame."""
        pos, vel = self._cached("ball", self._read_ball)
        return pos.copy(), vel.copy()

    def _read_ball(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.client.getLinkState(self.robot, self.tool_link, computeLinkVelocity=1, computeForwardKinematics=1)
        return np.asarray(s[4], float), np.asarray(s[6], float)

    def contact_force(self) -> float:
        """Upward force (N) of the table on the finger ball in the last step."""
        return self._cached("force", self._read_contact_force)

    def _read_contact_force(self) -> float:
        total = 0.0
        for cp in self.client.getContactPoints(self.robot, self.table, self.ball_link, -1):
            total += cp[9] * cp[7][2]  # normal force along the normal on the table (B -> A)
        return float(total)

    # --- rendering ----------------------------------------------------------------------
    def intrinsics(self) -> Intrinsics:
        cfg = self.config
        P = np.reshape(self.projection, (4, 4)).T  # column-major -> row-major
        return Intrinsics(cfg.width, cfg.height, float(P[0, 0] * cfg.width / 2), float(P[1, 1] * cfg.height / 2),
                          cfg.width / 2, cfg.height / 2 - 1.0)

    def base_T_cam(self) -> np.ndarray:
        return self.link_pose(self.camera_link)

    def set_cloth_mesh(self, vertices: np.ndarray, faces: np.ndarray, rgb) -> int:
        """Replace the cloth's visual proxy: both sides, smooth vertex normals. Returns the
        body id (the segmentation buffer's id for cloth pixels)."""
        c = self.client
        v = np.asarray(vertices, float)
        f = np.asarray(faces, np.int64)
        n = vertex_normals(v, f)
        nv = len(v)
        verts = np.concatenate([v, v])
        normals = np.concatenate([n, -n])
        tris = np.concatenate([f, f[:, ::-1] + nv]).ravel()
        if self.cloth_body is not None:
            c.removeBody(self.cloth_body)
        vis = c.createVisualShape(p.GEOM_MESH, vertices=verts.tolist(), indices=tris.astype(int).tolist(),
                                  normals=normals.tolist(), rgbaColor=list(rgb) + [1.0],
                                  specularColor=[0.02, 0.02, 0.02])
        self.cloth_body = c.createMultiBody(0, -1, vis, [0, 0, 0])
        return self.cloth_body

    def remove_cloth_mesh(self) -> None:
        if self.cloth_body is not None:
            self.client.removeBody(self.cloth_body)
            self.cloth_body = None

    def add_chessboard(self, board, base_T_board: np.ndarray) -> list[int]:
        """A printed chessboard (visual only: a 1 mm white plate, black squares on it) lying
        at `base_T_board` (board z points into the board; the plate's top face is the board
        plane z = 0). `board` is a `flatten.calibration.Chessboard`. Returns the body ids."""
        c = self.client
        x0, y0, x1, y1 = board.extent()
        R, t = base_T_board[:3, :3], base_T_board[:3, 3]
        orientation = _quaternion(R)

        def box(centre_board, half, rgb) -> int:
            vis = c.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=list(rgb) + [1.0],
                                      specularColor=[0.0, 0.0, 0.0])
            return c.createMultiBody(0, -1, vis, (R @ np.asarray(centre_board) + t).tolist(), orientation)

        bodies = [box([(x0 + x1) / 2, (y0 + y1) / 2, 0.0005], [(x1 - x0) / 2, (y1 - y0) / 2, 0.0005],
                      (0.95, 0.95, 0.95))]
        half = board.square_m / 2
        for cx, cy in board.dark_squares():
            bodies.append(box([cx, cy, -0.00005], [half, half, 0.00005], (0.03, 0.03, 0.03)))
        self.markers.extend(bodies)
        return bodies

    def add_marker(self, position, radius: float = 0.004, rgb=(0.9, 0.1, 0.1)) -> int:
        """A visual-only sphere (tests: where does a known 3D point land in the image?)."""
        c = self.client
        vis = c.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=list(rgb) + [1.0])
        body = c.createMultiBody(0, -1, vis, [float(v) for v in position])
        self.markers.append(body)
        return body

    def clear_markers(self) -> None:
        for body in self.markers:
            self.client.removeBody(body)
        self.markers.clear()

    def capture(self) -> tuple[Frame, np.ndarray]:
        """Render the eye-in-hand camera: the Frame and the segmentation buffer (body ids)."""
        cfg, c = self.config, self.client
        base_T_cam = self.base_T_cam()
        view = np.linalg.inv(base_T_cam @ GL_T_CV)  # GL camera frame from the world
        light = -np.asarray(cfg.light_direction, float)
        light /= np.linalg.norm(light)
        _, _, rgba, zbuf, seg = c.getCameraImage(
            cfg.width, cfg.height, viewMatrix=view.T.ravel().tolist(), projectionMatrix=self.projection,
            lightDirection=(light * 2.0).tolist(), lightColor=list(cfg.light_rgb), lightDistance=2.0,
            shadow=int(cfg.shadows), lightAmbientCoeff=cfg.ambient, lightDiffuseCoeff=cfg.diffuse,
            lightSpecularCoeff=cfg.specular, renderer=p.ER_TINY_RENDERER)
        rgb = np.ascontiguousarray(np.reshape(rgba, (cfg.height, cfg.width, 4))[..., :3], dtype=np.uint8)
        zb = np.reshape(zbuf, (cfg.height, cfg.width)).astype(np.float64)
        seg = np.reshape(seg, (cfg.height, cfg.width)).astype(np.int32)
        near, far = cfg.near, cfg.far
        depth = far * near / (far - (far - near) * zb)
        depth = np.where((zb < 1.0) & (seg >= 0), depth, np.nan).astype(np.float32)
        return Frame(rgb, depth, self.intrinsics(), base_T_cam, self.time), seg

    def close(self) -> None:
        try:
            self.client.disconnect()
        except p.error:  # already disconnected
            pass


class BulletCamera(SimulatedCamera):
    """`flatten.hal.Camera` over the scene's eye-in-hand camera; `before_capture` (pushing
    the cloth into the visual proxy) runs before each render."""

    def __init__(self, scene: BulletScene, before_capture=None) -> None:
        super().__init__(before_capture)
        self.scene = scene
        self.last_segmentation: np.ndarray | None = None

    def render(self) -> Frame:
        frame, self.last_segmentation = self.scene.capture()
        return frame

    def image_size(self) -> tuple[int, int]:
        return self.scene.config.width, self.scene.config.height
