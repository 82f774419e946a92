"""A dataclass from a user's values (a config section, `key=value` overrides): an unknown key
or a value the dataclass refuses is one UsageError naming the key as the user wrote it."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any, TypeVar

from flatten.errors import UsageError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")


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
