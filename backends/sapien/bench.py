"""Figures for `python -m flatten.bench sim backend=sapien`: the cloth alone, the cloth
with a render per frame, and the arm and cloth coupled through a press-and-drag."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from backends.warp_cloth.bench import bench_cloth
from flatten.operators import CrumpleStyle

from .config import SapienConfig
from .workcell import SapienWorkcell


def bench_sapien(config: SapienConfig, seconds: float = 2.0) -> list[dict[str, Any]]:
    cloth_only = bench_cloth(seconds=seconds, resolution=config.cloth.resolution, device=config.device)
    rows = [{"part": "cloth", "resolution": config.cloth.resolution,
             "sim_s_per_wall_s": round(cloth_only["sim_seconds_per_wall_second"], 3),
             "wall_s_per_sim_s": round(cloth_only["wall_per_sim_second"], 3)}]
    with SapienWorkcell(config, CrumpleStyle(name="bench")) as cell:
        cell.operator_steps.make_flat()
        cell.camera.capture()  # the first frame (its pipelines built), outside the timing
        dt, frames = 1.0 / 30.0, max(1, round(seconds * 30))
        t0 = time.perf_counter()
        for _ in range(frames):
            cell.cloth.step(dt)
            cell.camera.capture()
        wall = time.perf_counter() - t0
        rows.append({"part": "cloth+render", "fps": 30, "sim_s_per_wall_s": round(frames * dt / wall, 3),
                     "render_ms": round(1e3 * (wall / frames - cloth_only["wall_per_sim_second"] * dt), 1)})
        t0 = time.perf_counter()
        result = cell.arm.press_drag(np.array([0.42, 0.03, 0.0]), np.array([1.0, 0.0, 0.0]), 0.08)
        wall = time.perf_counter() - t0
        rows.append({"part": "arm+cloth press_drag", "sim_s": round(result.duration, 2), "wall_s": round(wall, 2),
                     "sim_s_per_wall_s": round(result.duration / wall, 3)})
    return rows
