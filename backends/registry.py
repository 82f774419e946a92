"""The one place that turns a backend's name into a workcell, importing it only then (so
perception, policies and their tests never import a simulator).

The backends are a table of self-descriptions (backends/spec.py `BackendSpec`): every
package `backends/NAME/` that declares `SPEC`, and any installed package that declares one
under the entry-point group "flatten.backends". A new backend touches no file here.
"""

from __future__ import annotations

import importlib
import pkgutil
from importlib.metadata import entry_points
from typing import Any

import backends
from backends.spec import BackendSpec
from flatten.cloth import ClothSpec
from flatten.errors import UsageError
from flatten.hal import Workcell
from flatten.operators import CrumpleStyle

ENTRY_POINT_GROUP = "flatten.backends"


def backend_specs() -> dict[str, BackendSpec]:
    """Every backend there is, by name (the packages' `__init__` only: nothing heavy)."""
    specs: dict[str, BackendSpec] = {}
    for module in pkgutil.iter_modules(backends.__path__):
        if module.ispkg:
            spec = getattr(importlib.import_module(f"backends.{module.name}"), "SPEC", None)
            if isinstance(spec, BackendSpec):
                specs[spec.name] = spec
    for point in entry_points(group=ENTRY_POINT_GROUP):
        spec = point.load()
        if not isinstance(spec, BackendSpec):
            raise TypeError(f"entry point {point.value!r} ({ENTRY_POINT_GROUP}) is not a backends.spec.BackendSpec")
        specs.setdefault(spec.name, spec)  # (a package here wins over an installed one of the same name)
    return dict(sorted(specs.items()))


def backend_names() -> list[str]:
    return list(backend_specs())


def simulated_backends() -> list[str]:
    """The backends with a ground truth (privileged methods run only there)."""
    return [name for name, spec in backend_specs().items() if spec.simulated]


def backend_spec(name: str) -> BackendSpec:
    specs = backend_specs()
    if name not in specs:
        raise UsageError(f"unknown backend {name!r}; choose one of: {', '.join(specs)}")
    return specs[name]


def check_backend(name: str) -> None:
    backend_spec(name)


def backend_config(name: str, values: dict[str, Any], cloth: ClothSpec | None = None) -> Any:
    """The backend's typed config from its conf/backend values (and, in simulation, the
    engine's cloth derived from `cloth`), checked without starting anything (one-line
    UsageError). This is what `make_workcell` takes."""
    return backend_spec(name).load("config").from_dict(values, cloth)


def check_backend_config(name: str, values: dict[str, Any], cloth: ClothSpec | None = None) -> None:
    backend_config(name, values, cloth)


def bench_backend(name: str, values: dict[str, Any], seconds: float = 2.0) -> list[dict[str, Any]]:
    """The backend's own simulation figures (simulated seconds per wall second)."""
    spec = backend_spec(name)
    if spec.bench is None:
        raise UsageError(f"backend {name!r} has no simulation to benchmark; choose "
                         f"{' or '.join(n for n, s in backend_specs().items() if s.bench)}")
    return spec.load("bench")(values, seconds)


def make_workcell(name: str, config: Any, operator: CrumpleStyle, cloth: ClothSpec | None = None) -> Workcell:
    """The workcell of `config`, the backend's typed config (`backend_config`, as a TrialSpec
    holds it), or of its conf/backend values, checked here; a simulated one lays `cloth`
    (default: the towel) on its table, the real one has whatever cloth lies there."""
    if isinstance(config, dict):
        config = backend_config(name, config, cloth)
    return backend_spec(name).load("workcell")(config, operator)
