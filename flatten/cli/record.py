"""`python -m flatten.record TRIAL.mcap...`: what a recording holds (whole or salvaged), one
JSON line per file: complete or not, the last finished step, messages per topic."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from flatten.cli.args import exit_with_help, help_requested
from flatten.errors import UsageError, fail
from flatten.record.mcap_log import read_mcap

USAGE = "usage: python -m flatten.record TRIAL.mcap..."


def main(argv: list[str]) -> Iterator[dict[str, Any]]:
    """One summary per file, in order; a user's mistake (no file, a missing one) is a UsageError
    when it is reached."""
    if not argv or any(a in ("-h", "--help") for a in argv):
        raise UsageError(USAGE)
    for arg in argv:
        path = Path(arg)
        if not path.is_file():
            raise UsageError(f"{path} not found")
        log = read_mcap(path)
        yield {"file": str(path), "complete": log.complete, "last_step": log.last_step, "dropped": log.dropped,
               "problem": log.problem, "trial": log.trial, "topics": log.topics()}


def command() -> None:
    """`python -m flatten.record`: a line per file on stdout, a user's mistake as one line."""
    if help_requested(sys.argv[1:]):
        exit_with_help(__doc__)
    try:
        for summary in main(sys.argv[1:]):
            print(json.dumps(summary), flush=True)
    except UsageError as err:
        fail(str(err))


if __name__ == "__main__":
    command()
