"""The `key=value` arguments of the entry points that are not Hydra apps (perceive, calibrate,
bench, report, export, train)."""

from __future__ import annotations

from typing import Any

import yaml

from flatten.errors import UsageError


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


def take_group(overrides: dict[str, Any], group: str) -> dict[str, Any]:
    """Remove and return the `group.key=value` overrides as {key: value}."""
    prefix = group + "."
    picked = {k[len(prefix):]: v for k, v in overrides.items() if k.startswith(prefix)}
    for k in list(overrides):
        if k.startswith(prefix):
            del overrides[k]
    return picked
