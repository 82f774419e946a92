"""`python -m flatten.bench trial [backend=sapien] [HYDRA OVERRIDES ...]`

One seeded paper trial (the default config: proposed, moderate, trial 0, protocol=paper, with
its recordings), run as `python -m flatten.run` runs it, and where its wall time went, one
JSON line a stage (flatten/benchmarks/stage_clock.py; exclusive time, adding up to the trial's wall time)
and one with the trial's figures. `protocol.stop_at_flat=false` gives a fixed 20-drag trial
whatever the method does, which makes two runs comparable.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def bench_trial(argv: list[str]) -> Iterator[dict[str, Any]]:
    from flatten.benchmarks.stage_clock import StageClock
    from flatten.config import compose_trial
    from flatten.job import check_run_keys, run_job
    from flatten.provenance import git_state

    cfg, spec = compose_trial(list(argv))
    check_run_keys(cfg)
    clock = StageClock()
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        record = run_job(cfg, Path(out), clock)
        total = time.perf_counter() - t0
    common = {"bench": "trial", "backend": spec.backend}
    for row in clock.table(total):
        yield common | row
    final = record["relative_coverage"][-1] if record["relative_coverage"] else None
    commit, dirty = git_state()
    yield common | {"method": spec.method, "operator": spec.operator.name, "trial": spec.trial,
                    "protocol": cfg.protocol.name, "steps": record["steps"], "stop_reason": record["stop_reason"],
                    "final_R": None if final is None else round(final, 4), "wall_s": round(total, 1),
                    "per_step_s": round(record["wall_time_s"] / max(1, record["steps"]), 2),
                    "commit": commit, "dirty": dirty}
