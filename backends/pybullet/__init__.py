"""The pybullet workcell: PyBullet 3.2.7 (Bullet's arm, TinyRenderer) with Bullet's mass-spring cloth."""

from __future__ import annotations

from typing import Any

from flatten.backends import BackendSpec
from flatten.cloth import ClothSpec
from flatten.hal import Workcell
from flatten.operators import CrumpleStyle


def _config(values: dict[str, Any], cloth: ClothSpec | None) -> Any:
    from backends.pybullet.config import PyBulletConfig

    return PyBulletConfig.from_dict(values, cloth)


def _workcell(config: Any, style: CrumpleStyle) -> Workcell:
    from backends.pybullet.workcell import PyBulletWorkcell

    return PyBulletWorkcell(config, style)


def _bench(config: Any, seconds: float) -> list[dict[str, Any]]:
    from backends.pybullet.bench import bench_pybullet

    return bench_pybullet(config, seconds)


SPEC = BackendSpec(
    name="pybullet",
    summary="PyBullet 3.2.7 (Bullet's arm, TinyRenderer) with Bullet's mass-spring cloth",
    simulated=True,
    config=_config,
    workcell=_workcell,
    bench=_bench,
)
