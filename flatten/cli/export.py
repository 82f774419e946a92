"""`python -m flatten.export DIR... out=PATH [format=lerobot|hdf5] [fps=10] [vcodec=libx264] [task=TEXT]
[min_frames=2] [overwrite=false]`

Demonstrations for learning, built from the trials' MCAP logs (not by running them again):
every `trial.mcap` under the DIRs becomes one episode (flatten/export/episodes.py). A frame is
one decision: the image the policy looked at, the state then, and the press-and-drag it chose.

- observation.image: the camera image (video, PyAV; all episodes in one MP4)
- observation.state: the tool pose in the base frame (x, y, z, qx, qy, qz, qw), the coverage
  F and the relative coverage R of that image
- action: the operation point in pixels (u, v) and in the base frame (x, y, z), the drag
  direction in the image (du, dv) and in the base frame (dx, dy): the drag is horizontal by
  construction, so its dz (always 0) is left out; a constant column's standard deviation in
  meta/stats.json would be 0, which LeRobot's normalisation divides by
- next.reward: the change of R the action brought; next.done: the episode's last action
- next.cloth_reward (simulated trials only): the change of the whole cloth's R, the simulator's
  mesh seen from above over its flat area, in the camera's view or not (results.json's
  `cloth_relative_coverage` beside each trial.mcap). The camera's R also falls when the cloth
  slides out of the view; this one does not. Written when every episode has it

format=lerobot (default) writes a LeRobot dataset v3.0 directory (flatten/export/lerobot.py:
meta/info.json, meta/stats.json, meta/tasks.parquet, meta/episodes/chunk-000/file-000.parquet,
data/chunk-000/file-000.parquet, videos/observation.image/chunk-000/file-000.mp4) with
pyarrow and PyAV alone. format=hdf5 writes one robomimic-style HDF5 file
(flatten/export/robomimic.py: data/demo_N/{obs/{image,state}, actions, rewards, dones}); it
needs h5py.

A truncated MCAP (a killed trial) contributes its finished steps, with a warning; a trial
without any action is left out, with a warning, and so is one with fewer than `min_frames`
decisions (default 2: a trial flat after one drag; LeRobot's per-episode statistics and
`lerobot-doctor check` need two frames; `min_frames=1` keeps them).
Prints one JSON line at the end; mistakes are one line on stderr, exit code 2.
"""

from __future__ import annotations

import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flatten.cli.args import exit_with_help, help_requested, parse_overrides
from flatten.dataset_columns import DEFAULT_TASK
from flatten.errors import UsageError, fail
from flatten.export.episodes import find_logs, load_episodes
from flatten.export.lerobot import write_lerobot
from flatten.export.robomimic import write_hdf5

USAGE = ("usage: python -m flatten.export DIR... out=PATH [format=lerobot|hdf5] [fps=10] "
         "[vcodec=libx264] [task=TEXT] [min_frames=2] [overwrite=false]")
OPTIONS = {"out", "format", "fps", "vcodec", "task", "min_frames", "overwrite"}


@dataclass(frozen=True)
class ExportOptions:
    sources: list[Path]
    out: Path
    fmt: str
    fps: int
    min_frames: int
    overwrite: bool
    task: str
    vcodec: str


def _positive(options: dict[str, Any], key: str, default: int) -> int:
    value = options.get(key, default)
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise UsageError(f"{key} must be a positive integer, got {value!r}")
    return value


def parse(argv: list[str]) -> ExportOptions:
    positional, options = parse_overrides(argv)
    unknown = sorted(set(options) - OPTIONS)
    if unknown:
        raise UsageError(f"unknown option {unknown[0]}; {USAGE}")
    if not positional or "out" not in options or not options["out"]:
        raise UsageError(USAGE)
    fmt = str(options.get("format", "lerobot"))
    if fmt not in ("lerobot", "hdf5"):
        raise UsageError(f"format must be lerobot or hdf5, got {fmt!r}")
    fps = _positive(options, "fps", 10)
    min_frames = _positive(options, "min_frames", 2)
    overwrite = options.get("overwrite", False)
    if not isinstance(overwrite, bool):
        raise UsageError(f"overwrite must be true or false, got {overwrite!r}")
    return ExportOptions(sources=[Path(p) for p in positional], out=Path(str(options["out"])), fmt=fmt, fps=fps,
                         min_frames=min_frames, overwrite=overwrite, task=str(options.get("task") or DEFAULT_TASK),
                         vcodec=str(options.get("vcodec", "libx264")))


def main(argv: list[str]) -> dict[str, Any]:
    """Export the trials `argv` names; what the summary line says. A user's mistake is a UsageError."""
    warn = lambda msg: print(msg, file=sys.stderr)  # noqa: E731
    opts = parse(argv)
    for s in opts.sources:
        if not s.exists():
            raise UsageError(f"{s} not found")
    out = opts.out
    if out.exists() and (out.is_file() or any(out.iterdir())):
        if not opts.overwrite:
            raise UsageError(f"{out} exists; choose another out= or pass overwrite=true")
        shutil.rmtree(out) if out.is_dir() else out.unlink()
    if not find_logs(opts.sources):
        raise UsageError(f"no trial.mcap under {', '.join(map(str, opts.sources))}")
    episodes = load_episodes(opts.sources, warn, opts.min_frames)
    if not episodes:
        raise UsageError("no trial with a recorded action to export")
    if opts.fmt == "lerobot":
        info = write_lerobot(episodes, out, fps=opts.fps, task=opts.task, vcodec=opts.vcodec)
    else:
        info = write_hdf5(episodes, out, task=opts.task)
    return {"format": opts.fmt, "out": str(out), "episodes": info["total_episodes"], "frames": info["total_frames"]}


def command() -> None:
    """`python -m flatten.export`: the summary as JSON on stdout, a user's mistake as one line."""
    if help_requested(sys.argv[1:]):
        exit_with_help(__doc__)
    try:
        summary = main(sys.argv[1:])
    except UsageError as err:
        fail(str(err))
    print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    command()
