"""The SAPIEN workcell: rigid scene and arm in SAPIEN (PhysX), the cloth on Warp, coupled.

The arm's physics steps call the cloth every `cloth_every` steps with the fingertip
ball's pose and velocity (the cloth never pushes the arm: PhysX only sees the table, the
cloth is thinner than the ball's pressing tolerance). Each capture pushes the cloth's
vertices into a render mesh first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from flatten import robot_model
from flatten.cli import UsageError, dataclass_from
from flatten.hal import BackendError, Workcell
from flatten.operators import CrumpleStyle, PickLiftDrop, plan_crumple

from .cloth import ClothParams, Finger, WarpCloth


@dataclass(frozen=True)
class CrumpleMotion:
    """How the simulated operator moves a grasped patch of cloth (step 3)."""

    grasp_radius_m: float = 0.012  # vertices within this radius of the grasp point are held
    lift_s: float = 0.5
    carry_s: float = 0.6
    lower_s: float = 0.4
    drop_height_m: float = 0.02  # released this high above the table
    dt: float = 1.0 / 60.0

    def __post_init__(self) -> None:
        for f in fields(self):
            if not getattr(self, f.name) > 0:
                raise ValueError(f"backend.crumple.{f.name} must be positive, got {getattr(self, f.name)}")


@dataclass(frozen=True)
class SapienConfig:
    device: str = "cpu"  # Warp device of the cloth: cpu, cuda, auto
    cloth_center_xy: tuple[float, float] = (0.5, 0.0)
    cloth_rgb: tuple[float, float, float] = (0.1, 0.25, 0.85)
    cloth_every: int = 10  # physics steps (1/500 s) per cloth step
    cloth: ClothParams = field(default_factory=ClothParams)
    crumple: CrumpleMotion = field(default_factory=CrumpleMotion)
    scene: dict[str, Any] = field(default_factory=dict)  # SceneConfig overrides
    arm: dict[str, Any] = field(default_factory=dict)  # ArmConfig overrides
    press: dict[str, Any] = field(default_factory=dict)  # PressDragConfig overrides

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "SapienConfig":
        values = dict(values)
        nested = {
            "cloth": dataclass_from(ClothParams, values.pop("cloth", {}) or {}, "backend.cloth"),
            "crumple": dataclass_from(CrumpleMotion, values.pop("crumple", {}) or {}, "backend.crumple"),
        }
        config = dataclass_from(cls, values, "backend")
        config = replace(config, **nested)
        if config.device not in ("cpu", "cuda", "auto") and not config.device.startswith("cuda:"):
            raise UsageError(f"backend.device must be cpu, cuda or auto, got {config.device!r}")
        if config.cloth_every < 1:
            raise UsageError(f"backend.cloth_every must be >= 1, got {config.cloth_every}")
        # Only check the keys here: these dataclasses live with the simulator imports.
        from .arm import ArmConfig, PressDragConfig
        from .scene import SceneConfig

        for key, target in (("scene", SceneConfig), ("arm", ArmConfig), ("press", PressDragConfig)):
            allowed = {f.name for f in fields(target)}
            unknown = sorted(set(getattr(config, key)) - allowed)
            if unknown:
                raise UsageError(f"unknown key backend.{key}.{unknown[0]}; it takes: {', '.join(sorted(allowed))}")
        return config


def _check_vulkan(err: Exception) -> BackendError:
    return BackendError(
        f"SAPIEN cannot render ({str(err).strip().splitlines()[0]}): install Mesa's Vulkan driver "
        "'mesa-vulkan-drivers' >= 24.3 and 'libvulkan1' (make setup does, from bookworm-backports on Debian 12)"
    )


class SapienWorkcell(Workcell):
    def __init__(self, config: SapienConfig, operator: CrumpleStyle) -> None:
        import warp as wp

        from .arm import ArmConfig, PressDragConfig, SapienArm
        from .scene import SapienCamera, SapienWorkcellScene, SceneConfig

        wp.config.log_level = wp.LOG_WARNING  # no banner or module-load lines on the terminal
        self.config = config
        self.operator = operator
        try:
            scene = SapienWorkcellScene(SceneConfig(**config.scene))
        except RuntimeError as err:
            if "render" in str(err).lower() or "vulkan" in str(err).lower():
                raise _check_vulkan(err) from None
            raise
        self.scene = scene
        arm = SapienArm(scene, ArmConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in config.arm.items()}),
                        PressDragConfig(**config.press))
        arm.reset()
        self.cloth = WarpCloth(config.cloth, center_xy=config.cloth_center_xy, table_z=scene.table_top_z,
                               device=config.device)
        self.visual = scene.add_cloth_visual(config.cloth_rgb)
        self._cloth_dt = config.cloth_every * scene.timestep
        self._calibrating = False
        arm.add_step_hook(self._step_cloth, every=config.cloth_every)
        camera = SapienCamera(scene, before_capture=self._draw_cloth)
        super().__init__(camera=camera, arm=arm, tool_T_cam=robot_model.tool_T_cam(),
                         table_z=scene.table_top_z, name="sapien")

    # --- coupling --------------------------------------------------------------------
    def _step_cloth(self, t: float, ball: np.ndarray, ball_velocity: np.ndarray) -> None:
        # The hook sees the ball at the end of the last physics step; stepping the cloth
        # with that velocity over the next interval keeps the two in lockstep.
        if self._calibrating:
            return
        self.cloth.step(self._cloth_dt, Finger(center=ball, radius=robot_model.BALL_RADIUS, velocity=ball_velocity))

    def _draw_cloth(self) -> None:
        if not self._calibrating:
            self.visual.update(self.cloth.positions(), self.cloth.faces())

    # --- protocol steps --------------------------------------------------------------
    def make_flat(self) -> None:
        self.cloth.reset_flat()
        self.arm.reset()

    def make_wrinkles(self, rng: np.random.Generator) -> None:
        for move in plan_crumple(self.operator, rng):
            self.pick_lift_drop(move)
            if self.health():
                return

    def pick_lift_drop(self, move: PickLiftDrop) -> None:
        """Grab the patch at `move.grasp`, lift, carry, lower, release, settle (cloth only;
        the arm waits at the observe pose, as the operator's hands do the work)."""
        m, cloth = self.config.crumple, self.cloth
        x = cloth.positions()
        n = cloth.grid_shape[0]
        s, t = move.grasp
        target_vertex = int(round(t * (n - 1))) * n + int(round(s * (n - 1)))
        near = np.linalg.norm(x[:, :2] - x[target_vertex, :2], axis=1) <= m.grasp_radius_m
        ids = np.flatnonzero(near) if near.any() else np.array([target_vertex])
        start = x[ids].copy()
        lift = np.array([0.0, 0.0, move.lift_m])
        carry = np.array([move.carry_xy[0], move.carry_xy[1], 0.0])
        drop_z = self.table_z + m.drop_height_m + self.config.cloth.thickness
        lowered = start + carry
        lowered[:, 2] = drop_z
        path = [(start + lift, m.lift_s), (start + lift + carry, m.carry_s), (lowered, m.lower_s)]
        position = start
        for goal, duration in path:
            steps = max(1, math.ceil(duration / m.dt))
            for k in range(1, steps + 1):
                a = k / steps
                s_smooth = a * a * (3 - 2 * a)  # smoothstep: no jerk at the ends of a leg
                cloth.grab(ids, position + s_smooth * (goal - position))
                cloth.step(m.dt)
            position = goal
            if cloth.health():
                cloth.release()
                return
        cloth.release()
        for _ in range(max(1, math.ceil(self.operator.settle_s / m.dt))):
            cloth.step(m.dt)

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

    def true_tool_T_cam(self) -> np.ndarray:
        return robot_model.tool_T_cam()

    def health(self) -> str | None:
        return None if self._calibrating else self.cloth.health()

    def ground_truth(self) -> dict[str, Any]:
        return {"vertices": self.cloth.positions(), "faces": self.cloth.faces(),
                "segmentation_id": self.visual.entity_id}


def make_sapien_workcell(values: dict[str, Any], operator: CrumpleStyle) -> SapienWorkcell:
    return SapienWorkcell(SapienConfig.from_dict(values), operator)
