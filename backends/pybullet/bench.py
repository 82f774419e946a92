"""Figures for `python -m flatten.bench sim backend=pybullet`: the cloth alone (pinched and
dragged, every step simulated), the cloth with a render per frame, the arm and cloth
coupled through a press-and-drag, and (optionally) one protocol=quick trial end to end."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from flatten.operators import CrumpleStyle

from .cloth import bench_cloth
from .workcell import PyBulletConfig, PyBulletWorkcell


def quick_trial_wall_s(overrides: tuple[str, ...] = ("method=proposed", "operator=moderate", "trial=0")) -> dict:
    """Wall time of one `backend=pybullet protocol=quick` trial via flatten.run.run_job."""
    from hydra import compose, initialize_config_dir

    from flatten.config import CONF_DIR
    from flatten.run import run_job

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["backend=pybullet", "protocol=quick", *overrides])
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        record = run_job(cfg, Path(out))
        wall = time.perf_counter() - t0
    return {"part": "quick trial", "overrides": list(overrides), "wall_s": round(wall, 1),
            "trial_wall_s": round(record["wall_time_s"], 1), "steps": record["steps"],
            "stop_reason": record["stop_reason"]}


def bench_pybullet(values: dict[str, Any], seconds: float = 2.0, trial: bool = False) -> list[dict[str, Any]]:
    """One dict per figure; `trial=True` adds the wall time of a protocol=quick trial."""
    config = PyBulletConfig.from_dict(values)
    res = config.cloth.resolution
    cloth_only = bench_cloth(seconds=seconds, resolution=res)
    per_sim = 1.0 / cloth_only["sim_seconds_per_wall_second"]
    rows = [{"part": "cloth", "resolution": res, "sim_s_per_wall_s": cloth_only["sim_seconds_per_wall_second"],
             "wall_s_per_sim_s": round(per_sim, 3)}]
    with PyBulletWorkcell(config, CrumpleStyle(name="bench")) as cell:
        cell.make_flat()
        cell.camera.capture()
        dt, frames = 1.0 / 30.0, max(1, round(seconds * 30))
        per_frame = max(1, round(dt / cell.cloth.params.dt))
        dt = per_frame * cell.cloth.params.dt
        ball = np.array([0.4, 0.0, cell.cloth.ball_radius + 0.001])
        vel = np.array([0.05, 0.0, 0.0])
        t0 = time.perf_counter()
        for _ in range(frames):
            for _ in range(per_frame):
                cell.cloth.step(ball, vel, force=True)
                ball = ball + vel * cell.cloth.params.dt
            cell.camera.capture()
        wall = time.perf_counter() - t0
        rows.append({"part": "cloth+render", "fps": round(1 / dt, 1), "sim_s_per_wall_s": round(frames * dt / wall, 3),
                     "render_ms": round(1e3 * (wall / frames - per_sim * dt), 1)})
        cell.make_flat()
        cell.observe()
        steps0 = cell.cloth.steps
        t0 = time.perf_counter()
        result = cell.arm.press_drag(np.array([0.42, 0.03, 0.0]), np.array([1.0, 0.0, 0.0]), 0.08)
        wall = time.perf_counter() - t0
        rows.append({"part": "arm+cloth press_drag", "sim_s": round(result.duration, 2), "wall_s": round(wall, 2),
                     "cloth_sim_s": round((cell.cloth.steps - steps0) * cell.cloth.params.dt, 2),
                     "sim_s_per_wall_s": round(result.duration / wall, 3)})
    if trial:
        rows.append(quick_trial_wall_s())
    return rows
