"""`python -m flatten.train DATASET [DATASET ...] out=DIR [steps=1000] [batch=8] [lr=0.001] [seed=0]
[val_fraction=0.2] [size=64] [directions=8] [width=16] [augment=true] [eval_every=50] [save_every=100]
[objective=bc|value] [reward=camera|cloth] [threads=1] [overwrite=false]`

Trains the image-only policy of `method=learned` (`flatten/learning/model.py`) on datasets of
`python -m flatten.export` (LeRobot v3.0 directories or robomimic HDF5 files): each frame's
image, with the cloth mask the policy computes itself, and the press point and drag direction
chosen on it. objective=bc (default) clones the demonstrator's choice; objective=value learns
the change of R each drag brought, from any method's trials (`flatten/learning/training.py`):
the camera's (reward=camera, the dataset's next.reward) or, from simulated trials, the whole
cloth's (reward=cloth, next.cloth_reward), which does not count a cloth sliding out of the view
as a loss.
Whole episodes are held out for validation.
`out=DIR` receives the checkpoint (see `flatten/learning/checkpoint.py`); run the same command
again with a larger `steps=` to go on from its last save (a finished run is not redone, nor its
files rewritten; config.json keeps the first run's commit and lists each resumption's).
Prints one JSON line at the end; mistakes are one line on stderr, exit code 2.
"""

from __future__ import annotations

import csv
import json
import shutil
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from flatten.cli.args import exit_with_help, help_requested, parse_overrides
from flatten.errors import UsageError, fail

if TYPE_CHECKING:  # (torch is imported when training starts: a usage error needs none)
    from flatten.learning.data import Samples
    from flatten.learning.model import NetConfig
    from flatten.learning.training import TrainSettings

USAGE = ("usage: python -m flatten.train DATASET [DATASET ...] out=DIR [steps=N] [batch=8] [lr=0.001] [seed=0] "
         "[val_fraction=0.2] [size=64] [directions=8] [width=16] [augment=true] [objective=bc|value] [reward=camera|cloth] "
         "[threads=1] [overwrite=false]")
TRAIN_KEYS = ("steps", "batch", "lr", "seed", "val_fraction", "eval_every", "save_every", "augment", "objective",
              "reward")
NET_KEYS = ("size", "directions", "width")


def _int(options: dict[str, Any], key: str, default: int) -> int:
    v = options.get(key, default)
    if not isinstance(v, int) or isinstance(v, bool):
        raise UsageError(f"{key} must be an integer, got {v!r}")
    return v


def parse(argv: list[str]) -> tuple[list[Path], Path, dict[str, Any], dict[str, Any], int, bool]:
    positional, options = parse_overrides(argv)
    unknown = sorted(set(options) - {"out", "threads", "overwrite", *TRAIN_KEYS, *NET_KEYS})
    if unknown:
        raise UsageError(f"unknown option {unknown[0]}; {USAGE}")
    if not positional or not options.get("out"):
        raise UsageError(USAGE)
    for key in ("overwrite", "augment"):
        if key in options and not isinstance(options[key], bool):
            raise UsageError(f"{key} must be true or false, got {options[key]!r}")
    train = {k: options[k] for k in TRAIN_KEYS if k in options}
    for key in ("lr", "val_fraction"):
        if key in train:
            if isinstance(train[key], bool) or not isinstance(train[key], (int, float)):
                raise UsageError(f"{key} must be a number, got {train[key]!r}")
            train[key] = float(train[key])
    net = {k: _int(options, k, 0) for k in NET_KEYS if k in options}
    threads = _int(options, "threads", 1)
    if threads < 1:
        raise UsageError(f"threads must be positive, got {threads}")
    return [Path(p) for p in positional], Path(str(options["out"])), train, net, threads, bool(options.get("overwrite", False))


def main(argv: list[str]) -> dict[str, Any]:
    datasets, out, train_opts, net_opts, threads, overwrite = parse(argv)
    for d in datasets:
        if not d.exists():
            raise UsageError(f"dataset {d} not found; give a LeRobot directory or an HDF5 file from python -m flatten.export")
    try:
        import torch
    except ImportError:
        raise UsageError("python -m flatten.train needs PyTorch: pip install -e '.[learn]'") from None
    from flatten.learning import checkpoint as ckpt
    from flatten.learning.data import REWARDS, DatasetError, load_samples
    from flatten.learning.model import NetConfig
    from flatten.learning.training import TrainSettings

    torch.set_num_threads(threads)
    try:  # the options' own checks first (a bad value is named before out= is looked at)
        NetConfig(**net_opts)
        TrainSettings(**train_opts)
    except (TypeError, ValueError) as err:
        raise UsageError(str(err)) from None
    if out.exists() and (out / "config.json").exists() and overwrite:
        shutil.rmtree(out)
    resuming = (out / "config.json").exists()
    if out.exists() and not resuming and (out.is_file() or any(out.iterdir())):
        raise UsageError(f"{out} exists and holds no training; choose another out= or pass overwrite=true")
    try:
        if resuming:  # the stored settings, less what may change on resuming: steps, how often to save
            stored = ckpt.read_config(out)
            net_cfg = ckpt.net_config(stored, out)
            asked = NetConfig(**(net_cfg.as_dict() | net_opts))
            if asked != net_cfg:
                diff = ", ".join(f"{k}={v}" for k, v in net_opts.items() if getattr(net_cfg, k) != v)
                raise UsageError(f"{out} holds a training of another network ({diff} asked, "
                                 f"{', '.join(f'{k}={getattr(net_cfg, k)}' for k in NET_KEYS)} stored); "
                                 "choose another out= or pass overwrite=true")
            # (a setting newer than the stored run has its default there)
            fixed = {k: v for k, v in asdict(TrainSettings(**stored["train"])).items()
                     if k not in ("steps", "eval_every", "save_every")}
            clash = sorted(k for k, v in train_opts.items() if k in fixed and fixed[k] != v)
            if clash:
                raise UsageError(f"{out} was trained with {clash[0]}={fixed[clash[0]]}, not {train_opts[clash[0]]}; "
                                 "choose another out= or pass overwrite=true")
            settings = TrainSettings(**(stored["train"] | train_opts))
        else:
            net_cfg = NetConfig(**net_opts)
            settings = TrainSettings(**train_opts)
    except (TypeError, ValueError) as err:
        if isinstance(err, UsageError):
            raise
        raise UsageError(str(err)) from None
    t0 = time.perf_counter()
    try:
        samples = load_samples(datasets, net_cfg.size, reward=settings.reward)
    except DatasetError as err:
        raise UsageError(str(err)) from None
    unmeasured = int((~np.isfinite(samples.rewards)).sum())
    if settings.objective == "value" and unmeasured:
        column = REWARDS[settings.reward][0]
        fix = ("export simulated trials with python -m flatten.export (a real cell's have no whole-cloth R), "
               "or use reward=camera") if settings.reward == "cloth" else \
            "export the trials with python -m flatten.export, or use objective=bc"
        raise UsageError(f"{unmeasured} of {len(samples)} frames have no {column} (the change of R reward="
                         f"{settings.reward} learns from); {fix}")
    load_s = time.perf_counter() - t0
    seen = [{k: v for k, v in d.items()} for d in samples.datasets]
    if resuming:
        before = json.loads((out / "datasets.json").read_text())["datasets"]
        if [d["id"] for d in before] != [d["id"] for d in seen]:
            raise UsageError(f"{out} was trained on other data ({', '.join(d['path'] for d in before)}); "
                             "choose another out= or pass overwrite=true")
    print(f"train: {len(samples)} frames of {len(samples.episodes)} episodes from {len(datasets)} dataset(s) "
          f"({load_s:.1f} s)", file=sys.stderr, flush=True)
    return run(samples, out, net_cfg, settings, resuming, threads)


def run(samples: Samples, out: Path, net_cfg: NetConfig, settings: TrainSettings, resuming: bool,
        threads: int) -> dict[str, Any]:
    """Train from scratch, or on from `out`'s last save, up to `settings.steps`; write the checkpoint."""
    import torch
    from tqdm import tqdm

    from flatten.learning import checkpoint as ckpt
    from flatten.learning.figures import plot_curve, validation_strip
    from flatten.learning.model import RotatedFCN
    from flatten.learning.training import CURVE_FIGURES, split_episodes, train_step, validate
    from flatten.provenance import provenance

    train_rows, val_rows = split_episodes(samples, settings.val_fraction, settings.seed)
    out.mkdir(parents=True, exist_ok=True)
    net = RotatedFCN(net_cfg)
    net.init_weights(torch.Generator().manual_seed(settings.seed))
    opt = torch.optim.Adam(net.parameters(), lr=settings.lr)
    step, rows = 0, []
    if resuming and (out / "last.pt").exists():
        ckpt.load_weights(net, out / "last.pt")
        state = torch.load(out / "last.pt", map_location="cpu", weights_only=True)
        opt.load_state_dict(state["optimizer"])
        step, rows = int(state["step"]), list(state["curve"])
    if step >= settings.steps and (out / "metrics.json").exists():  # done: leave its files as they are
        return {"out": str(out), **json.loads((out / "metrics.json").read_text()), "skipped": "complete"}
    config = {"net": net_cfg.as_dict(), "train": asdict(settings), "threads": threads, "provenance": provenance()}
    if resuming:  # the first run's commit stays; each resumption adds its own
        before = ckpt.read_config(out)
        config["provenance"] = before.get("provenance")
        config["resumed"] = before.get("resumed", []) + [{"from_step": step, "provenance": provenance()}]
    ckpt.write_json(out / "config.json", config)
    held = sorted({int(samples.episode[i]) for i in val_rows})
    ckpt.write_json(out / "datasets.json", {"datasets": samples.datasets, "episodes": [
        ep | {"split": "val" if k in held else "train"} for k, ep in enumerate(samples.episodes)]})
    t0 = time.perf_counter()
    figures = CURVE_FIGURES[settings.objective]
    window: list[float] = []
    bar = tqdm(total=settings.steps, initial=min(step, settings.steps), desc="train", unit="step", mininterval=1.0,
               file=sys.stderr, dynamic_ncols=True)
    while step < settings.steps:
        window.append(train_step(net, opt, samples, train_rows, settings, step))
        step += 1
        bar.update(1)
        if step % settings.eval_every == 0 or step == settings.steps:
            val = validate(net, samples, val_rows, settings)
            rows.append({"step": step, "train_loss": float(sum(window) / len(window))} |
                        (val.row() if val else dict.fromkeys(["val_loss", *figures])))
            window = []
            bar.set_postfix(loss=f"{rows[-1]['train_loss']:.3f}", val=f"{rows[-1]['val_loss'] or float('nan'):.3f}")
        if step % settings.save_every == 0 or step == settings.steps:
            ckpt.save_atomic({"model": net.state_dict(), "optimizer": opt.state_dict(), "step": step, "curve": rows},
                             out / "last.pt")
    bar.close()
    train_s = time.perf_counter() - t0
    ckpt.save_atomic({"model": net.state_dict()}, out / "model.pt")
    with (out / "curve.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["step", "train_loss", "val_loss", *figures])
        writer.writeheader()
        writer.writerows(rows)
    if rows:
        plot_curve(rows, out / "curve.png", settings.objective)
    val = validate(net, samples, val_rows, settings)
    metrics: dict[str, Any] = {"step": step, "train_frames": int(len(train_rows)), "val_frames": int(len(val_rows)),
                               "train_wall_s_this_run": round(train_s, 1)}
    if val is not None:
        metrics |= {k: round(v, 4) if np.isfinite(v) else None for k, v in val.row().items()}
        metrics |= {k: round(v, 2) for k, v in val.chance.items()}
        (out / "val").mkdir(exist_ok=True)
        validation_strip(samples, val_rows, val.choices, val.score_maps, net_cfg.directions, out / "val" / "choices.png")
    ckpt.write_json(out / "metrics.json", metrics)
    return {"out": str(out), **metrics}


def command() -> None:
    """`python -m flatten.train`: the result as JSON on stdout, a user's mistake as one line."""
    if help_requested(sys.argv[1:]):
        exit_with_help(__doc__)
    try:
        print(json.dumps(main(sys.argv[1:])), flush=True)
    except UsageError as err:
        fail(str(err))
    except KeyboardInterrupt:
        fail("interrupted; run the same command again to go on from the last save", code=130)


if __name__ == "__main__":
    command()
