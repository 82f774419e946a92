"""Where SAPIEN's towel step goes, kernel by kernel (one core):

    taskset -c 0 .venv/bin/python experiments/speed/cloth_kernels.py [steps=400]

The Warp cloth of the SAPIEN workcell (40 x 40, the towel's parameters) lies flat; the ball
presses it for 0.2 s and drags it at 5 cm/s, in 1/500 s steps as the arm's loop calls it.
The step's captured graph is turned off so that each launch can be timed (Python's share of a
launch is in these figures, the graph's replay is not: compare the kernels with each other).
Prints one line a kernel: seconds, share, calls.
"""

from __future__ import annotations

import collections
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import warp as wp  # noqa: E402

from backends.warp_cloth.cloth import WarpCloth  # noqa: E402
from backends.warp_cloth.params import ClothParams, Finger  # noqa: E402
from flatten.cloth import ClothSpec  # noqa: E402


def main(steps: int = 400) -> None:
    wp.config.quiet = True
    cloth = WarpCloth(ClothParams.from_spec(ClothSpec(), resolution=40), device="cpu")
    cloth.reset_flat()
    cloth._capture = lambda n_sub: None  # type: ignore[method-assign]  # plain launches, each timed
    seconds: dict[str, float] = collections.defaultdict(float)
    calls: collections.Counter[str] = collections.Counter()
    launch = wp.launch

    def timed_launch(kernel, *args, **kwargs):
        t0 = time.perf_counter()
        launch(kernel, *args, **kwargs)
        wp.synchronize()
        seconds[kernel.key] += time.perf_counter() - t0
        calls[kernel.key] += 1

    wp.launch = timed_launch
    dt, radius = 1 / 500, 0.0125
    ball = np.array([0.5, 0.05, radius + 0.004])
    t0 = time.perf_counter()
    for k in range(steps):
        velocity = np.array([0.0, 0.0, -0.01]) if k < 100 else np.array([0.05, 0.0, 0.0])
        cloth.step(dt, Finger(ball.copy(), radius, velocity))
        ball = ball + velocity * dt
    wall = time.perf_counter() - t0
    wp.launch = launch
    total = sum(seconds.values())
    print(f"{steps} steps of {dt * 1000:.0f} ms: {wall:.2f} s wall, {total:.2f} s in kernels "
          f"(substep {cloth.params.substep_dt * 1000:.3f} ms, {cloth.params.iterations} iteration(s))")
    for name, s in sorted(seconds.items(), key=lambda item: -item[1]):
        print(f"{name:24s} {s:6.2f} s {100 * s / total:5.1f} % {calls[name]:6d} calls")


if __name__ == "__main__":
    options = dict(arg.split("=", 1) for arg in sys.argv[1:])
    main(int(options.get("steps", 400)))
