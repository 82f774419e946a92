"""The real workcell: a Franka arm through franky-control (FR3) or panda-python (Panda FER),
an Intel RealSense D435 (live or a .db3 recording) through pyrealsense2, a person at the
cell for the operator's steps, and a safety envelope that every motion passes first.

Nothing here imports a driver at module level: `backends.real.config` validates a config
without franky or pyrealsense2 installed.
"""

from __future__ import annotations

from typing import Any

from flatten.backends import BackendSpec
from flatten.cloth import ClothSpec
from flatten.hal import Workcell
from flatten.operators import CrumpleStyle


def _config(values: dict[str, Any], cloth: ClothSpec | None) -> Any:
    from backends.real.config import RealConfig

    return RealConfig.from_dict(values, cloth)


def _workcell(config: Any, style: CrumpleStyle) -> Workcell:
    from backends.real.workcell import RealWorkcell

    return RealWorkcell(config, style)


SPEC = BackendSpec(
    name="real",
    summary="a Franka arm (franky or panda-py) and a RealSense D435, with a person at the cell",
    simulated=False,
    config=_config,
    workcell=_workcell,
    bench=None,
)
