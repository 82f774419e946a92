"""Everything the PyBullet workcell can be told, checked without starting Bullet:
`PyBulletConfig` (conf/backend/pybullet.yaml) with its scene (`SceneConfig`), the arm and the
press (backends/sim/arm.py's ArmConfig and PressDragConfig) and Bullet's cloth settings
(cloth_params.py BulletClothParams, derived from the physical cloth=...)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from backends.sim.arm import ArmConfig, PressDragConfig, check_override_keys, simulated_config_from
from backends.sim_scene import SimSceneConfig
from flatten.cloth import ClothSpec
from flatten.errors import UsageError
from flatten.operators import CrumpleMotion

from .cloth_params import PHYSICAL_FIELDS, BulletClothParams


@dataclass
class SceneConfig(SimSceneConfig):
    """The table, floor, camera and robot of both engines (SimSceneConfig), Bullet's step and
    TinyRenderer's light."""

    timestep: float = 1.0 / 480.0  # arm physics step (the cloth steps at 1/240 s, every 2nd)
    # TinyRenderer light: direction the light travels (like SAPIEN's key light) and shading
    light_direction: tuple[float, float, float] = (0.45, 0.55, -0.62)
    light_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.45
    diffuse: float = 0.55
    specular: float = 0.05


@dataclass(frozen=True)
class PyBulletConfig:
    cloth_center_xy: tuple[float, float] = (0.5, 0.0)
    cloth_rgb: tuple[float, float, float] = (0.1, 0.25, 0.85)
    cloth_every: int = 2  # arm physics steps (1/480 s) per cloth step
    visual_lift_m: float = 0.001  # the visual proxy is drawn this far above the nodes
    cloth: BulletClothParams = field(default_factory=BulletClothParams)  # from cloth=... and backend.solver
    crumple: CrumpleMotion = field(default_factory=CrumpleMotion)  # steps at cloth.dt
    scene: dict[str, Any] = field(default_factory=dict)  # SceneConfig overrides
    arm: dict[str, Any] = field(default_factory=dict)  # ArmConfig overrides
    press: dict[str, Any] = field(default_factory=dict)  # PressDragConfig overrides

    @classmethod
    def from_dict(cls, values: dict[str, Any], cloth: ClothSpec | None = None) -> PyBulletConfig:
        config = simulated_config_from(cls, values, cloth, BulletClothParams, PHYSICAL_FIELDS)
        if isinstance(config.cloth_every, bool) or not isinstance(config.cloth_every, int) or config.cloth_every < 1:
            raise UsageError(f"backend.cloth_every must be an integer >= 1, got {config.cloth_every!r}")
        if not 0 <= config.visual_lift_m < 0.01:
            raise UsageError(f"backend.visual_lift_m must be in [0, 0.01), got {config.visual_lift_m!r}")
        if config.crumple.dt is not None:
            raise UsageError("backend.crumple.dt is not used on pybullet: the cloth steps at backend.solver.dt")
        check_override_keys(config, {"scene": SceneConfig, "arm": ArmConfig, "press": PressDragConfig})
        scene_dt = float(config.scene.get("timestep", SceneConfig.timestep))
        if not math.isclose(scene_dt * config.cloth_every, config.cloth.dt, rel_tol=1e-6):
            raise UsageError(f"backend.solver.dt ({config.cloth.dt:.6g} s) must equal backend.scene.timestep x "
                             f"backend.cloth_every ({scene_dt:.6g} x {config.cloth_every})")
        return config
