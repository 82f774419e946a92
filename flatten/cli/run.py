"""`python -m flatten.run [backend=sapien] [method=proposed] [operator=moderate] [protocol=paper] [trial=0]`

One flattening trial per job (Hydra; `-m` sweeps, e.g. `-m method=proposed,random trial=0,1,2`,
`hydra/launcher=joblib` runs the jobs on all cores). Each job writes `results.json`,
`steps.png` and its recordings (`trial.mcap`, `trial.rrd`; the `record:` section) into its
output directory. A job whose directory already holds a complete `results.json` for the
same config (less the volatile keys) is skipped (`resume=false` redoes it).
"""

from __future__ import annotations

import json
import os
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
from flatten.config import CONF_DIR, GROUPS, TrialSpec, check_choice, compose_trial
from flatten.errors import UsageError, fail
from flatten.hal import BackendError, Frame, Workcell
from flatten.perception import NoClothError
from flatten.policies.base import Action, Policy
from flatten.policies.registry import make_policy
from flatten.procedure import run_trial
from flatten.progress import ProgressLines
from flatten.provenance import provenance
from flatten.record import Observers, RecordConfig, Recorder
from flatten.record.recorder import Overlays
from flatten.timing import RECORDING, SETUP, NoTimer, StageTimer
from flatten.trial import StepRecord

# Keys of the config that do not change a trial's outcome: a finished trial is not redone
# when only these differ.
VOLATILE_KEYS = ("record", "strip", "resume", "verbose")


class StepStrip:
    """Collects the image each decision was made on, with its overlay, for steps.png."""

    def __init__(self, overlays: Overlays, tile: int = 240, per_row: int = 6) -> None:
        self.overlays, self.tile, self.per_row = overlays, tile, per_row
        self.tiles: list[np.ndarray] = []

    def on_frame(self, step: int, stage: str, frame: Frame, mask: np.ndarray) -> None:
        if stage in ("flat", "wrinkled"):
            self._add(frame.rgb, f"{stage}")

    def on_action(self, step: int, decided_on: Frame, action: Action, record: StepRecord) -> None:
        self._add(self.overlays(decided_on.rgb, action), f"step {step}  R={record.relative_coverage:.3f}")

    def _add(self, rgb: np.ndarray, label: str) -> None:
        tile = cv2.resize(rgb, (self.tile, self.tile), interpolation=cv2.INTER_AREA)
        # white on a darkened band: readable on the light table and on the overlay's colours alike
        (width, _), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
        tile[:26, : width + 12] = tile[:26, : width + 12] // 3
        cv2.putText(tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        self.tiles.append(tile)

    def image(self) -> np.ndarray:
        """The tiles in rows of `per_row`, the last row filled out with white."""
        tiles = self.tiles + [np.full_like(self.tiles[0], 255)] * (-len(self.tiles) % self.per_row)
        rows = [np.hstack(tiles[i : i + self.per_row]) for i in range(0, len(tiles), self.per_row)]
        return np.vstack(rows)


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


def run_job(cfg: DictConfig, out_dir: Path, timer: StageTimer | None = None) -> dict[str, Any]:
    """One trial of `cfg` into `out_dir` (results.json, recordings, the step strip): compose,
    make, run, write. `timer` (the trial bench's clock) is told where the time goes."""
    timer = timer or NoTimer()
    job = TrialJob.from_config(cfg)
    spec = job.spec
    policy = make_policy(spec.method, **spec.policy_params())  # the trial's one method
    overlays = Overlays()  # (the strip and the recorder show the same drawing of each decision)
    strip = StepStrip(overlays)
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
        record = run_in_cell(job, cell, policy, Observers(strip, recorder, progress_lines(job)), recorder, timer)
    write_outputs(out_dir, job, record, recorder, strip)
    return record


def progress_lines(job: TrialJob) -> ProgressLines | None:
    spec = job.spec
    if not job.verbose:
        return None
    return ProgressLines(f"{spec.method} {spec.operator.name} t{spec.trial}", spec.protocol.max_steps)


def run_in_cell(job: TrialJob, cell: Workcell, policy: Policy, observers: Observers, recorder: Recorder,
                timer: StageTimer) -> dict[str, Any]:
    """The trial on `cell`, and its record; the recordings closed with it (or with the
    error that ended it, which is then raised again)."""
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
    record = job.identity | result.as_dict() | {
        "host": socket.gethostname(),
        "provenance": job.origin,
        "config": job.resolved,
        "complete": True,
    }
    with timer.stage(RECORDING):
        recorder.close(record)
    return record


def write_outputs(out_dir: Path, job: TrialJob, record: dict[str, Any], recorder: Recorder, strip: StepStrip) -> None:
    """results.json (last, atomically: a complete one means a finished trial) and steps.png."""
    if recorder.enabled:  # (its time is in trial.mcap's metadata "recording": results stay reproducible)
        record["recording"] = sorted(p.name for p in recorder.paths.values())
    out_dir.mkdir(parents=True, exist_ok=True)
    if job.strip and strip.tiles:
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


@hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
def app(cfg: DictConfig) -> None:
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    if cfg.get("resume", True):
        done = finished_record(out_dir, cfg)
        if done is not None:
            print(json.dumps({k: done.get(k) for k in ("backend", "method", "operator", "trial", "steps", "success",
                                                       "stop_reason")} | {"skipped": "complete",
                                                                          "results": str(out_dir / "results.json")}),
                  flush=True)
            return
    try:
        record = run_job(cfg, out_dir)
    except (UsageError, NoClothError) as err:
        fail(str(err))
    except BackendError as err:
        print(f"error: {err}", file=sys.stderr, flush=True)
        sys.stdout.flush()
        # A simulator that failed half-way through start-up can crash in interpreter
        # teardown (SAPIEN without a Vulkan device segfaults there): leave at once.
        os._exit(1)
    summary = {k: record[k] for k in ("backend", "method", "operator", "trial", "steps", "success", "stop_reason")}
    final_r = record["relative_coverage"][-1] if record["relative_coverage"] else None  # None: ended before step 3
    whole = record.get("cloth_relative_coverage") or []
    summary |= {"final_R": None if final_r is None else round(final_r, 4),
                "final_cloth_R": round(whole[-1], 4) if whole else None, "wall_time_s": round(record["wall_time_s"], 1),
                "results": str(out_dir / "results.json")}
    print(json.dumps(summary), flush=True)


def prevalidate(argv: list[str]) -> None:
    """Refuse a bad group choice or value before Hydra makes an output directory."""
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
    # A sweep's first job stands for all of them: a key or value it gets wrong, they all do
    # (the group choices of every job were checked above).
    job = first_job(overrides) if multirun else overrides
    if job is None:
        return
    cfg, _ = compose_trial([a for a in job if not a.startswith("hydra")])
    check_run_keys(cfg)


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
    try:
        prevalidate(sys.argv[1:])
    except UsageError as err:
        fail(str(err))
    app()


if __name__ == "__main__":
    main()
