"""The failure pictures of the study's README: the first rows of a trial's steps.png (the flat
and wrinkled cloth, then the image each of the first ten decisions was made on, with its
overlay), scaled down to a JPEG.

    .venv/bin/python experiments/paper-study/failure_strips.py SWEEP_DIR OUT_DIR METHOD/OPERATOR/TRIAL...

e.g. `multirun/paper/pybullet experiments/paper-study/pybullet/failures proposed/gentle/0`
writes OUT_DIR/proposed_gentle_0.jpg from SWEEP_DIR/proposed/gentle/trial_0/steps.png.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from flatten.errors import UsageError, fail

USAGE = "usage: failure_strips.py SWEEP_DIR OUT_DIR METHOD/OPERATOR/TRIAL..."
TILE = 240  # flatten.run's StepStrip tiles, 6 to a row
ROWS = 2  # flat, wrinkled and steps 1-10
SCALE = 2 / 3
JPEG_QUALITY = 85


def strip(steps_png: Path, out: Path) -> None:
    image = cv2.imread(str(steps_png), cv2.IMREAD_COLOR)
    if image is None:
        raise UsageError(f"cannot read {steps_png}; run the sweep first (each trial writes its steps.png)")
    top = image[: ROWS * TILE]
    small = cv2.resize(top, None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_AREA)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), small, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])


def main(argv: list[str]) -> None:
    if len(argv) < 3:
        raise UsageError(USAGE)
    sweep, out_dir = Path(argv[0]), Path(argv[1])
    for spec in argv[2:]:
        parts = spec.split("/")
        if len(parts) != 3 or not parts[2].isdigit():
            raise UsageError(f"{spec!r} is not METHOD/OPERATOR/TRIAL (e.g. proposed/gentle/0); {USAGE}")
        method, operator, trial = parts
        strip(sweep / method / operator / f"trial_{trial}" / "steps.png", out_dir / f"{method}_{operator}_{trial}.jpg")
        print(out_dir / f"{method}_{operator}_{trial}.jpg")


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except UsageError as err:
        fail(str(err))
