"""The `key=value` arguments of the entry points that are not Hydra apps (perceive, calibrate,
bench, report, export, train)."""

from __future__ import annotations

import os
import re
import sys
from typing import Any, NoReturn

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


def help_requested(argv: list[str]) -> bool:
    return any(a in ("-h", "--help") for a in argv)


def help_text(doc: str | None) -> str:
    """An entry point's --help from its module docstring: the commands its first paragraph
    names in backticks as usage lines, what follows them there (after a colon), and the rest."""
    head, _, rest = (doc or "").strip().partition("\n\n")
    usages = [" ".join(u.split()) for u in re.findall(r"`([^`]+)`", head)]
    lines = [("usage: " if i == 0 else "       ") + u for i, u in enumerate(usages)]
    after = " ".join(re.sub(r"`[^`]+`", "", head).split())
    if after.startswith(":"):
        lines += ["", after[1:].strip()[:1].upper() + after[1:].strip()[1:]]
    return "\n".join(lines + ["", rest.strip()] if rest.strip() else lines)


def exit_with_help(doc: str | None) -> NoReturn:
    """Print `help_text(doc)` on stdout and exit 0 (asking for help is no mistake)."""
    print_help(help_text(doc))
    raise SystemExit(0)


def print_help(text: str) -> None:
    """`text` on stdout; a reader that stops early (`| head`) is no error."""
    try:
        print(text, flush=True)
    except BrokenPipeError:
        sys.stdout = open(os.devnull, "w")  # (so that the interpreter's own flush at exit stays quiet)
