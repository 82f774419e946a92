"""The PyBullet workcell: the Panda + finger and the camera in one Bullet world, the cloth
(Bullet's mass-spring soft body) in a second, deformable one, coupled by the pinch rule.

Both worlds are DIRECT-mode `BulletClient`s owned by the workcell (no module-level
pybullet state). The arm steps at 1/480 s under the shared impedance controller; every
`cloth_every` arm steps the cloth world gets the ball's pose and velocity and steps once
(1/240 s) if the cloth is held or settling (see backends/pybullet/cloth.py for why a cloth
at rest is frozen). Each capture rebuilds the cloth's visual proxy from the soft body's
nodes (smooth normals, so wrinkles show as shading in the TinyRenderer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from flatten import robot_model
from flatten.cli import UsageError, dataclass_from
from flatten.hal import Frame, Workcell
from flatten.operators import CrumpleStyle, PickLiftDrop, plan_crumple

from .cloth import BulletCloth, BulletClothParams


@dataclass(frozen=True)
class CrumpleMotion:
    """How the simulated operator moves a grasped patch of cloth (step 3); the cloth's
    own time step is used."""

    grasp_radius_m: float = 0.012  # nodes within this radius of the grasp point are held
    lift_s: float = 0.5
    carry_s: float = 0.6
    lower_s: float = 0.4
    drop_height_m: float = 0.02  # released this high above the table

    def __post_init__(self) -> None:
        for f in fields(self):
            if not getattr(self, f.name) > 0:
                raise ValueError(f"backend.crumple.{f.name} must be positive, got {getattr(self, f.name)}")


@dataclass(frozen=True)
class PyBulletConfig:
    cloth_center_xy: tuple[float, float] = (0.5, 0.0)
    cloth_rgb: tuple[float, float, float] = (0.1, 0.25, 0.85)
    cloth_every: int = 2  # arm physics steps (1/480 s) per cloth step
    visual_lift_m: float = 0.001  # the visual proxy is drawn this far above the nodes
    cloth: BulletClothParams = field(default_factory=BulletClothParams)
    crumple: CrumpleMotion = field(default_factory=CrumpleMotion)
    scene: dict[str, Any] = field(default_factory=dict)  # SceneConfig overrides
    arm: dict[str, Any] = field(default_factory=dict)  # ArmConfig overrides
    press: dict[str, Any] = field(default_factory=dict)  # PressDragConfig overrides

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> PyBulletConfig:
        values = dict(values)
        nested = {
            "cloth": dataclass_from(BulletClothParams, values.pop("cloth", {}) or {}, "backend.cloth"),
            "crumple": dataclass_from(CrumpleMotion, values.pop("crumple", {}) or {}, "backend.crumple"),
        }
        config = dataclass_from(cls, values, "backend")
        config = replace(config, **nested)
        if isinstance(config.cloth_every, bool) or not isinstance(config.cloth_every, int) or config.cloth_every < 1:
            raise UsageError(f"backend.cloth_every must be an integer >= 1, got {config.cloth_every!r}")
        if not 0 <= config.visual_lift_m < 0.01:
            raise UsageError(f"backend.visual_lift_m must be in [0, 0.01), got {config.visual_lift_m!r}")
        from .arm import ArmConfig, PressDragConfig
        from .scene import SceneConfig

        for key, target in (("scene", SceneConfig), ("arm", ArmConfig), ("press", PressDragConfig)):
            allowed = {f.name for f in fields(target)}
            unknown = sorted(set(getattr(config, key)) - allowed)
            if unknown:
                raise UsageError(f"unknown key backend.{key}.{unknown[0]}; it takes: {', '.join(sorted(allowed))}")
        scene_dt = float(config.scene.get("timestep", SceneConfig.timestep))
        if not math.isclose(scene_dt * config.cloth_every, config.cloth.dt, rel_tol=1e-6):
            raise UsageError(f"backend.cloth.dt ({config.cloth.dt:.6g} s) must equal backend.scene.timestep x "
                             f"backend.cloth_every ({scene_dt:.6g} x {config.cloth_every})")
        return config


def _tuples(d: dict[str, Any]) -> dict[str, Any]:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


class PyBulletWorkcell(Workcell):
    def __init__(self, config: PyBulletConfig, operator: CrumpleStyle) -> None:
        from .arm import ArmConfig, BulletArm, PressDragConfig
        from .scene import BulletCamera, BulletScene, SceneConfig

        self.config = config
        self.operator = operator
        self.scene = scene = BulletScene(SceneConfig(**_tuples(config.scene)))
        try:
            arm = BulletArm(scene, ArmConfig(**_tuples(config.arm)), PressDragConfig(**config.press))
            arm.reset()
            sc = scene.config
            self.cloth = BulletCloth(config.cloth, center_xy=config.cloth_center_xy, table_z=scene.table_top_z,
                                     table_x=sc.table_x, table_y=sc.table_y, ball_radius=robot_model.BALL_RADIUS)
        except BaseException:
            scene.close()
            raise
        arm.add_step_hook(self._step_cloth, every=config.cloth_every)
        camera = BulletCamera(scene, before_capture=self._draw_cloth)
        self._cloth_body: int | None = None
        super().__init__(camera=camera, arm=arm, tool_T_cam=robot_model.tool_T_cam(),
                         table_z=scene.table_top_z, name="pybullet")

    # --- coupling --------------------------------------------------------------------
    def _step_cloth(self, t: float, ball: np.ndarray, ball_velocity: np.ndarray) -> None:
        self.cloth.step(ball, ball_velocity)

    def _draw_cloth(self) -> None:
        x = self.cloth.positions()
        if not np.isfinite(x).all():  # a broken cloth: draw what is left (health() reports it)
            x = np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0)
        x[:, 2] += self.config.visual_lift_m
        self._cloth_body = self.scene.set_cloth_mesh(x, self.cloth.faces(), self.config.cloth_rgb)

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
        dt = cloth.params.dt
        x = cloth.positions()
        n = cloth.grid_shape[0]
        s, t = move.grasp
        target = int(round(t * (n - 1))) * n + int(round(s * (n - 1)))
        near = np.linalg.norm(x[:, :2] - x[target, :2], axis=1) <= m.grasp_radius_m
        ids = np.flatnonzero(near) if near.any() else np.array([target])
        start = x[ids].mean(axis=0)
        lift = np.array([0.0, 0.0, move.lift_m])
        carry = np.array([move.carry_xy[0], move.carry_xy[1], 0.0])
        lowered = start + carry
        lowered[2] = self.table_z + m.drop_height_m + (start[2] - x[ids, 2].min())
        path = [(start + lift, m.lift_s), (start + lift + carry, m.carry_s), (lowered, m.lower_s)]
        position = start
        cloth.grab(ids, position)
        for goal, duration in path:
            steps = max(1, math.ceil(duration / dt))
            prev = position
            for k in range(1, steps + 1):
                a = k / steps
                s_smooth = a * a * (3 - 2 * a)  # smoothstep: no jerk at the ends of a leg
                here = position + s_smooth * (goal - position)
                cloth.grab(ids, here, (here - prev) / dt)
                prev = here
                cloth.step(force=True)
            position = goal
            if cloth.health():
                cloth.release()
                return
        cloth.grab(ids, position, np.zeros(3))
        cloth.release()
        cloth.settle(self.operator.settle_s)

    def observe(self) -> Frame:
        self.arm.home()
        return self.camera.capture()

    def health(self) -> str | None:
        return self.cloth.health()

    def ground_truth(self) -> dict[str, Any]:
        """The cloth mesh (base frame) and, after a capture, the exact cloth mask of that
        image from the segmentation buffer."""
        seg = self.camera.last_segmentation
        return {"vertices": self.cloth.positions(), "faces": self.cloth.faces().copy(),
                "segmentation_id": self._cloth_body,
                "mask": None if seg is None or self._cloth_body is None else seg == self._cloth_body}

    def close(self) -> None:
        self.cloth.close()
        self.scene.close()


def make_pybullet_workcell(values: dict[str, Any], operator: CrumpleStyle) -> PyBulletWorkcell:
    return PyBulletWorkcell(PyBulletConfig.from_dict(values), operator)
