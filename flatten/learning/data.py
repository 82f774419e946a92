"""Exported demonstrations (`python -m flatten.export`) as training samples.

Reads a LeRobot v3.0 directory (meta/info.json, the data parquet files, the video files of
`observation.image`, meta/episodes) with pyarrow and PyAV, or a robomimic HDF5 file with
h5py. A sample is one decision: the image (squared and resized for the network, with the
cloth mask the policy would compute itself), the press point in normalised coordinates, the
drag direction in the image, and the change of R it brought. Anything wrong with a dataset
is a DatasetError whose message names the file.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flatten.dataset_columns import ACTION_NAMES, IMAGE_KEY, REWARD_COLUMNS
from flatten.learning.frame import net_inputs
from flatten.perception.segmentation import SegmentParams, segment_cloth

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
NEEDED_ACTIONS = ("u", "v", "du", "dv")
EPISODE_KEYS = ("source", "backend", "method", "operator", "trial")  # where an episode came from, as exported
# which change of R a sample's reward is: the camera's, or the whole cloth's, which a simulator
# knows (it does not fall when the cloth slides out of the view); the columns flatten.export writes
# (flatten/dataset_columns.py)
REWARDS = REWARD_COLUMNS


class DatasetError(ValueError):
    """A dataset that cannot be trained on (the message names it)."""


@dataclass
class Samples:
    """N decisions at the network's resolution `size`."""

    size: int
    images: np.ndarray  # (N, size, size, 3) uint8
    cloth: np.ndarray  # (N, size, size) uint8, the cloth share of each cell 0..255
    points: np.ndarray  # (N, 2) float32, normalised (x, y)
    directions: np.ndarray  # (N, 2) float32, unit (du, dv)
    rewards: np.ndarray  # (N,) float32, the change of R asked for (REWARDS; nan where the dataset has none)
    episode: np.ndarray  # (N,) int64, index into `episodes`
    sides: np.ndarray  # (N,) int64, the side of each image's padded square in pixels
    episodes: list[dict[str, Any]] = field(default_factory=list)  # where each came from
    datasets: list[dict[str, Any]] = field(default_factory=list)  # path, format, id, episodes, frames

    def __len__(self) -> int:
        return len(self.points)

    def subset(self, rows: np.ndarray) -> Samples:
        return Samples(self.size, self.images[rows], self.cloth[rows], self.points[rows], self.directions[rows],
                       self.rewards[rows], self.episode[rows], self.sides[rows], self.episodes, self.datasets)


@dataclass
class Demonstrations:
    """Every decision of one export of `python -m flatten.export`, in order (`read_dataset`)."""

    images: list[np.ndarray]  # (H, W, 3) uint8: the image each decision was made on
    actions: np.ndarray  # (n, 4) float: u, v (the press point, pixels), du, dv (the drag's direction in the image)
    rewards: np.ndarray  # (n,) the change of R each drag made (nan where the dataset has none)
    episode_of: np.ndarray  # (n,) int: the index into `episodes` of each decision's trial
    episodes: list[dict[str, Any]]  # one dict a trial: episode, frames, and what the export kept of it
    format: str  # "lerobot" or "hdf5"
    content_id: str  # a short digest of the dataset's tables (not of its video)

    def __len__(self) -> int:
        return len(self.images)

    @property
    def pixels(self) -> np.ndarray:
        """(n, 2) the press points (u, v), pixels."""
        return self.actions[:, :2]

    @property
    def directions(self) -> np.ndarray:
        """(n, 2) the drags' directions (du, dv) in the image (u right, v down)."""
        return self.actions[:, 2:4]


def load_samples(paths: Sequence[Path], size: int, segment: SegmentParams | None = None,
                 progress: Any = None, reward: str = "camera") -> Samples:
    """Every decision of every dataset in `paths`, in order, rewarded with the change of R that
    `reward` names (REWARDS)."""
    segment = segment or SegmentParams()
    parts: dict[str, list] = {k: [] for k in ("images", "cloth", "points", "directions", "rewards", "episode", "sides")}
    episodes: list[dict[str, Any]] = []
    datasets: list[dict[str, Any]] = []
    for path in paths:
        raw = read_dataset(Path(path), reward)
        base = len(episodes)
        episodes += [ep | {"dataset": str(path)} for ep in raw.episodes]
        datasets.append({"path": str(path), "format": raw.format, "id": raw.content_id, "episodes": len(raw.episodes),
                         "frames": len(raw.images)})
        names = raw.actions
        for i, rgb in enumerate(raw.images):
            mask = segment_cloth(rgb, segment)
            image, cloth, frame = net_inputs(rgb, mask, size)
            u, v, du, dv = (float(x) for x in names[i])
            d = np.array([du, dv], np.float64)
            n = float(np.hypot(*d))
            if not np.isfinite(n) or n == 0.0:
                raise DatasetError(f"{path}: frame {i} has no drag direction (du, dv) = ({du}, {dv})")
            parts["images"].append(image)
            parts["cloth"].append(cloth)
            parts["points"].append(frame.to_normalised((u, v)))
            parts["directions"].append(d / n)
            parts["rewards"].append(float(raw.rewards[i]))
            parts["episode"].append(base + int(raw.episode_of[i]))
            parts["sides"].append(frame.side)
            if progress is not None:
                progress()
    if not parts["images"]:
        raise DatasetError(f"{', '.join(map(str, paths))}: no frame to train on")
    return Samples(size=size, images=np.stack(parts["images"]), cloth=np.stack(parts["cloth"]),
                   points=np.asarray(parts["points"], np.float32), directions=np.asarray(parts["directions"], np.float32),
                   rewards=np.asarray(parts["rewards"], np.float32),
                   episode=np.asarray(parts["episode"], np.int64), sides=np.asarray(parts["sides"], np.int64),
                   episodes=episodes, datasets=datasets)


def read_dataset(path: Path | str, reward: str = "camera") -> Demonstrations:
    """An export of `python -m flatten.export` (a LeRobot v3.0 directory or a robomimic HDF5
    file) as named arrays; `reward="cloth"` reads the whole simulated cloth's change of R
    instead of the camera's. A file that is neither is one DatasetError naming it."""
    path = Path(path)
    if reward not in REWARDS:
        raise DatasetError(f"reward must be one of {', '.join(REWARDS)}, got {reward!r}")
    if not path.exists():
        raise DatasetError(f"{path}: not found; give a LeRobot directory or an HDF5 file from python -m flatten.export")
    if path.is_dir():
        return _read_lerobot(path, REWARDS[reward][0])
    with path.open("rb") as f:
        head = f.read(len(HDF5_SIGNATURE))
    if head != HDF5_SIGNATURE:
        raise DatasetError(f"{path}: neither a LeRobot directory nor an HDF5 file")
    return _read_hdf5(path, REWARDS[reward][1])


def _digest(files: Iterable[Path]) -> str:
    """A short content id of a dataset (its metadata and tables, not its video)."""
    h = hashlib.sha256()
    for p in files:
        with p.open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()[:16]


def _action_columns(names: list[str] | None, width: int, where: Path) -> list[int]:
    names = list(names) if names else ACTION_NAMES[:width]
    missing = [n for n in NEEDED_ACTIONS if n not in names]
    if missing:
        raise DatasetError(f"{where}: its actions lack {', '.join(missing)} (names: {', '.join(names)})")
    return [names.index(n) for n in NEEDED_ACTIONS]


def _read_lerobot(root: Path, reward_key: str) -> Demonstrations:
    import pyarrow.parquet as pq

    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise DatasetError(f"{root}: no meta/info.json (not a LeRobot dataset)")
    try:
        info = json.loads(info_path.read_text())
    except ValueError as err:
        raise DatasetError(f"{info_path}: not JSON ({err})") from None
    if str(info.get("codebase_version", "")) != "v3.0":
        raise DatasetError(f"{root}: LeRobot {info.get('codebase_version')!r}; this reads v3.0 (python -m flatten.export)")
    features = info.get("features", {})
    if IMAGE_KEY not in features or "action" not in features:
        raise DatasetError(f"{root}: needs the features {IMAGE_KEY} and action")
    cols = _action_columns(features["action"].get("names"), int(features["action"]["shape"][0]), root)
    data_files = sorted((root / "data").glob("chunk-*/file-*.parquet"))
    episode_files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not data_files or not episode_files:
        raise DatasetError(f"{root}: no data or meta/episodes parquet files")
    table: dict[str, list[Any]] = {k: [] for k in ("action", reward_key, "episode_index", "index")}
    for f in data_files:
        t = pq.read_table(f).to_pydict()
        for k in table:
            if k == reward_key and k not in t:
                t[k] = [float("nan")] * len(t["index"])
            table[k] += t[k]
    rows = [r for f in episode_files for r in pq.read_table(f).to_pylist()]
    if not rows or not table["index"]:
        raise DatasetError(f"{root}: holds no episode")
    order = np.argsort(table["index"])
    actions = np.asarray(table["action"], np.float64)[order][:, cols]
    rewards = np.asarray(table[reward_key], np.float64)[order]
    episode_index = np.asarray(table["episode_index"], np.int64)[order]
    fps = float(info.get("fps", 10))
    images: list[np.ndarray] = [None] * len(order)  # type: ignore[list-item]
    video_cache: dict[Path, list[np.ndarray]] = {}
    episodes = []
    by_episode = {int(r["episode_index"]): r for r in rows}
    for n, ep in enumerate(sorted(by_episode)):
        r = by_episode[ep]
        video = root / str(info.get("video_path", "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4")).format(
            video_key=IMAGE_KEY, chunk_index=int(r[f"videos/{IMAGE_KEY}/chunk_index"]),
            file_index=int(r[f"videos/{IMAGE_KEY}/file_index"]))
        if video not in video_cache:
            video_cache[video] = _decode_video(video)
        frames = video_cache[video]
        first = int(round(float(r[f"videos/{IMAGE_KEY}/from_timestamp"]) * fps))
        a, b = int(r["dataset_from_index"]), int(r["dataset_to_index"])
        if first + (b - a) > len(frames):
            raise DatasetError(f"{video}: {len(frames)} frames, episode {ep} needs {first + b - a}")
        for j in range(b - a):
            images[a + j] = frames[first + j]
        episode_index[a:b] = n
        episodes.append({"episode": ep, "frames": b - a} | {key: r[key] for key in EPISODE_KEYS if key in r})
    if any(im is None for im in images):
        raise DatasetError(f"{root}: some frames belong to no episode of meta/episodes")
    ident = _digest([info_path, *data_files, *episode_files])
    return Demonstrations(images, actions, rewards, episode_index, episodes, "lerobot", ident)


def _decode_video(path: Path) -> list[np.ndarray]:
    import av

    if not path.is_file():
        raise DatasetError(f"{path}: video file not found")
    try:
        with av.open(str(path)) as container:
            return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    except av.error.FFmpegError as err:
        raise DatasetError(f"{path}: cannot decode it ({err})") from None


def _read_hdf5(path: Path, reward_key: str) -> Demonstrations:
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise DatasetError(f"{path}: cannot open it as HDF5 ({err})") from None
    with f:
        if "data" not in f:
            raise DatasetError(f"{path}: no 'data' group (not a robomimic file)")
        names = None
        env_args = f["data"].attrs.get("env_args")
        if env_args is not None:
            try:
                names = json.loads(env_args).get("env_kwargs", {}).get("action_names")
            except ValueError:
                names = None
        demos = sorted(f["data"], key=lambda k: int(k.split("_")[-1]) if k.split("_")[-1].isdigit() else k)
        images, actions, rewards, episode_of, episodes = [], [], [], [], []
        for k, name in enumerate(demos):
            g = f["data"][name]
            if "obs" not in g or "image" not in g["obs"] or "actions" not in g:
                raise DatasetError(f"{path}: {name} lacks obs/image or actions")
            acts = np.asarray(g["actions"], np.float64)
            cols = _action_columns(names, acts.shape[1], path)
            ims = np.asarray(g["obs"]["image"])
            images += list(ims)
            actions.append(acts[:, cols])
            rewards.append(np.asarray(g[reward_key], np.float64) if reward_key in g else np.full(len(acts), np.nan))
            episode_of += [k] * len(acts)
            episodes.append({"episode": k, "frames": len(acts)} | {a: str(g.attrs[a]) for a in EPISODE_KEYS if a in g.attrs})
    if not images:
        raise DatasetError(f"{path}: holds no demonstration")
    return Demonstrations(images, np.concatenate(actions), np.concatenate(rewards), np.asarray(episode_of), episodes, "hdf5",
                _digest([path]))
