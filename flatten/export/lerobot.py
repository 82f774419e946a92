"""Episodes as a LeRobot dataset v3.0 directory, written with pyarrow and PyAV alone:
meta/info.json, meta/stats.json, meta/tasks.parquet, meta/episodes/chunk-000/file-000.parquet,
data/chunk-000/file-000.parquet (one row per frame, all episodes in one file) and
videos/observation.image/chunk-000/file-000.mp4 (all episodes back to back)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flatten.dataset_columns import ACTION_NAMES, DEFAULT_TASK, IMAGE_KEY, REWARD_COLUMNS, STATE_NAMES
from flatten.errors import UsageError
from flatten.export.episodes import Episode, cloth_rewards_of

CODEBASE_VERSION = "v3.0"
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
CLOTH_REWARD = REWARD_COLUMNS["cloth"][0]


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


# --- the parts of the dataset -----------------------------------------------------------------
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


def image_size(episodes: Sequence[Episode]) -> tuple[int, int]:
    """(height, width) of every image; a UsageError when they differ (one video holds them all)."""
    shapes = {ep.images[0].shape for ep in episodes} | {im.shape for ep in episodes for im in ep.images}
    if len(shapes) != 1:
        raise UsageError(f"the trials' images differ in size ({sorted(shapes)}); export them separately")
    (h, w, _), = shapes
    return h, w


@dataclass
class FrameColumns:
    """The data table's columns: one row per frame, the episodes one after the other."""

    starts: np.ndarray  # (episodes + 1,) each episode's first row, then the total
    frame_index: np.ndarray
    episode_index: np.ndarray
    state: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    cloth_reward: np.ndarray | None  # the whole cloth's, where every episode has it
    done: np.ndarray
    timestamp: np.ndarray

    @classmethod
    def of(cls, episodes: Sequence[Episode], fps: int) -> FrameColumns:
        frame_index = np.concatenate([np.arange(len(ep)) for ep in episodes])
        return cls(starts=np.cumsum([0] + [len(ep) for ep in episodes]), frame_index=frame_index,
                   episode_index=np.concatenate([np.full(len(ep), i) for i, ep in enumerate(episodes)]),
                   state=np.concatenate([ep.state for ep in episodes]),
                   action=np.concatenate([ep.action for ep in episodes]),
                   reward=np.concatenate([ep.reward for ep in episodes]), cloth_reward=cloth_rewards_of(episodes),
                   done=np.concatenate([np.arange(len(ep)) == len(ep) - 1 for ep in episodes]),
                   timestamp=(frame_index / fps).astype(np.float32))

    @property
    def total(self) -> int:
        return int(self.starts[-1])

    def write(self, path: Path) -> None:
        """data/chunk-000/file-000.parquet."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        def fixed(x: np.ndarray) -> pa.Array:
            return pa.FixedSizeListArray.from_arrays(pa.array(x.astype(np.float32).ravel()), x.shape[1])

        total = self.total
        data = pa.table({
            "observation.state": fixed(self.state), "action": fixed(self.action),
            "next.reward": pa.array(self.reward, pa.float32()), "next.done": pa.array(self.done, pa.bool_()),
            "timestamp": pa.array(self.timestamp, pa.float32()), "frame_index": pa.array(self.frame_index, pa.int64()),
            "episode_index": pa.array(self.episode_index, pa.int64()), "index": pa.array(np.arange(total), pa.int64()),
            "task_index": pa.array(np.zeros(total, np.int64), pa.int64()),
        } | ({} if self.cloth_reward is None else {CLOTH_REWARD: pa.array(self.cloth_reward, pa.float32())}))
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(data, path)

    def stats(self) -> dict[str, Any]:
        """meta/stats.json's entries of the data table's columns."""
        total = self.total
        columns = {"observation.state": self.state, "action": self.action, "next.reward": self.reward,
                   "next.done": self.done.astype(np.float64), "timestamp": self.timestamp,
                   "frame_index": self.frame_index, "episode_index": self.episode_index, "index": np.arange(total),
                   "task_index": np.zeros(total)}
        if self.cloth_reward is not None:
            columns[CLOTH_REWARD] = self.cloth_reward
        return {k: feature_stats(v) for k, v in columns.items()}


def write_tasks(path: Path, task: str) -> None:
    """meta/tasks.parquet: the one task, as pandas writes a DataFrame indexed by it."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tasks = pa.table({"task_index": pa.array([0], pa.int64()), "__index_level_0__": pa.array([task], pa.string())})
    tasks = tasks.replace_schema_metadata({b"pandas": _pandas_metadata([("task_index", "int64"),
                                                                        ("__index_level_0__", "unicode")],
                                                                       "__index_level_0__")})
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(tasks, path)


def features(height: int, width: int, video_info: dict[str, Any], cloth_reward: bool) -> dict[str, Any]:
    """meta/info.json's features."""
    return {
        IMAGE_KEY: {"dtype": "video", "shape": [height, width, 3], "names": ["height", "width", "channels"],
                    "info": video_info},
        "observation.state": {"dtype": "float32", "shape": [len(STATE_NAMES)], "names": STATE_NAMES},
        "action": {"dtype": "float32", "shape": [len(ACTION_NAMES)], "names": ACTION_NAMES},
        "next.reward": {"dtype": "float32", "shape": [1], "names": None},
        **({CLOTH_REWARD: {"dtype": "float32", "shape": [1], "names": None}} if cloth_reward else {}),
        "next.done": {"dtype": "bool", "shape": [1], "names": None},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }


def write_episodes(path: Path, episodes: Sequence[Episode], starts: np.ndarray, task: str, fps: int) -> None:
    """meta/episodes/chunk-000/file-000.parquet: each episode's rows, its span [from, to) of
    the video in seconds, and where it came from."""
    import pyarrow as pa
    import pyarrow.parquet as pq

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
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(rows), path)


def write_lerobot(episodes: Sequence[Episode], out: Path, fps: int = 10, task: str = DEFAULT_TASK,
                  vcodec: str = "libx264") -> dict[str, Any]:
    """The dataset directory `out`; returns meta/info.json's content."""
    h, w = image_size(episodes)
    frames = FrameColumns.of(episodes, fps)
    out.mkdir(parents=True, exist_ok=True)
    frames.write(out / "data/chunk-000/file-000.parquet")
    images = [im for ep in episodes for im in ep.images]
    video_info = write_video(out / f"videos/{IMAGE_KEY}/chunk-000/file-000.mp4", images, fps, vcodec)
    write_tasks(out / "meta/tasks.parquet", task)
    stats = frames.stats()
    stats[IMAGE_KEY] = image_stats(images)
    write_episodes(out / "meta/episodes/chunk-000/file-000.parquet", episodes, frames.starts, task, fps)
    info = {
        "codebase_version": CODEBASE_VERSION, "robot_type": "panda_finger", "total_episodes": len(episodes),
        "total_frames": frames.total, "total_tasks": 1, "chunks_size": 1000, "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200, "fps": int(fps), "splits": {"train": f"0:{len(episodes)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": features(h, w, video_info, frames.cloth_reward is not None),
    }
    (out / "meta/info.json").write_text(json.dumps(info, indent=4))
    (out / "meta/stats.json").write_text(json.dumps(stats, indent=4))
    return info
