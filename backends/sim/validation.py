"""Checks of a parameter dataclass's fields, shared by the engines' settings: each field a
finite number (or an int, or true/false where it says), signs where they matter; the first
field that breaks a rule is one ValueError naming the class, the field and the rule."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import fields
from typing import Any, NoReturn

import numpy as np

__all__ = ["check_numbers"]


def check_numbers(obj: Any, *, ints: Iterable[str] = (), bools: Iterable[str] = (), positive: Iterable[str] = (),
                  non_negative: Iterable[str] = (),
                  choices: Mapping[str, Sequence[str]] | None = None) -> Callable[[str, str], NoReturn]:
    """Check the dataclass `obj`'s fields and return the `fail(name, rule)` that raises the
    same ValueError, for the checks particular to the class. A field named in `choices` must
    be one of its names; every other field a finite number."""
    cls = type(obj).__name__

    def fail(name: str, rule: str) -> NoReturn:
        raise ValueError(f"{cls}.{name} must be {rule}, got {getattr(obj, name)!r}")

    ints, bools, choices = set(ints), set(bools), dict(choices or {})
    for f in fields(obj):
        val = getattr(obj, f.name)
        if f.name in choices:
            if val not in choices[f.name]:
                fail(f.name, f"one of {', '.join(choices[f.name])}")
        elif f.name in bools:
            if not isinstance(val, bool):
                fail(f.name, "true or false")
        elif f.name in ints:
            if isinstance(val, bool) or not isinstance(val, (int, np.integer)):
                fail(f.name, "an int")
        elif isinstance(val, bool) or not isinstance(val, (int, float, np.floating, np.integer)):
            fail(f.name, "a number")
        elif not math.isfinite(float(val)):
            fail(f.name, "finite")
    for name in positive:
        if getattr(obj, name) <= 0:
            fail(name, "> 0")
    for name in non_negative:
        if getattr(obj, name) < 0:
            fail(name, ">= 0")
    return fail
