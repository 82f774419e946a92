"""Recordings into episodes: every `trial.mcap` becomes one, a frame per decision (the image
the policy looked at, the state then, the press-and-drag it chose, the change of R it brought).

A truncated MCAP (a killed trial) contributes its finished steps, with a warning; a trial
without any action is left out, with a warning, and so is one with fewer than `min_frames`
decisions.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flatten.dataset_columns import ACTION_NAMES, STATE_NAMES
from flatten.record import McapLog, decode_jpeg, read_mcap


@dataclass
class Episode:
    source: Path | str  # where it came from (written as str)
    images: list[np.ndarray]
    state: np.ndarray  # (n, 9): STATE_NAMES
    action: np.ndarray  # (n, 9): ACTION_NAMES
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
