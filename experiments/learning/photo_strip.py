"""The learned policy's choice on real photographs: one overlay tile per photograph.

    python experiments/learning/photo_strip.py CHECKPOINT OUT.png

Reads photographs from ../shared/real-cloth (skips cleanly without it), runs
`method=learned` on each as `flatten.perceive` does (the default segmentation) and writes
the overlays side by side, each labelled with its source.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from flatten.cli.perceive import read_rgb
from flatten.overlay import draw_overlay
from flatten.perception import NoClothError
from flatten.perception.segmentation import SegmentParams, segment_cloth
from flatten.policies.base import Observation
from flatten.policies.registry import make_policy

REAL = Path(__file__).resolve().parents[3] / "shared" / "real-cloth"
PHOTOS = ["towel-on-table/test_step_0_rgb.png", "towel-on-table/test_step_2_rgb.png", "clopema/cloC01158.png",
          "trtm/larger_square_000003.real_color.png", "trtm/larger_square_000006.real_color.png"]


def main(checkpoint: str, out: str, tile: int = 240) -> None:
    if not REAL.is_dir():
        print(f"no {REAL}; nothing to draw", file=sys.stderr)
        return
    policy = make_policy("learned", checkpoint=checkpoint)
    tiles = []
    for name in PHOTOS:
        path = REAL / name
        if not path.is_file():
            continue
        rgb = read_rgb(path)
        mask = segment_cloth(rgb, SegmentParams())
        try:
            action = policy.act(Observation(rgb=rgb, mask=mask), np.random.default_rng(0))
        except NoClothError:
            continue
        img = draw_overlay(rgb, action)
        h, w = img.shape[:2]
        img = cv2.resize(img, (tile, int(round(tile * h / w))), interpolation=cv2.INTER_AREA)
        img = np.pad(img, ((0, tile - img.shape[0]), (0, 0), (0, 0))) if img.shape[0] < tile else img[:tile]
        cv2.putText(img, name.split("/")[0], (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(img)
    if tiles:
        cv2.imwrite(out, np.hstack(tiles)[..., ::-1])
        print(f"{len(tiles)} photographs -> {out}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
