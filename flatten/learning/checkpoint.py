"""A training's output directory: what `method=learned` loads and `flatten.train` resumes.

    config.json     the network (arch, size, directions, width) and the training settings
    datasets.json   the datasets it saw (path, format, content id, episodes, frames) and
                    which episodes were held out for validation
    model.pt        the network's weights after the last step
    last.pt         weights, optimiser state, step and curve rows (to resume)
    curve.csv/.png  the training curve; metrics.json the last validation figures
    val/            validation figures (score maps, the demonstrator's and the net's drags)
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch

from flatten.learning.model import ARCH, NetConfig, RotatedFCN


class CheckpointError(ValueError):
    """A checkpoint directory that cannot be used (the message names it)."""


def read_config(out: Path) -> dict[str, Any]:
    path = out / "config.json"
    if not path.is_file():
        raise CheckpointError(f"{out}: no config.json (not the out= of python -m flatten.train)")
    try:
        config = json.loads(path.read_text())
    except ValueError as err:
        raise CheckpointError(f"{path}: not JSON ({err})") from None
    net = config.get("net") if isinstance(config, dict) else None
    if not isinstance(net, dict) or net.get("arch") != ARCH:
        found = net.get("arch") if isinstance(net, dict) else None
        raise CheckpointError(f"{out}: a checkpoint of architecture {found!r}; this version reads {ARCH!r}")
    return config


def net_config(config: dict[str, Any], where: Path) -> NetConfig:
    try:
        return NetConfig(**config["net"])
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"{where}: its network config does not fit {ARCH} ({err})") from None


def load_weights(net: RotatedFCN, path: Path) -> None:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
        net.load_state_dict(state["model"] if "model" in state else state)
    except FileNotFoundError:
        raise CheckpointError(f"{path}: not found (a training that has not saved yet?)") from None
    except (RuntimeError, KeyError, TypeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise CheckpointError(f"{path}: its weights do not fit {ARCH} as configured ({first[:160]})") from None


def check_checkpoint(out: Path | str) -> dict[str, Any]:
    """The config of the checkpoint directory `out`, checked (it exists, its architecture is
    this version's, its weights file is there), without reading the weights."""
    out = Path(out)
    if not out.is_dir():
        raise CheckpointError(f"{out}: not found; give the out= directory of python -m flatten.train")
    config = read_config(out)
    net_config(config, out)
    return config


def load_network(out: Path | str) -> tuple[RotatedFCN, dict[str, Any]]:
    """The trained network of `out`, in eval mode, and its config."""
    out = Path(out)
    config = check_checkpoint(out)
    net = RotatedFCN(net_config(config, out))
    load_weights(net, out / "model.pt")
    net.eval()
    return net, config


def save_atomic(obj: Any, path: Path) -> None:
    """torch.save to a temporary file, then rename: a killed training leaves the old file."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def write_json(path: Path, data: Any) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)
