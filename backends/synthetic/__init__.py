"""The synthetic workcell: a drawn quadrilateral towel that a press-and-drag grows back towards
its flat shape, an arm that only remembers its pose. No simulator: a trial takes a second,
for a first run (`backend=synthetic`) and for the tests."""

from __future__ import annotations

from typing import Any

from flatten.backends import BackendSpec
from flatten.cloth import ClothSpec
from flatten.hal import Workcell
from flatten.operators import CrumpleStyle


def _config(values: dict[str, Any], cloth: ClothSpec | None) -> Any:
    from backends.synthetic.config import SyntheticConfig

    return SyntheticConfig.from_dict(values, cloth)


def _workcell(config: Any, style: CrumpleStyle) -> Workcell:
    from backends.synthetic.workcell import SyntheticWorkcell

    return SyntheticWorkcell(size=config.size, seed=config.seed, gain=config.gain,
                             wrinkled_scale=config.wrinkled_scale, mesh=config.mesh, mesh_n=config.mesh_n,
                             style=style)


SPEC = BackendSpec(
    name="synthetic",
    summary="a drawn towel and an arm that remembers its pose: no simulator, a trial in a second",
    simulated=True,
    config=_config,
    workcell=_workcell,
    bench=None,
)
