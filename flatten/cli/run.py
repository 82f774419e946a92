"""`python -m flatten.run [backend=sapien] [method=proposed] [operator=moderate] [protocol=paper] [trial=0]`

One flattening trial per job (Hydra; `-m` sweeps, e.g. `-m method=proposed,random trial=0,1,2`,
`hydra/launcher=joblib` runs the jobs on all cores). Each job writes `results.json`,
`steps.png`, `trial.mp4` and its recordings (`trial.mcap`, `trial.rrd`; the `record:` section)
into its output directory. A job whose directory already holds a complete `results.json` for
the same config (less the volatile keys) is skipped (`resume=false` redoes it); a sweep ends
with its table (flatten/cli/sweep.py). `--help` is ours (flatten/cli/run_help.py), checked
before Hydra starts, as every override is (`prevalidate`: a key the config does not know is
one line, exit 2, and no output directory). Ctrl-C or SIGTERM ends the trial where it is and
still writes its files (flatten/cli/stop.py).
"""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from flatten.config import CONF_DIR, GROUPS, TrialSpec, check_choice, compose_overrides, parse_overrides
from flatten.errors import UsageError, fail
from flatten.hal import BackendError
from flatten.job import check_run_keys, finished_record, run_job
from flatten.perception import NoClothError
from flatten.progress import format_r
from flatten.stop_signals import StopSignals, signal_name

__all__ = ["main", "prevalidate"]

SUMMARY_KEYS = ("backend", "method", "operator", "trial", "steps", "success", "stop_reason")


@hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
def app(cfg: DictConfig) -> None:
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    if cfg.get("resume", True):
        done = finished_record(out_dir, cfg)
        if done is not None:
            print(json.dumps({k: done.get(k) for k in SUMMARY_KEYS} | {"skipped": "complete",
                                                                    "results": str(out_dir / "results.json")}),
                  flush=True)
            return
    with StopSignals() as stop:
        try:
            record = run_job(cfg, out_dir, stop=stop)
        except (UsageError, NoClothError) as err:
            fail(str(err))
        except BackendError as err:
            print(f"error: {err}", file=sys.stderr, flush=True)
            sys.stdout.flush()
            # A simulator that failed half-way through start-up can crash in interpreter
            # teardown (SAPIEN without a Vulkan device segfaults there): leave at once.
            os._exit(1)
        except KeyboardInterrupt:  # a stop before the procedure's loop could take it (the set-up)
            fail(f"interrupted ({stop.name or signal_name(signal.SIGINT)}) before the trial began; no results.json "
                 "written", code=stop.exit_code if stop.received is not None else 130)
        print(json.dumps(summary_line(record, cfg, out_dir)), flush=True)
        if stop.received is not None:
            results = out_dir / "results.json"
            if record["complete"]:
                print(f"stopped ({stop.name}) after the trial had finished; {results} is complete",
                      file=sys.stderr, flush=True)
            else:
                print(f"interrupted ({stop.name}) after {record['steps']} of {cfg.protocol.max_steps} steps: "
                      f"{results} says complete: false (the same command runs the trial again)",
                      file=sys.stderr, flush=True)
            raise SystemExit(stop.exit_code)


def summary_line(record: dict[str, Any], cfg: DictConfig, out_dir: Path) -> dict[str, Any]:
    """The JSON line at a trial's end; R with the digits that tell flat from not flat (progress.format_r)."""
    threshold = float(cfg.protocol.flat_threshold)
    summary = {k: record[k] for k in SUMMARY_KEYS}
    final_r = record["relative_coverage"][-1] if record["relative_coverage"] else None  # None: ended before step 3
    whole = record.get("cloth_relative_coverage") or []
    return summary | {"final_R": None if final_r is None else float(format_r(final_r, threshold)),
                      "final_cloth_R": float(format_r(whole[-1], threshold)) if whole else None,
                      "wall_time_s": round(record["wall_time_s"], 1), "results": str(out_dir / "results.json")}


def prevalidate(argv: list[str]) -> None:
    """Refuse a bad group choice, key or value before Hydra makes an output directory: a
    sweep's first job, and the first job with each other choice of a group the sweep varies
    (its keys can differ: backend=synthetic has no backend.solver)."""
    overrides = hydra_overrides(argv)
    multirun = any(a in ("-m", "--multirun") for a in argv)
    for arg in overrides:
        key, _, value = arg.partition("=")
        if key == "hydra/launcher":
            check_launcher(value)
    for arg in overrides:
        key, _, value = arg.partition("=")
        if key.lstrip("+~") in GROUPS:
            for choice in value.split(",") if multirun else [value]:
                check_choice(key.lstrip("+~"), choice)
    jobs = jobs_to_check(overrides) if multirun else [(overrides, "")]
    for job, which in jobs:
        try:
            check_job([a for a in job if not a.startswith("hydra")])
        except UsageError as err:
            raise UsageError(f"{err} (in the sweep's jobs with {which})" if which else str(err)) from None


def check_job(overrides: list[str]) -> None:
    """One job's overrides, as its trial would take them. A key inside a group that the group's
    YAML lacks but its typed config takes (backend.arm.observe_region_x) is composed with "+"
    for the typed check; Hydra itself would refuse it ("not in struct"), so the fix is named."""
    cfg, added = compose_overrides(overrides)
    TrialSpec.from_config(cfg)
    check_run_keys(cfg)
    if added:
        key = added[0].partition("=")[0]
        group = key.split(".", 1)[0]
        name = cfg[group].get("name") if isinstance(cfg.get(group), DictConfig) else None
        where = f"conf/{group}/{name}.yaml" if name else f"conf/{group}/"
        raise UsageError(f"{key} is not in {where}, so Hydra will not set it: add it with +{added[0]}")


def jobs_to_check(overrides: list[str]) -> list[tuple[list[str], str]]:
    """The sweep's first job, then that job with each other value of each swept group choice,
    each with the choice that makes it ("" for the first); nothing where a sweep cannot be
    listed here (glob, interval: Hydra checks those)."""
    first = first_job(overrides)
    if first is None:
        return []
    jobs = [(first, "")]
    for o in parse_overrides(overrides):
        if not o.is_sweep_override() or o.key_or_group not in GROUPS:
            continue
        for value in list(o.sweep_string_iterator())[1:]:
            choice = f"{o.key_or_group}={value}"
            jobs.append(([a if a.partition("=")[0].lstrip("+") != o.key_or_group else choice for a in first], choice))
    return jobs


# Hydra's flags that take a value (`--cfg job`, `-cn NAME`): the value is not an override.
FLAGS_WITH_VALUE = {"--cfg", "-c", "--package", "-p", "--config-path", "-cp", "--config-name", "-cn",
                    "--config-dir", "-cd", "--experimental-rerun", "--shell-completion", "-sc"}
INFO_TOPICS = {"all", "config", "defaults", "defaults-tree", "plugins", "searchpath"}  # --info [TOPIC]


def hydra_overrides(argv: list[str]) -> list[str]:
    """The overrides among Hydra's command-line arguments (its flags and their values left out)."""
    overrides, skip = [], False
    for i, arg in enumerate(argv):
        if skip:
            skip = False
        elif arg in FLAGS_WITH_VALUE:
            skip = True
        elif arg in ("--info", "-i"):
            skip = i + 1 < len(argv) and argv[i + 1] in INFO_TOPICS
        elif not arg.startswith("-"):
            overrides.append(arg)
    return overrides


def first_job(overrides: list[str]) -> list[str] | None:
    """The overrides of a sweep's first job: each sweep (a,b / range(5)) at its first value;
    None where a sweep cannot be listed here (glob, interval: Hydra checks those)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except Exception as err:  # Hydra's own parse error: one line of what it says
        raise UsageError(" ".join(str(err).split())[:300]) from None
    job = []
    for o in parsed:
        if not o.is_sweep_override():
            assert o.input_line is not None  # parse_overrides keeps each override's text
            job.append(o.input_line)
            continue
        try:
            job.append(f"{o.get_key_element()}={next(iter(o.sweep_string_iterator()))}")
        except Exception:  # glob() needs Hydra's config loader, interval() a sweeper that samples it
            return None
    return job


# Launchers that come with an extra of their own (pyproject.toml), and the module each needs.
LAUNCHER_EXTRAS = {"slurm": ("slurm", "hydra_plugins.hydra_submitit_launcher"),
                   "submitit_slurm": ("slurm", "hydra_plugins.hydra_submitit_launcher"),
                   "submitit_local": ("slurm", "hydra_plugins.hydra_submitit_launcher"),
                   "ray_cluster": ("ray", "hydra_plugins.hydra_ray_launcher"),
                   "ray": ("ray", "hydra_plugins.hydra_ray_launcher")}


def check_launcher(name: str) -> None:
    """A launcher whose plugin is not installed: say which extra brings it."""
    if name not in LAUNCHER_EXTRAS:
        return
    import importlib.util

    extra, module = LAUNCHER_EXTRAS[name]
    try:
        found = importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        found = False
    if not found:
        raise UsageError(f"hydra/launcher={name} needs its plugin: pip install -e '.[{extra}]'")


def main() -> None:
    argv = sys.argv[1:]
    if any(a in ("-h", "--help") for a in argv):
        from flatten.cli.args import print_help
        from flatten.cli.run_help import help_text

        print_help(help_text())
        raise SystemExit(0)
    try:
        prevalidate(argv)
    except UsageError as err:
        fail(str(err))
    try:
        app()
    except KeyboardInterrupt:  # Ctrl-C while Hydra starts or between a sweep's jobs
        fail("interrupted", code=130)


if __name__ == "__main__":
    main()
