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
import socket
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import cv2
import hydra
import numpy as np
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from flatten.backends import make_workcell
from flatten.cli.stop import StopSignals, signal_name
from flatten.cli.trial_pictures import StepStrip, TrialVideo
from flatten.config import CONF_DIR, GROUPS, TrialSpec, check_choice, compose_overrides, parse_overrides
from flatten.errors import UsageError, fail
from flatten.hal import BackendError, Workcell
from flatten.perception import NoClothError
from flatten.policies.base import Policy
from flatten.policies.registry import make_policy
from flatten.procedure import run_trial
from flatten.progress import ProgressLines, format_r
from flatten.provenance import provenance
from flatten.record import Observers, RecordConfig, Recorder
from flatten.record.recorder import Overlays
from flatten.timing import RECORDING, SETUP, NoTimer, StageTimer

__all__ = ["StepStrip", "TrialJob", "TrialVideo", "comparable_config", "finished_record", "main", "prevalidate",
           "run_job"]

# Keys of the config that do not change a trial's outcome: a finished trial is not redone
# when only these differ.
VOLATILE_KEYS = ("record", "strip", "resume", "verbose")


def write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    """Write to a temporary file, then rename: a reader never sees half a file."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)


@dataclass(frozen=True)
class TrialJob:
    """What one job is, made once from its config: the checked spec, the recordings' settings,
    who it is (the identity every record carries), the config as resolved, the commit and
    versions it runs with."""

    spec: TrialSpec
    record: RecordConfig
    identity: dict[str, Any]
    resolved: dict[str, Any]
    origin: dict[str, Any]
    verbose: bool
    strip: bool

    @classmethod
    def from_config(cls, cfg: DictConfig) -> TrialJob:
        spec = TrialSpec.from_config(cfg)  # (every check: a sweep's jobs are not prevalidated one by one)
        record = RecordConfig.from_config(OmegaConf.to_container(cfg.get("record"), resolve=True)
                                          if cfg.get("record") is not None else None)
        identity = {"backend": spec.backend, "method": spec.method, "operator": spec.operator.name,
                    "protocol": cfg.protocol.name, "trial": spec.trial, "seed": spec.seed}
        resolved = cast(dict[str, Any], OmegaConf.to_container(cfg, resolve=True))  # a DictConfig's: str keys
        return cls(spec, record, identity, resolved, provenance(), bool(cfg.get("verbose", True)),
                   bool(cfg.get("strip", True)))


def run_job(cfg: DictConfig, out_dir: Path, timer: StageTimer | None = None,
            stop: StopSignals | None = None) -> dict[str, Any]:
    """One trial of `cfg` into `out_dir` (results.json, recordings, the step strip, the video):
    compose, make, run, write. `timer` (the trial bench's clock) is told where the time goes;
    `stop` (the entry point's SIGINT and SIGTERM) is held once the trial is over, so that its
    outputs are written whole."""
    timer = timer or NoTimer()
    job = TrialJob.from_config(cfg)
    spec = job.spec
    policy = make_policy(spec.method, **spec.policy_params())  # the trial's one method
    overlays = Overlays()  # (the strip, the video and the recorder show the same drawing of each decision)
    threshold = spec.protocol.flat_threshold
    strip = StepStrip(overlays, flat_threshold=threshold)
    video = TrialVideo(out_dir / "trial.mp4", overlays, flat_threshold=threshold) if job.record.video else None
    try:
        with timer.stage(SETUP):
            cell = make_workcell(spec.backend, spec.backend_config, spec.operator)
        with cell:
            if spec.hand_eye is not None:
                cell.tool_T_cam = spec.hand_eye
            cell.set_timer(timer)
            with timer.stage(SETUP):
                recorder = Recorder(out_dir, job.record, workcell=cell,
                                    meta=job.identity | {"provenance": json.dumps(job.origin)},
                                    resolved_config=job.resolved, drag_distance_m=spec.protocol.drag_distance_m,
                                    overlays=overlays)
            observers = Observers(strip, video, recorder, progress_lines(job))
            record = run_in_cell(job, cell, policy, observers, recorder, timer, stop)
    finally:
        if video is not None:  # (a trial cut short by an error keeps the video of what it did)
            with timer.stage(RECORDING):
                video.close()
    write_outputs(out_dir, job, record, recorder, strip)
    return record


def progress_lines(job: TrialJob) -> ProgressLines | None:
    spec = job.spec
    if not job.verbose:
        return None
    return ProgressLines(f"{spec.method} {spec.operator.name} t{spec.trial}", spec.protocol.max_steps,
                         flat_threshold=spec.protocol.flat_threshold)


def run_in_cell(job: TrialJob, cell: Workcell, policy: Policy, observers: Observers, recorder: Recorder,
                timer: StageTimer, stop: StopSignals | None = None) -> dict[str, Any]:
    """The trial on `cell`, and its record; the recordings closed with it (or with the
    error that ended it, which is then raised again). A trial the procedure ended as
    interrupted (Ctrl-C, or SIGTERM through `stop`) is not complete: a resumed sweep runs it
    again."""
    spec = job.spec
    try:
        result = run_trial(cell, policy, spec.protocol, spec.segment, np.random.default_rng(spec.seed), observers,
                           timer)
    except BaseException as err:
        try:  # finish the files with what there is; the trial's own error is what counts
            recorder.close(error=f"{type(err).__name__}: {err}")
        except Exception:
            pass
        raise
    finally:
        if stop is not None:
            stop.hold()
    if stop is not None and stop.received is not None and result.stop_reason == "interrupted: Ctrl-C":
        result.stop_reason = f"interrupted: {stop.name}"  # (the procedure names every KeyboardInterrupt Ctrl-C)
    record = job.identity | result.as_dict() | {
        "host": socket.gethostname(),
        "provenance": job.origin,
        "config": job.resolved,
        "complete": not result.stop_reason.startswith("interrupted"),
    }
    with timer.stage(RECORDING):
        recorder.close(record)
    return record


def write_outputs(out_dir: Path, job: TrialJob, record: dict[str, Any], recorder: Recorder, strip: StepStrip) -> None:
    """results.json (last, atomically: a complete one means a finished trial) and steps.png."""
    if recorder.enabled:  # (its time is in trial.mcap's metadata "recording": results stay reproducible)
        record["recording"] = sorted(p.name for p in recorder.paths.values())
    out_dir.mkdir(parents=True, exist_ok=True)
    if job.strip and strip.all_tiles():
        cv2.imwrite(str(out_dir / "steps.png"), strip.image()[..., ::-1])
    write_json_atomic(out_dir / "results.json", record)


def comparable_config(config: Any) -> Any:
    """The config less its volatile keys (what decides whether a stored trial is the same)."""
    if isinstance(config, DictConfig):
        config = OmegaConf.to_container(config, resolve=True)
    if not isinstance(config, dict):
        return config
    return {k: v for k, v in config.items() if k not in VOLATILE_KEYS}


def finished_record(out_dir: Path, cfg: DictConfig) -> dict[str, Any] | None:
    """The stored results.json of `out_dir` when it is complete and was made with the same
    config (less the volatile keys); None when the trial has to be (re)done."""
    path = out_dir / "results.json"
    try:
        stored = json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # none yet, or half-written
    if not isinstance(stored, dict) or stored.get("complete") is not True:
        return None
    if comparable_config(stored.get("config")) != comparable_config(cfg):
        return None
    return stored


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


def check_run_keys(cfg: DictConfig) -> None:
    """The keys of this entry point beside the trial's own: record.*, resume, verbose."""
    record = cfg.get("record")
    RecordConfig.from_config(OmegaConf.to_container(record, resolve=True) if record is not None else None)
    for key in ("resume", "verbose"):
        value = cfg.get(key, True)
        if not isinstance(value, bool):
            raise UsageError(f"{key} must be true or false, got {value!r}")


def main() -> None:
    argv = sys.argv[1:]
    if any(a in ("-h", "--help") for a in argv):
        from flatten.cli.run_help import help_text

        print(help_text())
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
