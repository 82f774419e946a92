"""A backend's own simulation figures (the registry's bench), then one protocol=quick trial
through `flatten.run`, timed end to end."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from flatten.errors import UsageError


def bench_sim(argv: list[str]):
    """Backend figures, then one protocol=quick trial timed end to end."""
    from flatten.backends import bench_backend
    from flatten.config import compose_trial
    from flatten.job import run_job

    options = dict(arg.split("=", 1) for arg in argv if arg.split("=", 1)[0] in ("seconds", "trial"))
    hydra_args = [arg for arg in argv if arg.split("=", 1)[0] not in ("seconds", "trial")]
    try:
        seconds = float(options.get("seconds", 2.0))
    except ValueError:
        raise UsageError(f"seconds must be a number, got {options['seconds']!r}") from None
    cfg, spec = compose_trial(["protocol=quick", *hydra_args])
    common = {"bench": "sim", "backend": spec.backend}
    for row in bench_backend(spec.backend, spec.backend_config, seconds):
        yield common | row
    if options.get("trial", "true").lower() in ("1", "true", "yes"):
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            record = run_job(cfg, Path(out))
            wall = time.perf_counter() - t0
        per_step = record["wall_time_s"] / max(1, record["steps"] + 1)  # +1: flat + wrinkling
        yield common | {
            "part": "protocol=quick trial", "method": spec.method, "operator": spec.operator.name,
            "steps": record["steps"], "wall_s": round(wall, 1), "procedure_wall_s": round(record["wall_time_s"], 1),
            "paper_trial_estimate_s": round(wall - record["wall_time_s"] + 21 * per_step, 1),
        }
