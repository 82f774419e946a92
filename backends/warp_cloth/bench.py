"""How fast the Warp cloth runs: a 40 x 40 cloth pressed and dragged by the ball."""

from __future__ import annotations

import time

import numpy as np

from flatten.cloth import ClothSpec

from .cloth import WarpCloth
from .params import ClothParams, Finger


def bench_cloth(seconds: float = 2.0, resolution: int = 40, device: str = "cpu", **solver) -> dict:
    """Time a 40x40 cloth pressed and dragged by the ball at the workcell's 60 Hz step;
    `solver`: the engine's own settings (bending, substep_dt, iterations), its defaults where not given."""
    cloth = WarpCloth(ClothParams.from_spec(ClothSpec(), resolution=resolution, **solver), device=device)
    cloth.reset_flat()
    dt = 1.0 / 60.0
    r = 0.012
    cloth.step(dt)  # compile / load kernels and capture the graph outside the timing
    t0 = time.perf_counter()
    steps = max(1, round(seconds / dt))
    press = max(1, steps // 5)
    c = np.array([0.0, 0.1, r + 0.021])
    for s in range(steps):
        # a fifth of the time pressing down, then dragging at 5 cm/s (pinch, layering, tethers on)
        vel = np.array([0.0, 0.0, -0.02 / (press * dt)]) if s < press else np.array([0.0, 0.05, 0.0])
        f = Finger(c.copy(), r, vel)
        c = c + vel * dt
        cloth.step(dt, f)
    wall = time.perf_counter() - t0
    sim = steps * dt
    return {"resolution": resolution, "device": cloth.device, "sim_seconds": sim, "wall_seconds": wall,
            "wall_per_sim_second": wall / sim, "sim_seconds_per_wall_second": sim / wall,
            "substeps_per_sim_second": 1.0 / cloth.params.substep_dt, "iterations": cloth.params.iterations,
            "bending": cloth.params.bending, "health": cloth.health()}
