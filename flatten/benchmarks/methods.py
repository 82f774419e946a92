"""`python -m flatten.bench methods [backend=sapien] [methods=oracle,random] [trials=3] [first_trial=0] [HYDRA OVERRIDES ...]`

Runs the same trials (operator x trial numbers first_trial.. first_trial+trials-1, `protocol=quick` unless told
otherwise) with each method, one workcell per trial, and prints one JSON line per method:
mean steps, success rate, mean final R and mean gain in R per step. A figure to compare
methods by, not a pass/fail test of one trial.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from flatten.errors import UsageError


def result_figures(record: dict[str, Any]) -> dict[str, float]:
    """What one trial's result (TrialResult.as_dict()) says for the comparison."""
    rc = record["relative_coverage"]
    return {"initial_R": rc[0], "steps": record["steps"], "success": float(record["success"]), "final_R": rc[-1],
            "gain_per_step": (rc[-1] - rc[0]) / max(1, record["steps"])}


def split_options(argv: list[str], own: tuple[str, ...]) -> tuple[dict[str, str], list[str]]:
    """A bench's own KEY=VALUE options, and the rest (Hydra overrides of the trials it runs)."""
    options = dict(arg.split("=", 1) for arg in argv if arg.split("=", 1)[0] in own)
    return options, [arg for arg in argv if arg.split("=", 1)[0] not in own]


def count_option(options: dict[str, str], key: str, default: int, least: int) -> int:
    try:
        value = int(options.get(key, default))
    except ValueError:
        raise UsageError(f"{key} must be an integer, got {options[key]!r}") from None
    if value < least:
        raise UsageError(f"{key} must be >= {least}, got {value}")
    return value


def bench_methods(argv: list[str]) -> Iterator[dict[str, Any]]:
    from flatten.backends import make_workcell
    from flatten.config import check_choice, compose_trial
    from flatten.policies.registry import make_policy
    from flatten.procedure import run_trial

    options, hydra_args = split_options(argv, ("methods", "trials", "first_trial"))
    methods = options.get("methods", "oracle,random").split(",")
    for m in methods:
        check_choice("method", m)
    trials, first = count_option(options, "trials", 3, 1), count_option(options, "first_trial", 0, 0)
    specs = {m: [compose_trial(["protocol=quick", *hydra_args, f"method={m}", f"trial={t}"])[1]
                 for t in range(first, first + trials)] for m in methods}
    for m, method_specs in specs.items():
        figures = []
        for spec in method_specs:
            policy = make_policy(spec.method, **spec.policy_params())
            with make_workcell(spec.backend, spec.backend_config, spec.operator) as cell:
                result = run_trial(cell, policy, spec.protocol, spec.segment, np.random.default_rng(spec.seed))
            figures.append(result_figures(result.as_dict()))
        spec = method_specs[0]
        yield {"bench": "methods", "backend": spec.backend, "method": m, "operator": spec.operator.name,
               "protocol_max_steps": spec.protocol.max_steps, "trials": len(figures), "first_trial": first} | {
            key: round(float(np.mean([f[key] for f in figures])), 4) for key in figures[0]
        } | {"per_trial_final_R": [round(f["final_R"], 4) for f in figures]}
