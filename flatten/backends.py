"""The backend contract and how the framework finds the backends.

A backend is a package that declares `SPEC = BackendSpec(...)` and names it under the
entry-point group "flatten.backends" of its distribution (this repository's own are in
pyproject.toml: `sapien = "backends.sapien:SPEC"`). The framework never imports a backend
by name: it reads the entry points, so the arrows run one way, backends -> flatten.

A spec's parts are functions that the backend defines in its package `__init__` and that
import the heavy modules only when called: listing the backends or checking a config
starts no engine.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

from flatten.cloth import ClothSpec
from flatten.errors import UsageError
from flatten.hal import Workcell
from flatten.operators import CrumpleStyle

ENTRY_POINT_GROUP = "flatten.backends"

__all__ = ["ENTRY_POINT_GROUP", "BackendSpec", "backend_config", "backend_names", "backend_spec", "backend_specs",
           "bench_backend", "make_workcell", "simulated_backends"]


@dataclass(frozen=True)
class BackendSpec:
    """What a backend says about itself."""

    name: str  # backend=NAME, and conf/backend/NAME.yaml
    summary: str  # one line for listings
    simulated: bool  # whether it has a ground truth (privileged methods run only there)
    # (values of conf/backend/NAME.yaml less its name, the physical cloth or None) -> the backend's
    # typed config, checked without starting anything: a mistake is one UsageError naming the key
    config: Callable[[dict[str, Any], ClothSpec | None], Any]
    # (the typed config, the operator's wrinkling style) -> the workcell
    workcell: Callable[[Any, CrumpleStyle], Workcell]
    # (the typed config, simulated seconds) -> rows of the engine's own figures; None: nothing to bench
    bench: Callable[[Any, float], list[dict[str, Any]]] | None = None


def backend_specs() -> dict[str, BackendSpec]:
    """Every installed backend, by name (each package's `__init__` only: nothing heavy)."""
    specs: dict[str, BackendSpec] = {}
    for point in entry_points(group=ENTRY_POINT_GROUP):
        spec = point.load()
        if not isinstance(spec, BackendSpec):
            raise TypeError(f"entry point {point.value!r} ({ENTRY_POINT_GROUP}) is not a flatten.backends.BackendSpec")
        if spec.name != point.name:
            raise TypeError(f"entry point {point.name!r} ({ENTRY_POINT_GROUP}) declares a backend named {spec.name!r}")
        specs.setdefault(spec.name, spec)
    return dict(sorted(specs.items()))


def backend_names() -> list[str]:
    return list(backend_specs())


def simulated_backends() -> list[str]:
    """The backends with a ground truth (privileged methods run only there)."""
    return [name for name, spec in backend_specs().items() if spec.simulated]


def backend_spec(name: str) -> BackendSpec:
    specs = backend_specs()
    if name not in specs:
        hint = "" if specs else " (none is installed: pip install -e . declares this repository's)"
        raise UsageError(f"unknown backend {name!r}; choose one of: {', '.join(specs)}{hint}")
    return specs[name]


def backend_config(name: str, values: dict[str, Any], cloth: ClothSpec | None = None) -> Any:
    """The backend's typed config from its conf/backend values (and, in simulation, the
    engine's cloth derived from `cloth`), checked without starting anything (one-line
    UsageError). This is what `make_workcell` and `bench_backend` take."""
    return backend_spec(name).config(values, cloth)


def make_workcell(name: str, config: Any, style: CrumpleStyle) -> Workcell:
    """The workcell of `config`, the backend's typed config (`backend_config`, as a TrialSpec
    holds it); a simulated one lays the config's cloth on its table, the real one has
    whatever cloth lies there."""
    return backend_spec(name).workcell(config, style)


def bench_backend(name: str, config: Any, seconds: float = 2.0) -> list[dict[str, Any]]:
    """The backend's own simulation figures (simulated seconds per wall second)."""
    spec = backend_spec(name)
    if spec.bench is None:
        raise UsageError(f"backend {name!r} has no simulation to benchmark; choose "
                         f"{' or '.join(n for n, s in backend_specs().items() if s.bench)}")
    return spec.bench(config, seconds)
