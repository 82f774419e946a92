"""One trial of a composed config into its output directory: the job `python -m flatten.run`
runs for every set of overrides (flatten/cli/run.py is the Hydra app around it), and the
benchmarks run as it does. Compose (`TrialJob`), make (the method once, the workcell, the
observers), run (`flatten.procedure.run_trial`), write (the recordings, steps.png, trial.mp4,
and last results.json)."""

from __future__ import annotations

import json
import os
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import cv2
import numpy as np
from omegaconf import DictConfig, OmegaConf

from flatten.backends import make_workcell
from flatten.config import TrialSpec
from flatten.errors import UsageError
from flatten.hal import Workcell
from flatten.policies.base import Policy
from flatten.policies.registry import make_policy
from flatten.procedure import run_trial
from flatten.progress import ProgressLines
from flatten.provenance import provenance
from flatten.record import Observers, RecordConfig, Recorder
from flatten.record.pictures import StepStrip, TrialVideo
from flatten.record.recorder import Overlays
from flatten.stop_signals import StopSignals
from flatten.timing import RECORDING, SETUP, NoTimer, StageTimer

__all__ = ["TrialJob", "check_run_keys", "comparable_config", "finished_record", "run_job", "write_json_atomic"]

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


def check_run_keys(cfg: DictConfig) -> None:
    """The keys of this entry point beside the trial's own: record.*, resume, verbose."""
    record = cfg.get("record")
    RecordConfig.from_config(OmegaConf.to_container(record, resolve=True) if record is not None else None)
    for key in ("resume", "verbose"):
        value = cfg.get(key, True)
        if not isinstance(value, bool):
            raise UsageError(f"{key} must be true or false, got {value!r}")
