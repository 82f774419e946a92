"""SAPIEN 3 workcell: rigid scene, Panda + finger arm, eye-in-hand camera, Warp cloth."""

from __future__ import annotations

from typing import Any

from flatten.backends import BackendSpec
from flatten.cloth import ClothSpec
from flatten.hal import Workcell
from flatten.operators import CrumpleStyle


def _config(values: dict[str, Any], cloth: ClothSpec | None) -> Any:
    from backends.sapien.config import SapienConfig

    return SapienConfig.from_dict(values, cloth)


def _workcell(config: Any, style: CrumpleStyle) -> Workcell:
    from backends.sapien.workcell import SapienWorkcell

    return SapienWorkcell(config, style)


def _bench(config: Any, seconds: float) -> list[dict[str, Any]]:
    from backends.sapien.bench import bench_sapien

    return bench_sapien(config, seconds)


SPEC = BackendSpec(
    name="sapien",
    summary="SAPIEN 3 (PhysX arm, lavapipe or GPU rendering) with the Warp cloth",
    simulated=True,
    config=_config,
    workcell=_workcell,
    bench=_bench,
)
