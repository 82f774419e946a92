"""The rigid SAPIEN 3 workcell: ground, table, lights, Panda + finger, eye-in-hand camera.

CPU physics (PhysX) and CPU rendering (Mesa lavapipe >= 24.3). World frame == robot base
frame (`panda_link0` at the origin), z up, table top at `SceneConfig.table_top_z`.

Camera frames: SAPIEN cameras look along their x axis (y left, z up). Everything this
module hands out uses the OpenCV optical frame (z forward, x right, y down); the fixed
rotation between the two is `CV_T_SAPCAM`. Pixel coordinates follow OpenCV too: the
centre of the top-left pixel is (0, 0), so cx = W/2 - 0.5 for a centred principal point
(SAPIEN's own intrinsic matrix uses pixel corners, cx = W/2; checked to 0.1 px).
`capture()` returns a `flatten.hal.Frame` (depth NaN where nothing was hit).
"""

from __future__ import annotations

import os
from pathlib import Path


def _default_vulkan_icd() -> None:
    """Use lavapipe when no Vulkan driver is chosen and no NVIDIA driver is installed."""
    if "VK_ICD_FILENAMES" in os.environ or "VK_DRIVER_FILES" in os.environ:
        return
    lvp = Path("/usr/share/vulkan/icd.d/lvp_icd.json")
    nvidia = [Path(d) / "nvidia_icd.json" for d in
              ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d")]
    if lvp.is_file() and not any(p.is_file() for p in nvidia):
        os.environ["VK_ICD_FILENAMES"] = str(lvp)


_default_vulkan_icd()

import numpy as np  # noqa: E402
import sapien  # noqa: E402
import sapien.render  # noqa: E402

from backends.panda import robot_model  # noqa: E402
from backends.sim.camera import SimulatedCamera  # noqa: E402
from flatten.hal import Frame, Intrinsics  # noqa: E402

from .brdf_lut import split_sum_brdf_lut  # noqa: E402
from .config import SceneConfig  # noqa: E402

# cv_T_sapcam: pose of the SAPIEN camera frame (x forward, y left, z up) in the OpenCV
# optical frame (z forward, x right, y down). Its columns are the SAPIEN axes in OpenCV axes.
CV_T_SAPCAM = np.array([[0.0, -1.0, 0.0, 0.0],
                        [0.0, 0.0, -1.0, 0.0],
                        [1.0, 0.0, 0.0, 0.0],
                        [0.0, 0.0, 0.0, 1.0]])
SAPCAM_T_CV = CV_T_SAPCAM.T.copy()  # a rotation: inverse = transpose


def pose_to_matrix(pose: sapien.Pose) -> np.ndarray:
    return np.asarray(pose.to_transformation_matrix(), dtype=float)


def matrix_to_pose(T: np.ndarray) -> sapien.Pose:
    return sapien.Pose(np.asarray(T, dtype=np.float32))


def brdf_lut_texture() -> sapien.render.RenderTexture:
    """The split-sum BRDF table (brdf_lut.py) as the texture a camera samples it from."""
    return sapien.render.RenderTexture(split_sum_brdf_lut(), 2, "R32G32Sfloat", address_mode="edge")


def _material(rgba, roughness: float = 0.8, metallic: float = 0.0, specular: float = 0.2):
    rgba = tuple(rgba) + (1.0,) * (4 - len(rgba))
    mat = sapien.render.RenderMaterial(base_color=list(rgba))
    mat.roughness = roughness
    mat.metallic = metallic
    mat.specular = specular
    return mat


class ClothVisual:
    """A render-only triangle mesh rebuilt from (n, 3) vertices and (m, 3) faces.

    Vertex normals are area-weighted face normals; both sides are drawn (faces duplicated
    with reversed winding and flipped normals). World-frame vertices.
    """

    def __init__(self, scene: sapien.Scene, rgb=(0.1, 0.25, 0.85), name: str = "cloth",
                 roughness: float = 0.9):
        self.scene = scene
        self.name = name
        self.material = _material(rgb, roughness=roughness, specular=0.1)
        self.entity: sapien.Entity | None = None

    @staticmethod
    def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
        v = np.asarray(vertices, np.float64)
        f = np.asarray(faces, np.int64)
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # 2 x area weighted
        n = np.zeros_like(v)
        for k in range(3):
            for c in range(3):
                n[:, c] += np.bincount(f[:, k], weights=fn[:, c], minlength=len(v))
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        return n / np.where(norm > 1e-12, norm, 1.0)

    def update(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        v = np.ascontiguousarray(vertices, np.float32)
        f = np.ascontiguousarray(faces, np.uint32)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise ValueError(f"expected (n,3) vertices and (m,3) faces, got {v.shape}, {f.shape}")
        n = self.vertex_normals(v, f).astype(np.float32)
        nv = len(v)
        verts = np.concatenate([v, v])
        normals = np.concatenate([n, -n])
        tris = np.concatenate([f, f[:, ::-1] + np.uint32(nv)]).astype(np.uint32)
        uvs = np.zeros((2 * nv, 2), np.float32)
        shape = sapien.render.RenderShapeTriangleMesh(verts, tris, normals, uvs, self.material)
        body = sapien.render.RenderBodyComponent()
        body.attach(shape)
        self.remove()
        entity = sapien.Entity()
        entity.name = self.name
        entity.add_component(body)
        self.scene.add_entity(entity)
        self.entity = entity

    @property
    def entity_id(self) -> int | None:
        """Per-scene id of the current mesh entity (changes at every `update`)."""
        return None if self.entity is None else int(self.entity.per_scene_id)

    def remove(self) -> None:
        if self.entity is not None:
            self.scene.remove_entity(self.entity)
            self.entity = None


class SapienWorkcellScene:
    """Builds and owns the SAPIEN scene; see the module docstring for frames."""

    def __init__(self, config: SceneConfig | None = None):
        self.config = cfg = config or SceneConfig()
        self.scene = scene = sapien.Scene()
        scene.set_timestep(cfg.timestep)
        self.time = 0.0

        self.table_material = scene.create_physical_material(
            cfg.finger_table_friction, cfg.finger_table_friction, 0.0)
        scene.add_ground(cfg.floor_z, render_material=_material(cfg.floor_rgb),
                         render_half_size=[4, 4])
        self.table = self._add_table()
        self._add_pedestal()
        self._add_lights()

        self.urdf_path = Path(cfg.robot_urdf or robot_model.panda_finger_urdf())
        self.robot = self._load_robot(self.urdf_path)
        self.links = {link.name: link for link in self.robot.links}
        self.tool_link = self.links[robot_model.TOOL_FRAME]
        self.camera_link = self.links[robot_model.CAMERA_FRAME]
        self.robot.set_qpos(np.asarray(cfg.q_init, np.float32))
        self.robot.set_qvel(np.zeros(self.robot.dof, np.float32))

        self.camera = scene.add_mounted_camera(
            "eye_in_hand", self.camera_link.entity, matrix_to_pose(CV_T_SAPCAM),
            cfg.width, cfg.height, np.deg2rad(cfg.fovy_deg), cfg.near, cfg.far)
        # our own lookup table: the renderer's costs 6-8 s of CPU on each process's first frame
        self.camera.set_texture("BRDFLUT", brdf_lut_texture())
        self.cloth_visuals: list[ClothVisual] = []
        self._markers: list[sapien.Entity] = []

    # --- construction ---------------------------------------------------------------
    def _add_table(self) -> sapien.Entity:
        cfg = self.config
        x0, x1 = cfg.table_x
        y0, y1 = cfg.table_y
        half = [(x1 - x0) / 2, (y1 - y0) / 2, (cfg.table_top_z - cfg.floor_z) / 2]
        centre = [(x0 + x1) / 2, (y0 + y1) / 2, (cfg.table_top_z + cfg.floor_z) / 2]
        b = self.scene.create_actor_builder()
        b.add_box_collision(half_size=half, material=self.table_material)
        b.add_box_visual(half_size=half, material=_material(cfg.table_rgb, roughness=0.9))
        b.set_initial_pose(sapien.Pose(centre))
        return b.build_static(name="table")

    def _add_pedestal(self) -> None:
        cfg = self.config
        h = (cfg.table_top_z - cfg.floor_z) / 2
        b = self.scene.create_actor_builder()  # visual only: the base link is fixed anyway
        b.add_box_visual(half_size=[0.12, 0.12, h], material=_material((0.2, 0.2, 0.22)))
        b.set_initial_pose(sapien.Pose([-0.02, 0, cfg.table_top_z - h]))
        b.build_static(name="pedestal")

    def _add_lights(self) -> None:
        cfg = self.config
        self.scene.set_ambient_light(list(cfg.ambient))
        self.scene.add_directional_light(
            list(cfg.key_direction), list(cfg.key_rgb), shadow=cfg.shadows,
            position=[0.5, 0.0, 1.0], shadow_scale=1.5, shadow_near=-3.0, shadow_far=3.0,
            shadow_map_size=cfg.shadow_map_size)
        self.scene.add_directional_light(list(cfg.fill_direction), list(cfg.fill_rgb),
                                         shadow=False)

    def _load_robot(self, urdf: Path) -> sapien.physx.PhysxArticulation:
        loader = self.scene.create_urdf_loader()
        loader.fix_root_link = True
        robot = loader.load(str(urdf))
        if robot is None:
            raise RuntimeError(f"SAPIEN failed to load {urdf}")
        for joint in robot.active_joints:
            # torque control: no PD drive; no joint friction so PhysX matches Pinocchio
            joint.set_drive_properties(stiffness=0.0, damping=0.0, force_limit=1e6)
            joint.set_friction(0.0)
        for link in robot.links:
            link.linear_damping = 0.0
            link.angular_damping = 0.0
            link.disable_gravity = False
            for shape in link.collision_shapes:
                # no self-collision (g2/g3 ignore rule); collide with everything else
                shape.set_collision_groups([1, 1, 1 << 1, 1])
        robot.set_solver_position_iterations(8)
        robot.set_solver_velocity_iterations(2)
        robot.set_sleep_threshold(0.0)
        return robot

    # --- state ------------------------------------------------------------------------
    @property
    def timestep(self) -> float:
        return self.config.timestep

    @property
    def table_top_z(self) -> float:
        return self.config.table_top_z

    @property
    def base_T_world(self) -> np.ndarray:
        return np.linalg.inv(pose_to_matrix(self.robot.get_root_pose()))

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.scene.step()
            self.time += self.config.timestep

    def pass_time(self, seconds: float) -> None:
        """The clock moves on with the world held still (the arm moved kinematically)."""
        self.time += seconds

    def link_pose(self, name: str) -> np.ndarray:
        """base_T_link (4x4)."""
        return self.base_T_world @ pose_to_matrix(self.links[name].entity_pose)

    def contact_force(self, link_name: str = "finger_rod", other: str | None = "table") -> np.ndarray:
        """Contact force (N, world axes) exerted ON `link_name` by `other` (any body if
        None) during the last physics step: sum of contact impulses / timestep."""
        link = self.links[link_name]
        total = np.zeros(3)
        for contact in self.scene.get_contacts():
            b0, b1 = contact.bodies
            # PhysX reports the impulse that acts on bodies[0] (normal from 1 towards 0)
            if b0 is link:
                sign, peer = 1.0, b1
            elif b1 is link:
                sign, peer = -1.0, b0
            else:
                continue
            if other is not None and peer.entity.name != other:
                continue
            for point in contact.points:
                total += sign * np.asarray(point.impulse, float)
        return total / self.config.timestep

    # --- rendering ----------------------------------------------------------------------
    def intrinsics(self) -> Intrinsics:
        K = np.asarray(self.camera.get_intrinsic_matrix(), float)
        return Intrinsics(self.config.width, self.config.height, float(K[0, 0]),
                          float(K[1, 1]), float(K[0, 2]) - 0.5, float(K[1, 2]) - 0.5)

    def base_T_cam(self) -> np.ndarray:
        """Camera pose (OpenCV optical frame) in the robot base frame."""
        world_T_sapcam = pose_to_matrix(self.camera.get_global_pose())
        return self.base_T_world @ world_T_sapcam @ SAPCAM_T_CV

    def capture(self) -> Frame:
        """Render the eye-in-hand camera: rgb (H, W, 3) uint8, depth (H, W) float32 metres
        along the optical axis (NaN where nothing was hit), intrinsics, base_T_cam, stamp
        (simulated seconds)."""
        self.scene.update_render()
        self.camera.take_picture()
        rgba = self.camera.get_picture("Color")
        rgb = (np.clip(rgba[..., :3], 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
        position = self.camera.get_picture("Position")  # OpenGL camera space, w = z-buffer
        hit = position[..., 3] < 1.0
        depth = np.where(hit, -position[..., 2], np.nan).astype(np.float32)
        return Frame(rgb, depth, self.intrinsics(), self.base_T_cam(), self.time)

    def segmentation(self) -> np.ndarray:
        """(H, W) int32 entity per-scene ids of the last `capture()` (0: nothing). Ground
        truth for tests and oracles: compare with `ClothVisual.entity_id` or an entity's
        `per_scene_id` (read it while the entity is in the scene; it is 0 afterwards).
        Call only after a capture: reading pictures before the first `take_picture`
        crashes SAPIEN 3.0.3 (segmentation fault)."""
        return self.camera.get_picture("Segmentation")[..., 1].astype(np.int32)

    def add_cloth_visual(self, rgb=(0.1, 0.25, 0.85), name: str = "cloth") -> ClothVisual:
        visual = ClothVisual(self.scene, rgb, name)
        self.cloth_visuals.append(visual)
        return visual

    def add_marker(self, position, radius: float = 0.01, rgb=(0.9, 0.1, 0.1),
                   name: str = "marker") -> sapien.Entity:
        """A visual-only sphere at `position` (base frame)."""
        b = self.scene.create_actor_builder()
        b.add_sphere_visual(radius=radius, material=_material(rgb))
        world_T_base = np.linalg.inv(self.base_T_world)
        b.set_initial_pose(sapien.Pose(world_T_base[:3, :3] @ np.asarray(position, float)
                                       + world_T_base[:3, 3]))
        entity = b.build_static(name=name)
        self._markers.append(entity)
        return entity

    def add_chessboard(self, board, base_T_board: np.ndarray) -> list[sapien.Entity]:
        """A printed chessboard (visual only, 1 mm white plate, black squares on it) lying at
        `base_T_board` (board z points into the board). `board` is a
        `flatten.calibration.Chessboard`."""
        world_T_board = np.linalg.inv(self.base_T_world) @ base_T_board
        x0, y0, x1, y1 = board.extent()
        # the plate's top face is the board plane z = 0 (z points down into the board)
        plate = self.scene.create_actor_builder()
        plate.add_box_visual(pose=sapien.Pose([(x0 + x1) / 2, (y0 + y1) / 2, 0.0005]),
                             half_size=[(x1 - x0) / 2, (y1 - y0) / 2, 0.0005],
                             material=_material((0.95, 0.95, 0.95), roughness=0.9))
        half = board.square_m / 2
        black = _material((0.03, 0.03, 0.03), roughness=0.9)
        for cx, cy in board.dark_squares():
            plate.add_box_visual(pose=sapien.Pose([cx, cy, -0.00005]), half_size=[half, half, 0.00005],
                                 material=black)
        plate.set_initial_pose(matrix_to_pose(world_T_board))
        entity = plate.build_static(name="chessboard")
        self._markers.append(entity)
        return [entity]

    def clear_markers(self) -> None:
        for m in self._markers:
            self.scene.remove_entity(m)
        self._markers.clear()


class SapienCamera(SimulatedCamera):
    """`flatten.hal.Camera` over the scene's eye-in-hand camera. `before_capture` (e.g.
    pushing the cloth simulation's vertices into a `ClothVisual`) runs before each render."""

    def __init__(self, workcell: SapienWorkcellScene, before_capture=None):
        super().__init__(before_capture)
        self.workcell = workcell

    def render(self) -> Frame:
        return self.workcell.capture()

    def image_size(self) -> tuple[int, int]:
        return self.workcell.config.width, self.workcell.config.height
