"""Milliseconds a frame for the perception: the one-off calls (segment_cloth, wrinkle_map,
image to action) against a kept WrinkleDetector and the per-block reference, on one core."""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial
from typing import Any

import cv2
import numpy as np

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
    from flatten.policies.base import Observation
    from flatten.policies.registry import make_policy

    cv2.setNumThreads(1)
    gabor = gabor or GaborParams()
    frames_in = {"synthetic": render(example_scene(), np.random.default_rng(0)).rgb}
    real = Path(__file__).resolve().parents[3] / "shared" / "real-cloth"  # (the repository's ../shared)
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
