"""Everything the PyBullet workcell can be told, checked without starting Bullet:
`PyBulletConfig` (conf/backend/pybullet.yaml) with its scene (`SceneConfig`), the arm and the
press (backends/sim/arm_config.py's ArmConfig and PressDragConfig) and Bullet's cloth settings
(cloth_params.py BulletClothParams, derived from the physical cloth=...)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from backends.sim.arm_config import ArmConfig, PressDragConfig
from backends.sim.config_parsing import config_section, simulated_config_from
from backends.sim_scene import SimSceneConfig
from flatten.cloth import ClothSpec
from flatten.errors import UsageError
from flatten.operators import CrumpleMotion

from .cloth_params import PHYSICAL_FIELDS, BulletClothParams

# The press on Bullet where backend.press does not say otherwise: the touch-down creeps at 4 mm/s,
# not the shared 1 mm/s, the touch-down PyBullet's trials were measured with (the cloth is frozen
# while the finger only moves down, so the creep costs arm steps only).
PRESS_DEFAULTS: dict[str, Any] = {"touch_speed": 0.004}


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
    scene: SceneConfig = field(default_factory=SceneConfig)  # backend.scene
    arm: ArmConfig = field(default_factory=ArmConfig)  # backend.arm
    press: PressDragConfig = field(default_factory=lambda: PressDragConfig(**PRESS_DEFAULTS))  # backend.press

    @classmethod
    def from_dict(cls, values: dict[str, Any], cloth: ClothSpec | None = None) -> PyBulletConfig:
        values = dict(values)
        sections = {key: values.pop(key, None) for key in ("scene", "arm", "press")}
        config = simulated_config_from(cls, values, cloth, BulletClothParams, PHYSICAL_FIELDS)
        if isinstance(config.cloth_every, bool) or not isinstance(config.cloth_every, int) or config.cloth_every < 1:
            raise UsageError(f"backend.cloth_every must be an integer >= 1, got {config.cloth_every!r}")
        if not 0 <= config.visual_lift_m < 0.01:
            raise UsageError(f"backend.visual_lift_m must be in [0, 0.01), got {config.visual_lift_m!r}")
        if config.crumple.dt is not None:
            raise UsageError("backend.crumple.dt is not used on pybullet: the cloth steps at backend.solver.dt")
        config = replace(config, scene=config_section(SceneConfig, "scene", sections["scene"]),
                         arm=config_section(ArmConfig, "arm", sections["arm"]),
                         press=config_section(PressDragConfig, "press", sections["press"], PRESS_DEFAULTS))
        scene_dt = float(config.scene.timestep)
        if not math.isclose(scene_dt * config.cloth_every, config.cloth.dt, rel_tol=1e-6):
            raise UsageError(f"backend.solver.dt ({config.cloth.dt:.6g} s) must equal backend.scene.timestep x "
                             f"backend.cloth_every ({scene_dt:.6g} x {config.cloth_every})")
        return config
