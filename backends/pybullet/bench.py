"""Figures for `python -m flatten.bench sim backend=pybullet` (one core; wall and CPU seconds
both, as other jobs on the core inflate the wall figures):

- cloth: the cloth alone, pinched and dragged at 5 cm/s, every step simulated;
- render: one 720x720 TinyRenderer capture at the observe pose;
- arm+cloth press_drag: one press-and-drag of 0.08 m on the flat cloth, approach to return.

A trial's figures are the framework's, not the backend's: `flatten.bench` runs a
protocol=quick trial through `flatten.run` after these, and `python -m flatten.bench trial`
says where a paper trial's time goes by stage, on every backend alike.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flatten.operators import CrumpleStyle

from .cloth import bench_cloth
from .config import PyBulletConfig
from .workcell import PyBulletWorkcell


@dataclass
class Clock:
    """Wall and CPU seconds since it was made (or since `lap`)."""

    wall0: float = field(default_factory=time.perf_counter)
    cpu0: float = field(default_factory=time.process_time)

    def read(self) -> tuple[float, float]:
        return time.perf_counter() - self.wall0, time.process_time() - self.cpu0


def bench_render(cell: PyBulletWorkcell, frames: int = 5) -> dict[str, Any]:
    cell.operator_steps.make_flat()
    cell.observe()
    clock = Clock()
    for _ in range(frames):
        cell.camera.capture()
    wall, cpu = clock.read()
    sc = cell.scene.config
    return {"part": "render", "image": f"{sc.width}x{sc.height}", "shadows": sc.shadows,
            "render_ms": round(1e3 * wall / frames, 1), "render_cpu_ms": round(1e3 * cpu / frames, 1)}


def bench_press_drag(cell: PyBulletWorkcell, distance: float = 0.08) -> dict[str, Any]:
    cell.operator_steps.make_flat()
    cell.observe()
    steps0 = cell.cloth.steps
    clock = Clock()
    result = cell.arm.press_drag(np.array([0.42, 0.03, 0.0]), np.array([1.0, 0.0, 0.0]), distance)
    wall, cpu = clock.read()
    return {"part": "arm+cloth press_drag", "distance_m": distance, "sim_s": round(result.duration, 2),
            "cloth_sim_s": round((cell.cloth.steps - steps0) * cell.cloth.params.dt, 2),
            "wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "sim_s_per_wall_s": round(result.duration / wall, 3)}


def bench_pybullet(config: PyBulletConfig, seconds: float = 2.0) -> list[dict[str, Any]]:
    """One dict per figure."""
    res = config.cloth.resolution
    cloth_only = bench_cloth(seconds=seconds, params=config.cloth)
    rows = [{"part": "cloth", "resolution": res, "sim_s_per_wall_s": cloth_only["sim_seconds_per_wall_second"],
             "wall_s_per_sim_s": round(1.0 / cloth_only["sim_seconds_per_wall_second"], 2),
             "cpu_s_per_sim_s": cloth_only["cpu_seconds_per_sim_second"]}]
    with PyBulletWorkcell(config, CrumpleStyle(name="bench")) as cell:
        rows.append(bench_render(cell))
        rows.append(bench_press_drag(cell))
    return rows
