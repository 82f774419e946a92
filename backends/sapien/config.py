"""Everything the SAPIEN workcell can be told, checked without starting SAPIEN or Warp:
`SapienConfig` (conf/backend/sapien.yaml) with its scene (`SceneConfig`), the arm and the press
(backends/sim/arm_config.py's ArmConfig and PressDragConfig) and the Warp cloth's own settings
(backends/warp_cloth/params.py ClothParams, derived from the physical cloth=...)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from backends.sim.arm_config import ArmConfig, PressDragConfig
from backends.sim.config_parsing import config_section, simulated_config_from
from backends.sim_scene import SimSceneConfig
from backends.warp_cloth.params import PHYSICAL_FIELDS, ClothParams
from flatten.cloth import ClothSpec
from flatten.errors import UsageError
from flatten.operators import CrumpleMotion


@dataclass
class SceneConfig(SimSceneConfig):
    """The table, floor, camera and robot of both engines (SimSceneConfig), PhysX's step
    and SAPIEN's lights."""

    timestep: float = 1.0 / 500.0
    # lights: ambient + a key light from an angle (shadows show wrinkles) + a weak fill
    ambient: tuple[float, float, float] = (0.18, 0.18, 0.18)
    # from the far side of the table (+x) so the arm's shadow falls behind the camera's view
    key_direction: tuple[float, float, float] = (-0.45, 0.55, -0.62)
    key_rgb: tuple[float, float, float] = (2.6, 2.6, 2.5)
    fill_direction: tuple[float, float, float] = (-0.4, -0.2, -0.9)
    fill_rgb: tuple[float, float, float] = (0.35, 0.35, 0.4)
    shadow_map_size: int = 2048


@dataclass(frozen=True)
class SapienConfig:
    device: str = "cpu"  # Warp device of the cloth: cpu, cuda, auto
    cloth_center_xy: tuple[float, float] = (0.5, 0.0)
    cloth_rgb: tuple[float, float, float] = (0.1, 0.25, 0.85)
    cloth_every: int = 10  # physics steps (1/500 s) per cloth step
    cloth: ClothParams = field(default_factory=ClothParams)  # from cloth=... and backend.solver
    crumple: CrumpleMotion = field(default_factory=CrumpleMotion)
    scene: SceneConfig = field(default_factory=SceneConfig)  # backend.scene
    arm: ArmConfig = field(default_factory=ArmConfig)  # backend.arm
    press: PressDragConfig = field(default_factory=PressDragConfig)  # backend.press

    @classmethod
    def from_dict(cls, values: dict[str, Any], cloth: ClothSpec | None = None) -> SapienConfig:
        values = dict(values)
        sections = {key: values.pop(key, None) for key in ("scene", "arm", "press")}
        config = simulated_config_from(cls, values, cloth, ClothParams, PHYSICAL_FIELDS)
        if config.device not in ("cpu", "cuda", "auto") and not config.device.startswith("cuda:"):
            raise UsageError(f"backend.device must be cpu, cuda or auto, got {config.device!r}")
        if config.cloth_every < 1:
            raise UsageError(f"backend.cloth_every must be >= 1, got {config.cloth_every}")
        return replace(config, scene=config_section(SceneConfig, "scene", sections["scene"]),
                       arm=config_section(ArmConfig, "arm", sections["arm"]),
                       press=config_section(PressDragConfig, "press", sections["press"]))
