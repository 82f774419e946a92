"""`python -m flatten.perceive IMAGE [out=overlay.png] [method=proposed] [seed=0]
[gabor.KEY=VALUE ...] [segment.KEY=VALUE ...] [method.params.KEY=VALUE ...]`

(`method=learned method.params.checkpoint=DIR`: a policy trained by `python -m flatten.train`.)

Runs the perception and one policy decision on a top-down image, prints one JSON line
(coverage, centre of mass, operation point, direction, timing) and writes an overlay PNG.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from flatten.checked_dataclass import dataclass_from
from flatten.cli.args import exit_with_help, help_requested, parse_overrides, take_group
from flatten.errors import UsageError, fail
from flatten.overlay import draw_overlay
from flatten.perception import NoClothError, center_of_mass
from flatten.perception.gabor import GaborParams
from flatten.perception.segmentation import SegmentParams, coverage_of, segment_cloth
from flatten.policies.base import Observation
from flatten.policies.registry import image_policy_names, make_policy, policy_names

USAGE = ("usage: python -m flatten.perceive IMAGE [out=overlay.png] [method=proposed] [seed=0] [gabor.KEY=V] [segment.KEY=V] "
         "[method.params.KEY=V]")


def read_rgb(path: Path) -> np.ndarray:
    if not path.is_file():
        raise UsageError(f"image {str(path)!r} not found; give the path of a PNG or JPEG file")
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise UsageError(f"cannot read {str(path)!r} as an image; give a PNG or JPEG file")
    return np.ascontiguousarray(bgr[..., ::-1])


def main(argv: list[str]) -> dict:
    positional, overrides = parse_overrides(argv)
    if len(positional) != 1:
        raise UsageError(USAGE)
    gabor = dataclass_from(GaborParams, take_group(overrides, "gabor"), "gabor")
    segment = dataclass_from(SegmentParams, take_group(overrides, "segment"), "segment")
    method_params = take_group(overrides, "method.params")  # e.g. method.params.checkpoint=DIR for method=learned
    out = Path(str(overrides.pop("out", "overlay.png")))
    method = str(overrides.pop("method", "proposed"))
    seed = overrides.pop("seed", 0)
    if overrides:
        raise UsageError(f"unknown key {sorted(overrides)[0]}; {USAGE}")
    image_methods = image_policy_names()
    if method not in image_methods:
        hint = " (it needs a trial: python -m flatten.run)" if method in policy_names() else ""
        raise UsageError(f"method {method!r} cannot decide from an image alone{hint}; choose one of: "
                         f"{', '.join(image_methods)}")
    if not isinstance(seed, int):
        raise UsageError(f"seed must be an integer, got {seed!r}")
    params = {"segment": segment} | ({"gabor": gabor} if method == "proposed" else {}) | method_params
    try:
        policy = make_policy(method, **params)
    except ValueError as err:  # its parameters' own checks (a missing checkpoint of method=learned)
        raise UsageError(str(err)) from None

    rgb = read_rgb(Path(positional[0]))
    t0 = time.perf_counter()
    mask = segment_cloth(rgb, segment)
    t1 = time.perf_counter()
    action = policy.act(Observation(rgb=rgb, mask=mask), np.random.default_rng(seed))
    t2 = time.perf_counter()
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), draw_overlay(rgb, action)[..., ::-1])
    return {
        "image": positional[0],
        "method": method,
        "coverage": round(coverage_of(mask), 6),
        "com": [round(c, 2) for c in center_of_mass(mask)],
        "pixel": [round(c, 2) for c in action.pixel],
        "direction": [round(c, 6) for c in action.direction],
        "fallback": action.info.get("fallback"),
        "timing_ms": {"segment": round(1e3 * (t1 - t0), 2), "policy": round(1e3 * (t2 - t1), 2)},
        "overlay": str(out),
    }


def command() -> None:
    """`python -m flatten.perceive`: the result as JSON on stdout, a user's mistake as one line."""
    if help_requested(sys.argv[1:]):
        exit_with_help(__doc__)
    try:
        print(json.dumps(main(sys.argv[1:])))
    except (UsageError, NoClothError) as err:
        fail(str(err))


if __name__ == "__main__":
    command()
