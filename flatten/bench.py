"""`python -m flatten.bench perception [frames=50] [gabor.KEY=V ...]`

Prints one JSON line per figure. Runs on one core (OpenCV and the FFTs single-threaded)
so that the figures are comparable across machines of different sizes.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any, Callable

import cv2
import numpy as np

from flatten.cli import UsageError, dataclass_from, fail, parse_overrides, take_group
from flatten.gabor import GaborParams
from flatten.perception import WrinkleDetector
from flatten.segmentation import SegmentParams, segment_cloth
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
    cv2.setNumThreads(1)
    gabor = gabor or GaborParams()
    image = render(example_scene(), np.random.default_rng(0))
    detector = WrinkleDetector(gabor, SegmentParams())
    mask = segment_cloth(image.rgb)
    common = {"bench": "perception", "image": "720x720", "n_orientations": gabor.n_orientations}
    rows = [
        common | {"path": "segment"} | _timings_ms(lambda: segment_cloth(image.rgb), frames),
        common | {"path": "fast"} | _timings_ms(lambda: detector(image.rgb, mask), frames),
        common | {"path": "fast+segment"} | _timings_ms(lambda: detector(image.rgb), frames),
        common | {"path": "reference"} | _timings_ms(lambda: detector(image.rgb, mask, reference=True), reference_frames),
    ]
    fast, ref = rows[1]["median_ms"], rows[3]["median_ms"]
    rows.append(common | {"path": "reference/fast", "ratio": round(ref / fast, 1)})
    return rows


def main(argv: list[str]) -> list[dict]:
    positional, overrides = parse_overrides(argv)
    if positional != ["perception"]:
        raise UsageError("usage: python -m flatten.bench perception [frames=50] [gabor.KEY=V ...]")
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
