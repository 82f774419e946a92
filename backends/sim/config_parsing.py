"""A simulated backend's config from its conf/backend values, checked before anything starts:
the nested groups (`crumple`), the engine's cloth (`solver:` with the physical cloth), and the
typed sections (`scene`, `arm`, `press`). Every mistake is one UsageError naming the key."""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any, TypeVar

from flatten.checked_dataclass import dataclass_from
from flatten.cloth import ClothSpec
from flatten.errors import UsageError
from flatten.operators import CrumpleMotion

T = TypeVar("T")

OLD_CLOTH_SECTION = ("backend.cloth is gone: the cloth's physics is cloth.* (conf/cloth/, e.g. cloth.friction_table=0.5), "
                     "the engine's own settings backend.solver.* (e.g. backend.solver.resolution=20)")


def tuples(d: dict[str, Any]) -> dict[str, Any]:
    """YAML lists -> tuples (the config dataclasses take tuples)."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


def backend_config_from(cls: type[Any], values: dict[str, Any], nested: dict[str, type[Any]]) -> Any:
    """A backend's frozen config dataclass from its YAML dict: the `nested` groups (e.g.
    cloth, crumple) parsed into their own dataclasses first, every error one line."""
    values = dict(values)
    parsed: dict[str, Any] = {key: dataclass_from(target, values.pop(key, {}) or {}, f"backend.{key}")
              for key, target in nested.items()}
    return replace(dataclass_from(cls, values, "backend"), **parsed)


def solver_params_from(cls: type[Any], spec: ClothSpec, solver: dict[str, Any], physical: dict[str, str]) -> Any:
    """An engine's cloth parameters: `cls.from_spec(spec, **solver)`, where `solver` is the
    backend's `solver:` section (the engine's own settings) and `physical` maps the fields that
    follow from the cloth to the cloth.* key that sets them. A null setting is the engine's
    own default (the YAML lists a key whose default depends on another). Every error is one line."""
    solver = {key: value for key, value in (solver or {}).items() if value is not None}
    allowed = {f.name for f in fields(cls)} - set(physical)
    defaults = {f.name: f.default for f in fields(cls)}
    for key in sorted(solver):
        if key in physical:
            raise UsageError(f"backend.solver.{key} follows from the cloth: set cloth.{physical[key]} instead "
                             "(conf/cloth/)")
        if key not in allowed:
            raise UsageError(f"unknown key backend.solver.{key}; backend.solver takes: {', '.join(sorted(allowed))}")
        # from_spec computes with some settings (the grid's spacing from resolution) before the
        # dataclass checks them, so a word where a number belongs is refused here, by the default's kind
        default, value = defaults.get(key), solver[key]
        if isinstance(default, int) and not isinstance(default, bool) and (isinstance(value, bool)
                                                                           or not isinstance(value, int)):
            raise UsageError(f"backend.solver.{key} must be an integer, got {value!r}")
        if isinstance(default, float) and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise UsageError(f"backend.solver.{key} must be a number, got {value!r}")
    try:
        return cls.from_spec(spec, **tuples(solver))
    except (TypeError, ValueError) as err:
        raise UsageError(str(err).replace(f"{cls.__name__}.", "backend.solver.")) from None


def simulated_config_from(cls: type[Any], values: dict[str, Any], cloth: ClothSpec | None, params_cls: type[Any],
                          physical: dict[str, str]) -> Any:
    """A simulated backend's config from its YAML dict (less its typed sections, which
    `config_section` parses): `crumple` parsed, and the `solver:` section with `cloth`
    (default: the towel) made into the engine's cloth parameters."""
    values = dict(values)
    solver = values.pop("solver", None)
    if "cloth" in values:
        raise UsageError(OLD_CLOTH_SECTION)
    config = backend_config_from(cls, values, {"crumple": CrumpleMotion})
    return replace(config, cloth=solver_params_from(params_cls, cloth or ClothSpec(), solver, physical))


def config_section(target: type[T], key: str, values: Any, defaults: dict[str, Any] | None = None) -> T:
    """The typed section backend.`key` (`scene`, `arm`, `press`, ...) from its overrides of
    `defaults` (else of the dataclass's own): an unknown key, or a value the dataclass's own
    checks refuse (e.g. backend.arm.free_space), is one line naming it."""
    values = {} if values is None else values
    if not isinstance(values, dict):
        raise UsageError(f"backend.{key} must be a mapping of its settings, got {values!r}")
    allowed = {f.name for f in fields(target)}  # type: ignore[arg-type]  # (a dataclass, as every caller's)
    unknown = sorted(set(values) - allowed)
    if unknown:
        raise UsageError(f"unknown key backend.{key}.{unknown[0]}; it takes: {', '.join(sorted(allowed))}")
    try:
        return target(**tuples((defaults or {}) | values))
    except (TypeError, ValueError) as err:
        raise UsageError(str(err)) from None
