"""The PyBullet workcell: the Panda + finger and the camera in one Bullet world, the cloth
(Bullet's mass-spring soft body) in a second, deformable one, coupled by the pinch rule.

Both worlds are DIRECT-mode `BulletClient`s owned by the workcell (no module-level
pybullet state). The arm steps at 1/480 s under the shared impedance controller; every
`cloth_every` arm steps the cloth world gets the ball's pose and velocity and steps once
(1/240 s) if something moves it or it is still settling (see backends/pybullet/cloth.py for
why a cloth at rest, or held by a finger that holds still, is frozen). Each capture rebuilds
the cloth's visual proxy from the soft body's nodes (smooth normals, so wrinkles show as
shading in the TinyRenderer).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from backends.panda import robot_model
from backends.sim.impedance_arm import ImpedanceArm
from backends.sim.workcell import SimulatedOperatorSteps, SimulatedTruth, SimulatedWorkcell
from flatten.operators import (
    CrumpleMotion,
    CrumpleStyle,
    PalmGesture,
    PickLiftDrop,
    grasped_vertices,
    pick_lift_drop_path,
)

from .cloth import BulletCloth
from .config import PyBulletConfig

if TYPE_CHECKING:
    from .scene import BulletCamera


class PyBulletWorkcell(SimulatedWorkcell):
    camera: BulletCamera  # set in __init__ (the engine is imported there, not with this module)

    def __init__(self, config: PyBulletConfig, style: CrumpleStyle) -> None:
        from .arm import BulletArm
        from .scene import BulletCamera, BulletScene

        self.config = config
        self.style = style
        self.scene = scene = BulletScene(config.scene)
        try:
            arm = BulletArm(scene, config.arm, config.press)
            arm.reset()
            sc = scene.config
            self.cloth = BulletCloth(config.cloth, center_xy=config.cloth_center_xy, table_z=scene.table_top_z,
                                     table_x=sc.table_x, table_y=sc.table_y, ball_radius=robot_model.BALL_RADIUS)
        except BaseException:
            scene.close()
            raise
        arm.add_step_hook(self._step_cloth, every=config.cloth_every)
        camera = BulletCamera(scene, before_capture=self._draw_cloth)
        # the body id of the cloth's visual proxy, once drawn (the segmentation buffer's label)
        self.cloth_body: int | None = None
        self._calibrating = False
        self._operator_steps = BulletOperatorSteps(self.cloth, arm, style, config.crumple, self.health,
                                                   scene.table_top_z)
        self._truth = BulletTruth(self.cloth, camera, lambda: self.cloth_body)
        super().__init__(camera=camera, arm=arm, tool_T_cam=robot_model.tool_T_cam(),
                         table_z=scene.table_top_z, name="pybullet")

    # --- coupling --------------------------------------------------------------------
    def _step_cloth(self, t: float, ball: np.ndarray, ball_velocity: np.ndarray) -> None:
        if not self._calibrating:
            self.cloth.step(ball, ball_velocity)

    def _draw_cloth(self) -> None:
        if self._calibrating:
            return
        x = self.cloth.positions()
        if not np.isfinite(x).all():  # a broken cloth: draw what is left (health() reports it)
            x = np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0)
        x[:, 2] += self.config.visual_lift_m
        self.cloth_body = self.scene.set_cloth_mesh(x, self.cloth.faces(), self.config.cloth_rgb)

    def show_chessboard(self, board) -> np.ndarray:
        """Takes the cloth out of view and lays the board flat, face up, under the observe
        pose (board x along base x, z down). The cloth is neither drawn nor stepped while
        calibrating."""
        from flatten.geometry import pose, rot_x

        self._calibrating = True
        self.scene.remove_cloth_mesh()
        self.cloth_body = None
        centre = np.array([*self.config.cloth_center_xy, self.table_z + 0.001])
        base_T_board = pose(rot_x(np.pi), centre - rot_x(np.pi) @ board.center())
        self.scene.add_chessboard(board, base_T_board)
        return base_T_board

    def cloth_fault(self) -> str | None:
        return None if self._calibrating else self.cloth.health()

    def close(self) -> None:
        self.cloth.close()
        self.scene.close()


class BulletOperatorSteps(SimulatedOperatorSteps):
    """The simulated operator's hands on Bullet's cloth, which lies on the table at `table_z`."""

    cloth: BulletCloth

    def __init__(self, cloth: BulletCloth, arm: ImpedanceArm, style: CrumpleStyle, motion: CrumpleMotion,
                 health: Callable[[], str | None], table_z: float) -> None:
        super().__init__(cloth, arm, style, motion, health)
        self.table_z = table_z

    def pick_lift_drop(self, move: PickLiftDrop) -> None:
        """Grab the patch at `move.grasp`, lift, carry, lower, release, settle (cloth only;
        the arm waits at the observe pose, as the operator's hands do the work). The held
        nodes move as one anchor at their mean."""
        m, cloth = self.motion, self.cloth
        x = cloth.positions()
        ids = grasped_vertices(x, cloth.grid_shape[0], move, m.grasp_radius_m)
        start = x[ids].mean(axis=0)
        drop_z = self.table_z + m.drop_height_m + (start[2] - x[ids, 2].min())
        position = start
        cloth.grab(ids, position)
        for position, velocity, leg_done in pick_lift_drop_path(start, move, drop_z, m, cloth.params.dt):
            cloth.grab(ids, position, velocity)
            cloth.step(force=True)
            if leg_done and cloth.health():
                cloth.release()
                return
        cloth.grab(ids, position, np.zeros(3))
        cloth.release()
        cloth.settle(self.style.settle_s)

    def slide_palms(self, gesture: PalmGesture) -> None:
        """Each palm's patch is held on the table as it lay and slid (and turned) along the
        gesture; the rest of the cloth follows by its own physics; release, settle (cloth only;
        the arm waits at the observe pose). See BulletCloth.slide_palms."""
        self.cloth.slide_palms(gesture, self.motion, self.style.settle_s)

    def let_lie(self, seconds: float) -> None:
        self.cloth.settle(seconds)  # (Bullet's cloth stops stepping once at rest)


class BulletTruth(SimulatedTruth):
    """Bullet's cloth mesh and, after a capture, the exact cloth mask of that image from the
    `camera`'s segmentation buffer, where the proxy labelled `cloth_body()` was drawn."""

    cloth: BulletCloth

    def __init__(self, cloth: BulletCloth, camera: BulletCamera, cloth_body: Callable[[], int | None]) -> None:
        super().__init__(cloth)
        self.camera = camera
        self.cloth_body = cloth_body

    def ground_truth(self) -> dict[str, Any]:
        """The cloth mesh (base frame) and, after a capture, the exact cloth mask of that
        image from the segmentation buffer."""
        seg = self.camera.last_segmentation
        body = self.cloth_body()
        return {"vertices": self.cloth.positions(), "faces": self.cloth.faces().copy(),
                "rest_vertices": self.cloth.rest_positions(),
                "segmentation_id": body,
                "mask": None if seg is None or body is None else seg == body}
