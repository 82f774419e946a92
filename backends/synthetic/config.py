"""What the synthetic workcell can be told (conf/backend/synthetic.yaml), checked on its own."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from flatten.checked_dataclass import dataclass_from
from flatten.cloth import ClothSpec
from flatten.errors import UsageError


@dataclass(frozen=True)
class SyntheticConfig:
    size: int = 240  # image width and height (px)
    seed: int = 0  # the camera's noise
    gain: float = 0.45  # the share of the missing coverage a press-and-drag gives back
    wrinkled_scale: float = 0.8  # the quadrilateral's size after wrinkling, of the flat one's (drawn +-5 %)
    mesh: bool = True  # offer a ground truth (a grid mesh): the privileged methods need it
    mesh_n: int = 6  # the mesh's vertices a side

    def __post_init__(self) -> None:
        if not isinstance(self.size, int) or self.size < 32:
            raise ValueError(f"SyntheticConfig.size must be an integer >= 32, got {self.size!r}")
        if not 0.0 < self.gain:
            raise ValueError(f"SyntheticConfig.gain must be positive, got {self.gain!r}")
        if not 0.1 <= self.wrinkled_scale <= 1.0:
            raise ValueError(f"SyntheticConfig.wrinkled_scale must be in [0.1, 1], got {self.wrinkled_scale!r}")
        if not isinstance(self.mesh_n, int) or self.mesh_n < 2:
            raise ValueError(f"SyntheticConfig.mesh_n must be an integer >= 2, got {self.mesh_n!r}")

    @classmethod
    def from_dict(cls, values: dict[str, Any], cloth: ClothSpec | None = None) -> SyntheticConfig:
        """(`cloth` is not used: the synthetic cloth is a drawn quadrilateral, not a physical towel.)"""
        try:
            return dataclass_from(cls, values, "backend")
        except UsageError as err:
            raise UsageError(str(err).replace("SyntheticConfig.", "backend.")) from None
