"""Episodes as one robomimic-style HDF5 file (needs h5py): data/demo_N/{obs/{image, state,
tool_pose, coverage}, actions, rewards, dones}, the whole cloth's cloth_rewards where an
episode has them, and mask/train listing every demo."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flatten.dataset_columns import ACTION_NAMES, DEFAULT_TASK, REWARD_COLUMNS, STATE_NAMES
from flatten.errors import UsageError
from flatten.export.episodes import Episode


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
