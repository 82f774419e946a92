"""Everything the SAPIEN workcell can be told, checked without starting SAPIEN or Warp:
`SapienConfig` (conf/backend/sapien.yaml) with its scene (`SceneConfig`), the arm and the press
(flatten/sim_arm.py's ArmConfig and PressDragConfig) and the Warp cloth's own settings
(backends/warp_cloth/params.py ClothParams, derived from the physical cloth=...)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from backends.warp_cloth.params import PHYSICAL_FIELDS, ClothParams
from flatten import robot_model
from flatten.cli import UsageError
from flatten.cloth import ClothSpec
from flatten.operators import CrumpleMotion
from flatten.sim_arm import ArmConfig, PressDragConfig, check_override_keys, simulated_config_from


@dataclass
class SceneConfig:
    timestep: float = 1.0 / 500.0
    # table: a box whose top face is at table_top_z, spanning table_x x table_y
    table_top_z: float = 0.0
    table_x: tuple[float, float] = (0.15, 0.95)
    table_y: tuple[float, float] = (-0.5, 0.5)
    table_rgb: tuple[float, float, float] = (0.74, 0.73, 0.70)  # pale, unsaturated grey
    table_friction: float = 0.3  # ball on table (the cloth's friction lives in the cloth sim)
    floor_z: float = -0.75
    floor_rgb: tuple[float, float, float] = (0.30, 0.29, 0.28)
    # lights: ambient + a key light from an angle (shadows show wrinkles) + a weak fill
    ambient: tuple[float, float, float] = (0.18, 0.18, 0.18)
    # from the far side of the table (+x) so the arm's shadow falls behind the camera's view
    key_direction: tuple[float, float, float] = (-0.45, 0.55, -0.62)
    key_rgb: tuple[float, float, float] = (2.6, 2.6, 2.5)
    fill_direction: tuple[float, float, float] = (-0.4, -0.2, -0.9)
    fill_rgb: tuple[float, float, float] = (0.35, 0.35, 0.4)
    shadows: bool = True
    shadow_map_size: int = 2048
    # eye-in-hand camera (mounted on the URDF link `camera_optical`)
    width: int = 720
    height: int = 720
    fovy_deg: float = 60.0
    near: float = 0.02
    far: float = 4.0
    robot_urdf: str | None = None  # default: robot_model.panda_finger_urdf()
    q_init: np.ndarray = field(default_factory=lambda: robot_model.Q_READY.copy())


@dataclass(frozen=True)
class SapienConfig:
    device: str = "cpu"  # Warp device of the cloth: cpu, cuda, auto
    cloth_center_xy: tuple[float, float] = (0.5, 0.0)
    cloth_rgb: tuple[float, float, float] = (0.1, 0.25, 0.85)
    cloth_every: int = 10  # physics steps (1/500 s) per cloth step
    cloth: ClothParams = field(default_factory=ClothParams)  # from cloth=... and backend.solver
    crumple: CrumpleMotion = field(default_factory=CrumpleMotion)
    scene: dict[str, Any] = field(default_factory=dict)  # SceneConfig overrides
    arm: dict[str, Any] = field(default_factory=dict)  # ArmConfig overrides
    press: dict[str, Any] = field(default_factory=dict)  # PressDragConfig overrides

    @classmethod
    def from_dict(cls, values: dict[str, Any], cloth: ClothSpec | None = None) -> SapienConfig:
        config = simulated_config_from(cls, values, cloth, ClothParams, PHYSICAL_FIELDS)
        if config.device not in ("cpu", "cuda", "auto") and not config.device.startswith("cuda:"):
            raise UsageError(f"backend.device must be cpu, cuda or auto, got {config.device!r}")
        if config.cloth_every < 1:
            raise UsageError(f"backend.cloth_every must be >= 1, got {config.cloth_every}")
        check_override_keys(config, {"scene": SceneConfig, "arm": ArmConfig, "press": PressDragConfig})
        return config
