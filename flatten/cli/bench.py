"""`python -m flatten.bench perception [frames=50] [gabor.KEY=V ...]` (one-off calls, a kept detector)
`python -m flatten.bench sim [backend=sapien] [seconds=2] [trial=true] [HYDRA OVERRIDES ...]`
`python -m flatten.bench methods [backend=sapien] [methods=oracle,random] [trials=3] [first_trial=0] [HYDRA OVERRIDES ...]`
`python -m flatten.bench trial [backend=sapien] [HYDRA OVERRIDES ...]`
`python -m flatten.bench reach [backend=sapien] [HYDRA OVERRIDES ...]`
`python -m flatten.bench wrinkles [backend=sapien] [operators=gentle,moderate,heavy] [trials=5] [first_trial=0]
[out=DIR] [HYDRA OVERRIDES ...]`

Prints one JSON line per figure. Runs on one core (the process is pinned to one CPU, and
OpenCV and the FFTs are single-threaded) so that the figures compare across machines.
"""

from __future__ import annotations

import os

# One core means one thread: a BLAS pool of several threads pinned to one CPU thrashes
# (2-3x slower here). Set before numpy is imported.
os.environ.update({k: os.environ.get(k, "1") for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")})

import json  # noqa: E402
import sys
from pathlib import Path

from flatten.checked_dataclass import dataclass_from
from flatten.cli.args import exit_with_help, help_requested, parse_overrides, take_group
from flatten.errors import UsageError, fail
from flatten.perception.gabor import GaborParams


def current_cpu() -> int | None:
    """The CPU this process runs on now (/proc/self/stat's 39th field), None where unknown."""
    try:
        stat = Path("/proc/self/stat").read_text()
        return int(stat[stat.rindex(")") + 2:].split()[36])
    except (OSError, ValueError, IndexError):
        return None


def core_to_pin(allowed: set[int], current: int | None) -> int:
    """The CPU the scheduler started us on (it picks an idle one, so two benches started side by
    side land on different cores), else the first allowed (`taskset -c N` chooses it)."""
    return current if current in allowed else min(allowed)


def pin_to_one_core() -> None:
    if hasattr(os, "sched_setaffinity"):
        allowed = os.sched_getaffinity(0)
        os.sched_setaffinity(0, {core_to_pin(allowed, current_cpu())})


def main(argv: list[str]):
    positional, overrides = parse_overrides(argv)
    pin_to_one_core()
    if positional[:1] == ["sim"]:
        from flatten.benchmarks.sim import bench_sim

        return bench_sim(argv[1:])
    if positional[:1] == ["methods"]:
        from flatten.benchmarks.methods import bench_methods

        return bench_methods(argv[1:])
    if positional[:1] == ["trial"]:
        from flatten.benchmarks.timed_trial import bench_trial

        return bench_trial(argv[1:])
    if positional[:1] == ["reach"]:
        from flatten.benchmarks.reach import bench_reach

        return bench_reach(argv[1:])
    if positional[:1] == ["wrinkles"]:
        from flatten.benchmarks.wrinkles import bench_wrinkles

        return bench_wrinkles(argv[1:])
    if positional != ["perception"]:
        raise UsageError("usage: python -m flatten.bench perception|sim|trial|methods|reach|wrinkles [KEY=VALUE ...]")
    gabor = dataclass_from(GaborParams, take_group(overrides, "gabor"), "gabor")
    frames = overrides.pop("frames", 50)
    if overrides:
        raise UsageError(f"unknown key {sorted(overrides)[0]} for the perception benchmark")
    if not isinstance(frames, int) or frames < 1:
        raise UsageError(f"frames must be a positive integer, got {frames!r}")
    from flatten.benchmarks.perception import bench_perception

    return bench_perception(frames=frames, gabor=gabor)


def command() -> None:
    """`python -m flatten.bench`: the result as JSON on stdout, a user's mistake as one line."""
    if help_requested(sys.argv[1:]):
        exit_with_help(__doc__)
    try:
        for row in main(sys.argv[1:]):
            print(json.dumps(row), flush=True)
    except UsageError as err:
        fail(str(err))
    except KeyboardInterrupt:
        fail("interrupted", code=130)


if __name__ == "__main__":
    command()
