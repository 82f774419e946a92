"""`python -m flatten.record TRIAL.mcap...`: what a recording holds (whole or salvaged), one
JSON line per file: complete or not, the last finished step, messages per topic."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from flatten.errors import fail
from flatten.record.mcap_log import read_mcap


def main(argv: list[str] | None = None) -> None:
    args = sys.argv[1:] if argv is None else argv
    if not args or any(a in ("-h", "--help") for a in args):
        fail("usage: python -m flatten.record TRIAL.mcap...")
    for arg in args:
        path = Path(arg)
        if not path.is_file():
            fail(f"{path} not found")
        log = read_mcap(path)
        print(json.dumps({"file": str(path), "complete": log.complete, "last_step": log.last_step,
                          "dropped": log.dropped, "problem": log.problem, "trial": log.trial,
                          "topics": log.topics()}), flush=True)


if __name__ == "__main__":
    main()
