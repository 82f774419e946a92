"""The SAPIEN workcell: rigid scene and arm in SAPIEN (PhysX), the cloth on Warp, coupled.

The arm's physics steps call the cloth every `cloth_every` steps with the fingertip
ball's pose and velocity (the cloth never pushes the arm: PhysX only sees the table, the
cloth is thinner than the ball's pressing tolerance). Each capture pushes the cloth's
vertices into a render mesh first.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from backends.panda import robot_model
from backends.sim.impedance_arm import ImpedanceArm
from backends.sim.workcell import SimulatedOperatorSteps, SimulatedTruth, SimulatedWorkcell
from backends.warp_cloth.cloth import WarpCloth
from backends.warp_cloth.params import Finger
from flatten.hal import BackendError
from flatten.operators import (
    CrumpleMotion,
    CrumpleStyle,
    PalmGesture,
    PickLiftDrop,
    grasped_vertices,
    heel_path,
    laid_ridge,
    palm_path,
    pick_lift_drop_path,
    ruck_crests,
)

from .config import SapienConfig

if TYPE_CHECKING:
    from .scene import ClothVisual

CRUMPLE_DT = 1.0 / 60.0  # s per step of the moved patch unless backend.crumple.dt says otherwise
# The arm's hooks leave the cloth unstepped while it is at rest and the finger is away: every
# vertex slower than REST_SPEED (a towel on a table holds still by static friction) and the
# ball's bottom more than FINGER_CLEARANCE above the cloth's highest point.
REST_SPEED = 0.002  # m/s
FINGER_CLEARANCE = 0.01  # m


def _check_vulkan(err: Exception) -> BackendError:
    return BackendError(
        f"SAPIEN cannot render ({str(err).strip().splitlines()[0]}): install Mesa's Vulkan driver "
        "'mesa-vulkan-drivers' >= 24.3 and 'libvulkan1' (make setup does, from bookworm-backports on Debian 12)"
    )


class SapienWorkcell(SimulatedWorkcell):
    def __init__(self, config: SapienConfig, style: CrumpleStyle) -> None:
        import warp as wp

        from .arm import SapienArm
        from .scene import SapienCamera, SapienWorkcellScene

        wp.config.log_level = wp.LOG_WARNING  # no banner or module-load lines on the terminal
        self.config = config
        self.style = style
        try:
            scene = SapienWorkcellScene(config.scene)
        except RuntimeError as err:
            if "render" in str(err).lower() or "vulkan" in str(err).lower():
                raise _check_vulkan(err) from None
            raise
        self.scene = scene
        arm = SapienArm(scene, config.arm, config.press)
        arm.reset()
        self.cloth = WarpCloth(config.cloth, center_xy=config.cloth_center_xy, table_z=scene.table_top_z,
                               device=config.device)
        self.visual = scene.add_cloth_visual(config.cloth_rgb)
        self._cloth_dt = config.cloth_every * scene.timestep
        self._press_force = config.press.press_force  # the grip's normal force (Coulomb: mu x F)
        self._calibrating = False
        arm.add_step_hook(self._step_cloth, every=config.cloth_every)
        camera = SapienCamera(scene, before_capture=self._draw_cloth)
        # SAPIEN crashes on a picture read before its first render: the truth's mask waits for one
        self._operator_steps = SapienOperatorSteps(self.cloth, arm, style, config.crumple, self.health,
                                                   scene.table_top_z)
        self._truth = SapienTruth(self.cloth, self.visual, lambda: scene.segmentation() if camera.captures else None)
        super().__init__(camera=camera, arm=arm, tool_T_cam=robot_model.tool_T_cam(),
                         table_z=scene.table_top_z, name="sapien")

    # --- coupling --------------------------------------------------------------------
    def _step_cloth(self, t: float, ball: np.ndarray, ball_velocity: np.ndarray) -> None:
        # The hook sees the ball at the end of the last physics step; stepping the cloth
        # with that velocity over the next interval keeps the two in lockstep.
        if self._calibrating:
            return
        if self.cloth.resting(ball[2] - robot_model.BALL_RADIUS - FINGER_CLEARANCE, REST_SPEED):
            return
        self.cloth.step(self._cloth_dt, Finger(center=ball, radius=robot_model.BALL_RADIUS, velocity=ball_velocity,
                                               force=self._press_force))

    def _draw_cloth(self) -> None:
        if not self._calibrating:
            self.visual.update(self.cloth.positions(), self.cloth.faces())

    def show_chessboard(self, board) -> np.ndarray:
        """Takes the cloth off the table and lays the board flat, face up, under the observe
        pose (board x along base x, z down)."""
        from flatten.geometry import pose, rot_x

        self.visual.remove()  # the cloth is neither drawn nor stepped while calibrating
        centre = np.array([*self.config.cloth_center_xy, self.table_z + 0.001])
        base_T_board = pose(rot_x(np.pi), centre - rot_x(np.pi) @ board.center())
        self.scene.add_chessboard(board, base_T_board)
        self._calibrating = True
        return base_T_board

    def cloth_fault(self) -> str | None:
        return None if self._calibrating else self.cloth.health()


class SapienOperatorSteps(SimulatedOperatorSteps):
    """The simulated operator's hands on the Warp cloth, which lies on the table at `table_z`."""

    cloth: WarpCloth

    def __init__(self, cloth: WarpCloth, arm: ImpedanceArm, style: CrumpleStyle, motion: CrumpleMotion,
                 health: Callable[[], str | None], table_z: float) -> None:
        super().__init__(cloth, arm, style, motion, health)
        self.table_z = table_z

    def pick_lift_drop(self, move: PickLiftDrop) -> None:
        """Grab the patch at `move.grasp`, lift, carry, lower, release, settle (cloth only;
        the arm waits at the observe pose, as the operator's hands do the work). The held
        vertices move rigidly and are laid down flat."""
        m, cloth = self.motion, self.cloth
        dt = m.dt or CRUMPLE_DT
        x = cloth.positions()
        ids = grasped_vertices(x, cloth.grid_shape[0], move, m.grasp_radius_m)
        drop_z = self.table_z + m.drop_height_m + cloth.params.thickness
        for position, _, leg_done in pick_lift_drop_path(x[ids].copy(), move, drop_z, m, dt):
            cloth.grab(ids, position)
            cloth.step(dt)
            if leg_done and cloth.health():
                cloth.release()
                return
        cloth.release()
        for _ in range(max(1, math.ceil(self.style.settle_s / dt))):
            cloth.step(dt)

    def slide_palms(self, gesture: PalmGesture) -> None:
        slide_palms(self.cloth, gesture, self.motion, self.style.settle_s)

    def let_lie(self, seconds: float) -> None:
        dt = self.motion.dt or CRUMPLE_DT
        for _ in range(max(1, math.ceil(seconds / dt))):
            self.cloth.step(dt)


class SapienTruth(SimulatedTruth):
    """The Warp cloth's mesh, the segmentation id of its render mesh `visual` and, after a
    capture, the exact cloth mask of that image from the renderer's entity ids
    (`segmentation()`: the last capture's (H, W) ids, None before the first)."""

    cloth: WarpCloth

    def __init__(self, cloth: WarpCloth, visual: ClothVisual,
                 segmentation: Callable[[], np.ndarray | None] = lambda: None) -> None:
        super().__init__(cloth)
        self.visual = visual
        self.segmentation = segmentation

    def ground_truth(self) -> dict[str, Any]:
        seg, entity = self.segmentation(), self.visual.entity_id
        return {"vertices": self.cloth.positions(), "faces": self.cloth.faces(),
                "rest_vertices": self.cloth.rest_positions(), "segmentation_id": entity,
                "mask": None if seg is None or entity is None else seg == entity}


def slide_palms(cloth: WarpCloth, gesture: PalmGesture, motion: CrumpleMotion, settle_s: float) -> None:
    """Each palm's patch is held on the table (kinematic, at the height it lay) and moved
    along the gesture; the rest of the cloth follows by its own physics. A palm holds by
    Coulomb friction (cloth.friction_skin x backend.crumple.palm_force_n): once the cloth pulls
    its patch harder than that, the palm slides over the cloth and lets it go for the rest of
    the gesture. A tuck then lays the ruck over and presses it with the hand's heel (`tuck`)
    while both palms still hold. Then it settles."""
    dt = motion.dt or CRUMPLE_DT
    x = cloth.positions()
    groups = [grasped_vertices(x, cloth.grid_shape[0], palm, motion.palm_radius_m, cloth.params.spacing)
              for palm in gesture.palms]
    grip = cloth.params.skin_friction * motion.palm_force_n
    holding = [True] * len(groups)
    here = [x[g] for g in groups]
    for targets in palm_path([x[g] for g in groups], gesture.palms, motion, dt):
        held = [k for k in range(len(groups)) if holding[k]]
        cloth.grab(np.concatenate([groups[k] for k in held]), np.concatenate([targets[k] for k in held]))
        cloth.step(dt)
        here = targets
        for k in held:
            holding[k] = cloth.pull_on(groups[k]) <= grip
        if not any(holding):
            break
    if gesture.kind == "tuck" and all(holding):
        tuck(cloth, gesture, groups, here, x[:, :2].mean(axis=0), motion, dt)
    cloth.release()
    for _ in range(max(1, math.ceil(settle_s / dt))):
        cloth.step(dt)
        if cloth.health():
            return


def tuck(cloth: WarpCloth, gesture: PalmGesture, groups: list[np.ndarray], held: list[np.ndarray],
         cloth_centre: np.ndarray, motion: CrumpleMotion, dt: float) -> None:
    """While the palms hold their patches `groups` at `held`, the hand lays the pushed ruck's
    ridge over (`laid_ridge`: those vertices held and moved smoothly over `motion.topple_s`),
    then its heel (a kinematic ball pressing with the palm's force) presses the layers at the
    middle of each crest's fold (`heel_path`)."""
    p, y = cloth.params, cloth.positions()
    pushed_to, held_at = held[0][:, :2].mean(axis=0), held[1][:, :2].mean(axis=0)
    crests = ruck_crests(y, pushed_to, held_at, cloth_centre, p.size_m)
    if not crests:
        return
    push = np.asarray(gesture.palms[0].shift_xy)
    palms = np.concatenate(groups)
    ridge, laid = laid_ridge(y, pushed_to, held_at, push, cloth.table_z, p.thickness)
    free = ~np.isin(ridge, palms)  # (a vertex under a palm stays with it)
    ridge, laid = ridge[free], laid[free]
    steps = max(1, math.ceil(motion.topple_s / dt))
    for k in range(1, steps + 1):
        a = k / steps
        a = a * a * (3 - 2 * a)
        cloth.grab(np.concatenate([palms, ridge]), np.concatenate([*held, y[ridge] + a * (laid - y[ridge])]))
        cloth.step(dt)
    for centre, velocity in heel_path(crests, push, cloth.table_z, p.thickness, motion, dt):
        cloth.grab(palms, np.concatenate(held))
        cloth.step(dt, Finger(centre, motion.heel_radius_m, velocity, force=motion.palm_force_n))
