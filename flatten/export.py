"""`python -m flatten.export DIR... out=PATH [format=lerobot|hdf5] [fps=10] [vcodec=libx264] [task=TEXT]
[min_frames=2] [overwrite=false]`

Demonstrations for learning, built from the trials' MCAP logs (not by running them again):
every `trial.mcap` under the DIRs becomes one episode. A frame is one decision: the image
the policy looked at, the state then, and the press-and-drag it chose.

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

format=lerobot (default) writes a LeRobot dataset v3.0 directory (meta/info.json,
meta/stats.json, meta/tasks.parquet, meta/episodes/chunk-000/file-000.parquet,
data/chunk-000/file-000.parquet, videos/observation.image/chunk-000/file-000.mp4) with
pyarrow and PyAV alone. format=hdf5 writes one robomimic-style HDF5 file
(data/demo_N/{obs/{image,state}, actions, rewards, dones}); it needs h5py.

A truncated MCAP (a killed trial) contributes its finished steps, with a warning; a trial
without any action is left out, with a warning, and so is one with fewer than `min_frames`
decisions (default 2: a trial flat after one drag; LeRobot's per-episode statistics and
`lerobot-doctor check` need two frames; `min_frames=1` keeps them).
"""

from __future__ import annotations

import json
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flatten.cli.args import parse_overrides
from flatten.errors import UsageError, fail
from flatten.record import McapLog, decode_jpeg, read_mcap

USAGE = ("usage: python -m flatten.export DIR... out=PATH [format=lerobot|hdf5] [fps=10] "
         "[vcodec=libx264] [task=TEXT] [min_frames=2] [overwrite=false]")
CODEBASE_VERSION = "v3.0"
DEFAULT_TASK = "Flatten the cloth: press a finger onto it and drag it until the cloth covers 99 % of its flat area."
STATE_NAMES = ["x", "y", "z", "qx", "qy", "qz", "qw", "coverage", "relative_coverage"]
ACTION_NAMES = ["u", "v", "x", "y", "z", "du", "dv", "dx", "dy"]  # (no dz: see the docstring)
IMAGE_KEY = "observation.image"
# the change of R an action brought, by whose R: the camera's (LeRobot's usual next.reward) or the
# whole cloth's (simulated trials); each as a LeRobot column and as a robomimic demo's dataset
REWARD_COLUMNS = {"camera": ("next.reward", "rewards"), "cloth": ("next.cloth_reward", "cloth_rewards")}
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)


@dataclass
class Episode:
    source: Path | str  # where it came from (written as str)
    images: list[np.ndarray]
    state: np.ndarray  # (n, 9)
    action: np.ndarray  # (n, 10)
    reward: np.ndarray  # (n,)
    cloth_reward: np.ndarray | None = None  # (n,) the whole cloth's change of R; None off a simulator
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.images)


def episode_from_log(log: McapLog) -> Episode:
    """The decisions of one trial log, in step order."""
    frames = log.topic("/trial/frame")
    images = log.topic("/camera/image")
    poses = log.topic("/tool/pose")
    actions = sorted(log.topic("/trial/action"), key=lambda a: a["step"])
    if not (len(frames) == len(images) == len(poses)):
        raise ValueError(f"{log.path}: {len(frames)} frames, {len(images)} images and {len(poses)} poses do not line up")
    imgs, states, acts, rewards = [], [], [], []
    for a in actions:
        i = int(a["decided_on_frame"])
        if not 0 <= i < len(frames):
            raise ValueError(f"{log.path}: action {a['step']} refers to frame {i}, which is not in the log")
        f, p = frames[i], poses[i].pose
        imgs.append(decode_jpeg(images[i].data))
        r_before = f["relative_coverage"] if f["relative_coverage"] is not None else float("nan")
        states.append([p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y, p.orientation.z,
                       p.orientation.w, f["coverage"], r_before])
        start, d_base = a["start_base"], a["direction_base"]
        acts.append([a["pixel"][0], a["pixel"][1], start[0], start[1], start[2], a["direction_px"][0],
                     a["direction_px"][1], d_base[0], d_base[1]])
        rewards.append(a["relative_coverage"] - r_before)
    trial = dict(log.trial)
    return Episode(source=log.path, images=imgs, state=np.array(states, np.float32).reshape(-1, len(STATE_NAMES)),
                   action=np.array(acts, np.float32).reshape(-1, len(ACTION_NAMES)), reward=np.array(rewards, np.float32),
                   cloth_reward=cloth_rewards(Path(log.path), frames, actions),
                   meta={k: trial.get(k, "") for k in ("backend", "method", "operator", "trial", "seed")})


def cloth_rewards(log_path: Path, frames: list[dict[str, Any]], actions: list[dict[str, Any]]) -> np.ndarray | None:
    """Each action's change of the whole cloth's R, from the results.json the same trial wrote
    beside its log: one `cloth_relative_coverage` a capture after the flat one, in frame order.
    None where there is none (a real cell) or it does not line up with the log's captures
    (a trial rerun into the folder, a log cut short before its results were written)."""
    try:
        results = json.loads((log_path.parent / "results.json").read_text())
    except (OSError, ValueError):
        return None
    whole, camera = results.get("cloth_relative_coverage") or [], results.get("relative_coverage") or []
    captures = [i for i, f in enumerate(frames) if f["stage"] != "flat"]
    if not (len(whole) == len(camera) == len(captures)) or any(
            frames[i]["relative_coverage"] is None or abs(frames[i]["relative_coverage"] - r) > 1e-6
            for i, r in zip(captures, camera)):
        return None
    at_frame = dict(zip(captures, whole))
    changes = []
    for a in actions:
        i = int(a["decided_on_frame"])
        if i not in at_frame or i + 1 not in at_frame:
            return None
        changes.append(at_frame[i + 1] - at_frame[i])
    return np.array(changes, np.float32)


def find_logs(paths: Sequence[Path]) -> list[Path]:
    found: list[Path] = []
    for p in paths:
        found += [p] if p.is_file() else sorted(p.rglob("trial.mcap"))
    return found


def load_episodes(paths: Sequence[Path], warn=None, min_frames: int = 1) -> list[Episode]:
    episodes = []
    for path in find_logs(paths):
        try:
            log = read_mcap(path)
        except Exception as err:
            _warn(warn, f"warning: {path}: cannot read it ({err}); left out")
            continue
        if not log.complete:
            _warn(warn, f"warning: {path}: truncated ({log.problem}); using its {log.last_step or 0} finished step(s)")
        try:
            ep = episode_from_log(log)
        except (ValueError, KeyError) as err:
            _warn(warn, f"warning: {err}; left out")
            continue
        if len(ep) == 0:
            _warn(warn, f"warning: {path}: no action recorded; left out")
            continue
        if len(ep) < min_frames:
            _warn(warn, f"warning: {path}: {len(ep)} decision(s), fewer than min_frames={min_frames}; left out")
            continue
        episodes.append(ep)
    return episodes


def _warn(warn, message: str) -> None:
    if warn is not None:
        warn(message)


def cloth_rewards_of(episodes: Sequence[Episode]) -> np.ndarray | None:
    """The whole cloth's changes of R of all episodes, frame after frame; None unless every
    episode has them (a column holds a value for every frame)."""
    if any(ep.cloth_reward is None for ep in episodes):
        return None
    return np.concatenate([ep.cloth_reward for ep in episodes if ep.cloth_reward is not None])


# --- statistics -----------------------------------------------------------------------------
def feature_stats(x: np.ndarray) -> dict[str, list]:
    """LeRobot's per-feature statistics over the frame axis."""
    x = np.asarray(x, np.float64)
    x = x.reshape(len(x), -1) if x.ndim > 1 else x.reshape(-1, 1)
    stats = {"min": x.min(0), "max": x.max(0), "mean": x.mean(0), "std": x.std(0), "count": np.array([len(x)])}
    for q in QUANTILES:
        stats[f"q{int(round(q * 100)):02d}"] = np.quantile(x, q, axis=0)
    return {k: v.tolist() for k, v in stats.items()}


def image_stats(images: Sequence[np.ndarray]) -> dict[str, list]:
    """Per channel, on [0, 1], shaped (3, 1, 1) as LeRobot keeps them."""
    step = max(1, len(images) // 100)
    pixels = np.concatenate([im[::4, ::4].reshape(-1, 3) for im in images[::step]]).astype(np.float64) / 255.0
    stats = {"min": pixels.min(0), "max": pixels.max(0), "mean": pixels.mean(0), "std": pixels.std(0)}
    for q in QUANTILES:
        stats[f"q{int(round(q * 100)):02d}"] = np.quantile(pixels, q, axis=0)
    out = {k: v.reshape(3, 1, 1).tolist() for k, v in stats.items()}
    out["count"] = [len(images)]
    return out


# --- LeRobot v3.0 -----------------------------------------------------------------------------
def write_video(path: Path, frames: Sequence[np.ndarray], fps: int, vcodec: str = "libx264") -> dict[str, Any]:
    import av

    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames[0].shape[:2]
    with av.open(str(path), "w") as container:
        stream = container.add_stream(vcodec, rate=fps)
        if not isinstance(stream, av.VideoStream):
            raise ValueError(f"write_video: {vcodec} is not a video codec")
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        stream.options = {"g": "2", "crf": "18"} if vcodec in ("libx264", "h264") else {"g": "2"}
        for i, rgb in enumerate(frames):
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
            frame.pts = i
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    with av.open(str(path)) as container:
        s = container.streams.video[0]
        return {"video.height": s.height, "video.width": s.width, "video.codec": s.codec_context.codec.canonical_name
                if hasattr(s.codec_context, "codec") else s.codec_context.name, "video.pix_fmt": s.pix_fmt,
                "video.is_depth_map": False, "video.fps": int(fps), "video.channels": 3, "has_audio": False}


def _pandas_metadata(columns: list[tuple[str, str]], index: str | None) -> bytes:
    """The b'pandas' schema metadata pyarrow writes for a DataFrame, so that pandas
    (LeRobot reads tasks.parquet with it) restores the string index."""
    cols = [{"name": None if n == index else n, "field_name": n, "pandas_type": t,
             "numpy_type": "object" if t == "unicode" else t,
             "metadata": None} for n, t in columns]
    meta = {"index_columns": [index] if index else [], "column_indexes": [{"name": None, "field_name": None,
            "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
            "columns": cols, "creator": {"library": "pyarrow", "version": "flatten"}, "pandas_version": "2.2.3"}
    return json.dumps(meta).encode()


def write_lerobot(episodes: Sequence[Episode], out: Path, fps: int = 10, task: str = DEFAULT_TASK,
                  vcodec: str = "libx264") -> dict[str, Any]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    shapes = {ep.images[0].shape for ep in episodes} | {im.shape for ep in episodes for im in ep.images}
    if len(shapes) != 1:
        raise UsageError(f"the trials' images differ in size ({sorted(shapes)}); export them separately")
    (h, w, _), = shapes
    total = sum(len(ep) for ep in episodes)
    # data: one row per frame, all episodes in one file
    starts = np.cumsum([0] + [len(ep) for ep in episodes])
    frame_index = np.concatenate([np.arange(len(ep)) for ep in episodes])
    episode_index = np.concatenate([np.full(len(ep), i) for i, ep in enumerate(episodes)])
    state = np.concatenate([ep.state for ep in episodes])
    action = np.concatenate([ep.action for ep in episodes])
    reward = np.concatenate([ep.reward for ep in episodes])
    cloth_reward = cloth_rewards_of(episodes)
    done = np.concatenate([np.arange(len(ep)) == len(ep) - 1 for ep in episodes])
    timestamp = (frame_index / fps).astype(np.float32)

    def fixed(x: np.ndarray) -> pa.Array:
        return pa.FixedSizeListArray.from_arrays(pa.array(x.astype(np.float32).ravel()), x.shape[1])

    data = pa.table({
        "observation.state": fixed(state), "action": fixed(action),
        "next.reward": pa.array(reward, pa.float32()), "next.done": pa.array(done, pa.bool_()),
        "timestamp": pa.array(timestamp, pa.float32()), "frame_index": pa.array(frame_index, pa.int64()),
        "episode_index": pa.array(episode_index, pa.int64()), "index": pa.array(np.arange(total), pa.int64()),
        "task_index": pa.array(np.zeros(total, np.int64), pa.int64()),
    } | ({} if cloth_reward is None else {REWARD_COLUMNS["cloth"][0]: pa.array(cloth_reward, pa.float32())}))
    out.mkdir(parents=True, exist_ok=True)
    (out / "data/chunk-000").mkdir(parents=True, exist_ok=True)
    pq.write_table(data, out / "data/chunk-000/file-000.parquet")
    # video: all episodes back to back; an episode's span is [from, to) seconds
    video_info = write_video(out / f"videos/{IMAGE_KEY}/chunk-000/file-000.mp4",
                             [im for ep in episodes for im in ep.images], fps, vcodec)
    # tasks
    tasks = pa.table({"task_index": pa.array([0], pa.int64()), "__index_level_0__": pa.array([task], pa.string())})
    tasks = tasks.replace_schema_metadata({b"pandas": _pandas_metadata([("task_index", "int64"),
                                                                        ("__index_level_0__", "unicode")],
                                                                       "__index_level_0__")})
    (out / "meta").mkdir(parents=True, exist_ok=True)
    pq.write_table(tasks, out / "meta/tasks.parquet")
    # features and stats
    features: dict[str, Any] = {
        IMAGE_KEY: {"dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"], "info": video_info},
        "observation.state": {"dtype": "float32", "shape": [len(STATE_NAMES)], "names": STATE_NAMES},
        "action": {"dtype": "float32", "shape": [len(ACTION_NAMES)], "names": ACTION_NAMES},
        "next.reward": {"dtype": "float32", "shape": [1], "names": None},
        **({} if cloth_reward is None else {REWARD_COLUMNS["cloth"][0]: {"dtype": "float32", "shape": [1], "names": None}}),
        "next.done": {"dtype": "bool", "shape": [1], "names": None},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }
    columns = {"observation.state": state, "action": action, "next.reward": reward, "next.done": done.astype(np.float64),
               "timestamp": timestamp, "frame_index": frame_index, "episode_index": episode_index,
               "index": np.arange(total), "task_index": np.zeros(total)}
    if cloth_reward is not None:
        columns[REWARD_COLUMNS["cloth"][0]] = cloth_reward
    stats = {k: feature_stats(v) for k, v in columns.items()}
    stats[IMAGE_KEY] = image_stats([im for ep in episodes for im in ep.images])
    # episodes
    rows: dict[str, list] = {k: [] for k in (
        "episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
        "dataset_to_index", f"videos/{IMAGE_KEY}/chunk_index", f"videos/{IMAGE_KEY}/file_index",
        f"videos/{IMAGE_KEY}/from_timestamp", f"videos/{IMAGE_KEY}/to_timestamp", "meta/episodes/chunk_index",
        "meta/episodes/file_index", "source", "backend", "method", "operator", "trial")}
    for i, ep in enumerate(episodes):
        a, b = int(starts[i]), int(starts[i + 1])
        for k, v in (("episode_index", i), ("tasks", [task]), ("length", b - a), ("data/chunk_index", 0),
                     ("data/file_index", 0), ("dataset_from_index", a), ("dataset_to_index", b),
                     (f"videos/{IMAGE_KEY}/chunk_index", 0), (f"videos/{IMAGE_KEY}/file_index", 0),
                     (f"videos/{IMAGE_KEY}/from_timestamp", a / fps), (f"videos/{IMAGE_KEY}/to_timestamp", b / fps),
                     ("meta/episodes/chunk_index", 0), ("meta/episodes/file_index", 0), ("source", str(ep.source)),
                     ("backend", str(ep.meta.get("backend", ""))), ("method", str(ep.meta.get("method", ""))),
                     ("operator", str(ep.meta.get("operator", ""))), ("trial", str(ep.meta.get("trial", "")))):
            rows[k].append(v)
    (out / "meta/episodes/chunk-000").mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(rows), out / "meta/episodes/chunk-000/file-000.parquet")
    info = {
        "codebase_version": CODEBASE_VERSION, "robot_type": "panda_finger", "total_episodes": len(episodes),
        "total_frames": total, "total_tasks": 1, "chunks_size": 1000, "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200, "fps": int(fps), "splits": {"train": f"0:{len(episodes)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": features,
    }
    (out / "meta/info.json").write_text(json.dumps(info, indent=4))
    (out / "meta/stats.json").write_text(json.dumps(stats, indent=4))
    return info


# --- robomimic HDF5 ----------------------------------------------------------------------------
def write_hdf5(episodes: Sequence[Episode], out: Path, task: str = DEFAULT_TASK) -> dict[str, Any]:
    try:
        import h5py
    except ImportError:
        raise UsageError("format=hdf5 needs h5py: pip install h5py") from None
    out.parent.mkdir(parents=True, exist_ok=True)
    total = 0
    with h5py.File(out, "w") as f:
        data = f.create_group("data")
        for i, ep in enumerate(episodes):
            g = data.create_group(f"demo_{i}")
            n = len(ep)
            g.attrs["num_samples"] = n
            g.attrs["source"] = str(ep.source)
            for k, v in ep.meta.items():
                g.attrs[k] = str(v)
            obs = g.create_group("obs")
            obs.create_dataset("image", data=np.stack(ep.images), compression="gzip", compression_opts=4, chunks=True)
            obs.create_dataset("state", data=ep.state)
            obs.create_dataset("tool_pose", data=ep.state[:, :7])
            obs.create_dataset("coverage", data=ep.state[:, 7:])
            g.create_dataset("actions", data=ep.action)
            g.create_dataset("rewards", data=ep.reward)
            if ep.cloth_reward is not None:
                g.create_dataset(REWARD_COLUMNS["cloth"][1], data=ep.cloth_reward)
            g.create_dataset("dones", data=(np.arange(n) == n - 1).astype(np.int64))
            total += n
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps({"env_name": "flatten", "type": 0, "env_kwargs": {"task": task,
                                             "state_names": STATE_NAMES, "action_names": ACTION_NAMES}})
        mask = f.create_group("mask")
        mask.create_dataset("train", data=np.array([f"demo_{i}" for i in range(len(episodes))], dtype="S"))
    return {"total_episodes": len(episodes), "total_frames": total}


def main(argv: list[str] | None = None) -> None:
    args = sys.argv[1:] if argv is None else argv
    warn = lambda msg: print(msg, file=sys.stderr)  # noqa: E731
    try:
        positional, options = parse_overrides(args)
        unknown = sorted(set(options) - {"out", "format", "fps", "vcodec", "task", "min_frames", "overwrite"})
        if unknown:
            raise UsageError(f"unknown option {unknown[0]}; {USAGE}")
        if not positional or "out" not in options or not options["out"]:
            raise UsageError(USAGE)
        fmt = str(options.get("format", "lerobot"))
        if fmt not in ("lerobot", "hdf5"):
            raise UsageError(f"format must be lerobot or hdf5, got {fmt!r}")
        fps = options.get("fps", 10)
        if not isinstance(fps, int) or isinstance(fps, bool) or fps < 1:
            raise UsageError(f"fps must be a positive integer, got {fps!r}")
        min_frames = options.get("min_frames", 2)
        if not isinstance(min_frames, int) or isinstance(min_frames, bool) or min_frames < 1:
            raise UsageError(f"min_frames must be a positive integer, got {min_frames!r}")
        overwrite = options.get("overwrite", False)
        if not isinstance(overwrite, bool):
            raise UsageError(f"overwrite must be true or false, got {overwrite!r}")
        out = Path(str(options["out"]))
        sources = [Path(p) for p in positional]
        for s in sources:
            if not s.exists():
                raise UsageError(f"{s} not found")
        if out.exists() and (out.is_file() or any(out.iterdir())):
            if not overwrite:
                raise UsageError(f"{out} exists; choose another out= or pass overwrite=true")
            shutil.rmtree(out) if out.is_dir() else out.unlink()
        if not find_logs(sources):
            raise UsageError(f"no trial.mcap under {', '.join(map(str, sources))}")
        episodes = load_episodes(sources, warn, min_frames)
        if not episodes:
            raise UsageError("no trial with a recorded action to export")
        task = str(options.get("task") or DEFAULT_TASK)
        if fmt == "lerobot":
            info = write_lerobot(episodes, out, fps=fps, task=task, vcodec=str(options.get("vcodec", "libx264")))
        else:
            info = write_hdf5(episodes, out, task=task)
    except UsageError as err:
        fail(str(err))
    print(json.dumps({"format": fmt, "out": str(out), "episodes": info["total_episodes"], "frames": info["total_frames"]}),
          flush=True)


if __name__ == "__main__":
    main()
