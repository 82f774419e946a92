"""What a backend says about itself, for the registry (backends/registry.py).

Each backend package (`backends/NAME/`) declares `SPEC = BackendSpec(...)` in its
`__init__.py`, which imports nothing heavy: the spec names its parts as "module:attribute"
strings, loaded only when used. A backend in a package of its own declares the same under the
entry-point group "flatten.backends" (`NAME = "its_package:SPEC"`), so adding a backend
touches no file here.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

__all__ = ["BackendSpec", "load"]


@dataclass(frozen=True)
class BackendSpec:
    name: str  # backend=NAME, and conf/backend/NAME.yaml
    summary: str  # one line for listings
    simulated: bool  # whether it has a ground truth (privileged methods run only there)
    config: str  # "module:Class": `Class.from_dict(values, cloth)` checks a config, starting nothing
    workcell: str  # "module:function": `function(config, operator)` -> flatten.hal.Workcell (config: the above's)
    bench: str | None = None  # "module:function": `function(values, seconds)` -> rows of figures

    def load(self, part: str) -> Any:
        """The object one of the spec's "module:attribute" fields names."""
        ref = getattr(self, part)
        if ref is None:
            raise LookupError(f"backend {self.name!r} has no {part}")
        return load(ref)


def load(ref: str) -> Any:
    module, _, attribute = ref.partition(":")
    return getattr(importlib.import_module(module), attribute)
