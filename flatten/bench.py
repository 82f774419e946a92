"""`python -m flatten.bench perception [frames=50] [gabor.KEY=V ...]` (one-off calls, a kept detector)
`python -m flatten.bench sim [backend=sapien] [seconds=2] [trial=true] [HYDRA OVERRIDES ...]`
`python -m flatten.bench methods [backend=sapien] [methods=oracle,random] [trials=3] [first_trial=0] [HYDRA OVERRIDES ...]`
`python -m flatten.bench trial [backend=sapien] [HYDRA OVERRIDES ...]`
`python -m flatten.bench reach [backend=sapien] [HYDRA OVERRIDES ...]`
`python -m flatten.bench wrinkles [backend=sapien] [operators=gentle,moderate,heavy] [trials=5] [first_trial=0]
[out=DIR] [HYDRA OVERRIDES ...]`

Prints one JSON line per figure. Runs on one core (the process is pinned to one CPU, and
OpenCV and the FFTs are single-threaded) so that the figures compare across machines.
"""

from __future__ import annotations

import os

# One core means one thread: a BLAS pool of several threads pinned to one CPU thrashes
# (2-3x slower here). Set before numpy is imported.
os.environ.update({k: os.environ.get(k, "1") for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")})

import json  # noqa: E402
import sys
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from flatten.cli import UsageError, dataclass_from, fail, parse_overrides, take_group
from flatten.perception import WrinkleDetector
from flatten.perception.gabor import GaborParams
from flatten.perception.segmentation import SegmentParams, segment_cloth
from flatten.synthetic import example_scene, render


def _timings_ms(fn: Callable[[], Any], repeats: int) -> dict[str, float]:
    fn()  # warm-up: builds the filter bank, touches caches
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - t0))
    return {
        "median_ms": round(float(np.median(times)), 3),
        "p90_ms": round(float(np.percentile(times, 90)), 3),
        "frames": repeats,
    }


def bench_perception(frames: int = 50, reference_frames: int = 3, gabor: GaborParams | None = None) -> list[dict]:
    """Milliseconds per 720x720 frame. `segment`, `wrinkle_map` and `image->action` are the
    one-off calls a user writes (`segment_cloth(rgb)`, `wrinkle_map(rgb, gabor)`, a fresh
    `make_policy("proposed").act(Observation(rgb=rgb), rng)`: segmentation, wrinkle map and
    the proposed method's choice); `fast` and `fast+segment` reuse one `WrinkleDetector`.
    On the synthetic example scene and, when ../shared/real-cloth is there, on two real
    photographs (the segmentation's cost depends on the image): a TRTM shirt on a masked
    background, 720x720, and the CloPeMa polo shirt on a wooden floor, 1280x1024 resized."""
    from pathlib import Path

    from flatten.perception import wrinkle_map
    from flatten.policies import Observation, make_policy

    cv2.setNumThreads(1)
    gabor = gabor or GaborParams()
    frames_in = {"synthetic": render(example_scene(), np.random.default_rng(0)).rgb}
    real = Path(__file__).resolve().parents[2] / "shared" / "real-cloth"
    for name in ("trtm/shirt_000000.real_color.png", "clopema/cloC01158.png"):
        bgr = cv2.imread(str(real / name), cv2.IMREAD_COLOR) if (real / name).is_file() else None
        if bgr is not None:  # (absent photographs are skipped)
            bgr = cv2.resize(bgr, (720, 720), interpolation=cv2.INTER_AREA) if bgr.shape[:2] != (720, 720) else bgr
            frames_in[name] = np.ascontiguousarray(bgr[..., ::-1])
    rows: list[dict[str, Any]] = []
    for source, rgb in frames_in.items():
        detector = WrinkleDetector(gabor, SegmentParams())
        mask = segment_cloth(rgb)

        def image_to_action(rgb=rgb):
            return make_policy("proposed", gabor=gabor).act(Observation(rgb=rgb), np.random.default_rng(0))

        common = {"bench": "perception", "image": "720x720", "frame": source, "n_orientations": gabor.n_orientations}
        rows += [
            common | {"path": "segment"} | _timings_ms(partial(segment_cloth, rgb), frames),
            common | {"path": "wrinkle_map"} | _timings_ms(partial(wrinkle_map, rgb, gabor), frames),
            common | {"path": "image->action"} | _timings_ms(image_to_action, frames),
            common | {"path": "fast"} | _timings_ms(partial(detector, rgb, mask), frames),
            common | {"path": "fast+segment"} | _timings_ms(partial(detector, rgb), frames),
        ]
        if source == "synthetic":
            fast = rows[-2]["median_ms"]
            ref = _timings_ms(partial(detector, rgb, mask, reference=True), reference_frames)
            rows += [common | {"path": "reference"} | ref,
                     common | {"path": "reference/fast", "ratio": round(ref["median_ms"] / fast, 1)}]
    return rows


def pin_to_one_core() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def bench_sim(argv: list[str]):
    """Backend figures, then one protocol=quick trial timed end to end."""
    from backends.registry import bench_backend
    from flatten.config import compose_trial
    from flatten.run import run_job

    options = dict(arg.split("=", 1) for arg in argv if arg.split("=", 1)[0] in ("seconds", "trial"))
    hydra_args = [arg for arg in argv if arg.split("=", 1)[0] not in ("seconds", "trial")]
    try:
        seconds = float(options.get("seconds", 2.0))
    except ValueError:
        raise UsageError(f"seconds must be a number, got {options['seconds']!r}") from None
    cfg, spec = compose_trial(["protocol=quick", *hydra_args])
    common = {"bench": "sim", "backend": spec.backend}
    for row in bench_backend(spec.backend, spec.backend_config, seconds):
        yield common | row
    if options.get("trial", "true").lower() in ("1", "true", "yes"):
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            record = run_job(cfg, Path(out))
            wall = time.perf_counter() - t0
        per_step = record["wall_time_s"] / max(1, record["steps"] + 1)  # +1: flat + wrinkling
        yield common | {
            "part": "protocol=quick trial", "method": spec.method, "operator": spec.operator.name,
            "steps": record["steps"], "wall_s": round(wall, 1), "procedure_wall_s": round(record["wall_time_s"], 1),
            "paper_trial_estimate_s": round(wall - record["wall_time_s"] + 21 * per_step, 1),
        }


def main(argv: list[str]):
    positional, overrides = parse_overrides(argv)
    pin_to_one_core()
    if positional[:1] == ["sim"]:
        return bench_sim(argv[1:])
    if positional[:1] == ["methods"]:
        from flatten.method_bench import bench_methods

        return bench_methods(argv[1:])
    if positional[:1] == ["trial"]:
        from flatten.trial_bench import bench_trial

        return bench_trial(argv[1:])
    if positional[:1] == ["reach"]:
        from flatten.reach_bench import bench_reach

        return bench_reach(argv[1:])
    if positional[:1] == ["wrinkles"]:
        from flatten.wrinkle_bench import bench_wrinkles

        return bench_wrinkles(argv[1:])
    if positional != ["perception"]:
        raise UsageError("usage: python -m flatten.bench perception|sim|trial|methods|reach|wrinkles [KEY=VALUE ...]")
    gabor = dataclass_from(GaborParams, take_group(overrides, "gabor"), "gabor")
    frames = overrides.pop("frames", 50)
    if overrides:
        raise UsageError(f"unknown key {sorted(overrides)[0]} for the perception benchmark")
    if not isinstance(frames, int) or frames < 1:
        raise UsageError(f"frames must be a positive integer, got {frames!r}")
    return bench_perception(frames=frames, gabor=gabor)


if __name__ == "__main__":
    try:
        for row in main(sys.argv[1:]):
            print(json.dumps(row), flush=True)
    except UsageError as err:
        fail(str(err))
    except KeyboardInterrupt:
        fail("interrupted", code=130)
