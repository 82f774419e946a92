"""Small command-line helpers: `key=value` overrides and one-line errors for users."""

from __future__ import annotations

import dataclasses
import sys
from typing import TYPE_CHECKING, Any, NoReturn, TypeVar

import yaml

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")


class UsageError(ValueError):
    """A user mistake on the command line or in a config: shown as one line, exit code 2."""


def fail(message: str, code: int = 2) -> NoReturn:
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(code)


def parse_overrides(args: list[str]) -> tuple[list[str], dict[str, Any]]:
    """Split argv into positionals and `key=value` pairs (values read as YAML scalars)."""
    positional, overrides = [], {}
    for arg in args:
        if "=" in arg:
            key, _, raw = arg.partition("=")
            if not key:
                raise UsageError(f"override {arg!r} has no key; write key=value")
            try:
                overrides[key] = yaml.safe_load(raw) if raw else ""
            except yaml.YAMLError:
                overrides[key] = raw
        else:
            positional.append(arg)
    return positional, overrides


def dataclass_from(cls: type[T], values: dict[str, Any], prefix: str) -> T:
    """Build dataclass `cls` from `values`; unknown keys and bad values name the key."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise UsageError(
            f"unknown key {prefix}.{unknown[0]}; {prefix} takes: {', '.join(sorted(names))}"
        )
    converted = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    try:
        return cls(**converted)
    except (TypeError, ValueError) as err:
        # Name the key as the user wrote it (gabor.wavelength), not the class field.
        raise UsageError(str(err).replace(f"{cls.__name__}.", f"{prefix}.")) from None


def take_group(overrides: dict[str, Any], group: str) -> dict[str, Any]:
    """Remove and return the `group.key=value` overrides as {key: value}."""
    prefix = group + "."
    picked = {k[len(prefix):]: v for k, v in overrides.items() if k.startswith(prefix)}
    for k in list(overrides):
        if k.startswith(prefix):
            del overrides[k]
    return picked
