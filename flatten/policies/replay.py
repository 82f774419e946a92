"""Replay: the press-and-drag actions of an earlier trial, one per step, in order.

`source` is a trial's `results.json` (its `actions`), a JSON list of actions
(`[{"pixel": [u, v], "direction": [du, dv]}, ...]`, `direction_px` also read), or a dataset
written by `python -m flatten.export`: a LeRobot v3.0 directory or a robomimic HDF5 file,
whose episode `episode` is replayed. Step k of the trial gets the k-th recorded action; once
they are all used the trial ends with stop_reason "replay_end: ...". The source is read
when the policy is built, so a bad one is refused before anything runs. The actions are
pixels: replay a trial under the protocol it ran with (its results.json's `config`; a trial
from before `protocol.view` existed needs `protocol.view=fixed`), or the same pixels land on
the table through another camera pose.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from flatten.perception.segmentation import SegmentParams
from flatten.policies.base import Action, Observation, PolicyBase, TrialStop

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
# The export's action columns, for a dataset that does not name its own.
EXPORT_ACTION_NAMES = ["u", "v", "x", "y", "z", "du", "dv", "dx", "dy"]

Recorded = tuple[tuple[float, float], tuple[float, float]]  # (pixel, direction)


class SourceError(ValueError):
    """What is wrong with a replay source (the message names the file)."""


@dataclass
class ReplayPolicy(PolicyBase):
    source: str = ""
    episode: int = 0
    segment: SegmentParams = field(default_factory=SegmentParams)
    name: str = "replay"
    image_only: ClassVar[bool] = False  # a recording decides

    def __post_init__(self) -> None:
        self.check()
        try:
            self._actions = load_actions(Path(str(self.source)), self.episode)
        except SourceError as err:
            raise ValueError(f"method.params.source: {err}") from None
        self._next = 0

    def check(self) -> None:
        if not isinstance(self.episode, int) or isinstance(self.episode, bool) or self.episode < 0:
            raise ValueError(f"method.params.episode must be a non-negative integer, got {self.episode!r}")
        if not self.source:
            raise ValueError("method.params.source is required: a results.json, a JSON list of actions, "
                             "or a dataset from python -m flatten.export")
        if not Path(str(self.source)).exists():
            raise ValueError(f"method.params.source: {self.source}: not found")

    @property
    def actions(self) -> list[Recorded]:
        return list(self._actions)

    def begin_trial(self, workcell: Any) -> None:
        self._next = 0

    def act(self, obs: Observation, rng: np.random.Generator) -> Action:
        k = self._next
        if k >= len(self._actions):
            raise TrialStop("replay_end", f"all {len(self._actions)} recorded actions replayed")
        self._next += 1
        pixel, direction = self._actions[k]
        return exact_action(pixel, direction, {"source": "replay", "index": k})


def exact_action(pixel: tuple[float, float], direction: tuple[float, float], info: dict[str, Any]) -> Action:
    """An Action that carries `direction` bit for bit when it is already a unit vector:
    Action normalises again, and dividing a recorded unit vector by its norm can move the
    last bit (a replay would then not reproduce the record exactly)."""
    action = Action(pixel=pixel, direction=direction, info=info)
    if np.allclose(action.direction, direction, rtol=0.0, atol=1e-12):
        object.__setattr__(action, "direction", (float(direction[0]), float(direction[1])))
    return action


def load_actions(path: Path, episode: int = 0) -> list[Recorded]:
    """The recorded (pixel, direction) pairs of `path`, in step order."""
    if not path.exists():
        raise SourceError(f"{path}: not found")
    if path.is_dir():
        actions = _from_lerobot(path, episode)
    else:
        try:
            with path.open("rb") as f:
                head = f.read(len(HDF5_SIGNATURE))
        except OSError as err:
            raise SourceError(f"{path}: cannot read it ({err.strerror or err})") from None
        if head == HDF5_SIGNATURE or path.suffix.lower() in (".hdf5", ".h5"):
            actions = _from_hdf5(path, episode)
        else:
            if episode != 0:
                raise SourceError(f"{path}: method.params.episode applies to exported datasets only")
            actions = _from_json(path)
    if not actions:
        raise SourceError(f"{path}: holds no action to replay")
    return actions


def _from_json(path: Path) -> list[Recorded]:
    try:
        data = json.loads(path.read_text())
    except OSError as err:
        raise SourceError(f"{path}: cannot read it ({err.strerror or err})") from None
    except (ValueError, UnicodeDecodeError) as err:
        raise SourceError(f"{path}: not JSON ({err})") from None
    if isinstance(data, dict):  # a trial's results.json
        if not isinstance(data.get("actions"), list):
            raise SourceError(f"{path}: a JSON object without an 'actions' list (not a results.json)")
        data = data["actions"]
    if not isinstance(data, list):
        raise SourceError(f"{path}: expected a list of actions or a results.json, got JSON {type(data).__name__}")
    return [_one(item, i, path) for i, item in enumerate(data)]


def _one(item: Any, i: int, path: Path) -> Recorded:
    if not isinstance(item, dict):
        raise SourceError(f"{path}: action {i} is not an object with 'pixel' and 'direction'")
    direction = item.get("direction", item.get("direction_px"))
    return _checked(item.get("pixel"), direction, i, path)


def _checked(pixel: Any, direction: Any, i: int, path: Path) -> Recorded:
    for key, value in (("pixel", pixel), ("direction", direction)):
        try:
            ok = len(value) == 2 and all(isinstance(x, (int, float, np.floating, np.integer)) and not isinstance(x, bool)
                                         and np.isfinite(x) for x in value)
        except TypeError:
            ok = False
        if not ok:
            raise SourceError(f"{path}: action {i} has no valid {key} (two finite numbers), got {value!r}")
    if float(np.hypot(*np.asarray(direction, float))) == 0.0:
        raise SourceError(f"{path}: action {i} has a zero direction")
    return (float(pixel[0]), float(pixel[1])), (float(direction[0]), float(direction[1]))


def _from_table(action: np.ndarray, names: list[str], where: str, path: Path) -> list[Recorded]:
    missing = [n for n in ("u", "v", "du", "dv") if n not in names]
    if missing:
        raise SourceError(f"{path}: {where} has no action column {missing[0]!r} (columns: {', '.join(names)})")
    if action.ndim != 2 or action.shape[1] != len(names):
        raise SourceError(f"{path}: {where} holds actions of shape {action.shape}, not (n, {len(names)})")
    u, v, du, dv = (names.index(n) for n in ("u", "v", "du", "dv"))
    return [_checked(row[[u, v]].tolist(), row[[du, dv]].tolist(), i, path) for i, row in enumerate(action)]


def _from_hdf5(path: Path, episode: int) -> list[Recorded]:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            demos = sorted(f["data"].keys()) if "data" in f else []
            key = f"data/demo_{episode}"
            if key not in f:
                raise SourceError(f"{path}: no episode {episode} (method.params.episode); it holds "
                                  f"{len(demos)} episode(s)" + (f": {', '.join(demos)}" if demos else ""))
            if "actions" not in f[key]:
                raise SourceError(f"{path}: {key} has no 'actions'")
            action = np.asarray(f[key]["actions"][()], dtype=np.float64)
            names = EXPORT_ACTION_NAMES
            env_args = f["data"].attrs.get("env_args")
            if env_args is not None:
                names = list(json.loads(env_args).get("env_kwargs", {}).get("action_names", names))
    except OSError as err:
        raise SourceError(f"{path}: not a readable HDF5 file ({err})") from None
    return _from_table(action, names, key, path)


def _from_lerobot(path: Path, episode: int) -> list[Recorded]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    info_path = path / "meta" / "info.json"
    try:
        info = json.loads(info_path.read_text())
        names = list(info["features"]["action"]["names"])
    except OSError:
        raise SourceError(f"{path}: a directory without meta/info.json (not a LeRobot dataset)") from None
    except (ValueError, KeyError, TypeError):
        raise SourceError(f"{path}: meta/info.json does not describe an 'action' feature with names") from None
    files = sorted((path / "data").glob("chunk-*/file-*.parquet"))
    if not files:
        raise SourceError(f"{path}: no data/chunk-*/file-*.parquet")
    try:
        table = pa.concat_tables([pq.read_table(p, columns=["episode_index", "frame_index", "action"]) for p in files])
    except (OSError, pa.ArrowException) as err:
        raise SourceError(f"{path}: cannot read its parquet data ({err})") from None
    episodes = table.column("episode_index").to_numpy()
    rows = np.flatnonzero(episodes == episode)
    if rows.size == 0:
        raise SourceError(f"{path}: no episode {episode} (method.params.episode); it holds "
                          f"{len(np.unique(episodes))} episode(s)")
    order = rows[np.argsort(table.column("frame_index").to_numpy()[rows], kind="stable")]
    action = np.array(table.column("action").to_pylist(), dtype=np.float64)[order]
    return _from_table(action, names, f"episode {episode}", path)
