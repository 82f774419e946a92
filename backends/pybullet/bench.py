"""Figures for `python -m flatten.bench sim backend=pybullet` (one core; wall and CPU seconds
both, as other jobs on the core inflate the wall figures):

- cloth: the cloth alone, pinched and dragged at 5 cm/s, every step simulated;
- render: one 720x720 TinyRenderer capture at the observe pose;
- arm+cloth press_drag: one press-and-drag of 0.08 m on the flat cloth, approach to return;
- protocol=quick trial: the procedure (`flatten.procedure.run_trial`, no recording) on this
  workcell, timed per stage, and from it a paper trial's wall time (set-up, crumple and the
  first capture as measured, plus 20 steps at the quick trial's mean step; another method's
  or trial's steps can cost ~10 % more: they drag other cloth states).

`flatten.bench` then runs its own protocol=quick trial through `flatten.run` (with the
recorders) and prints a coarser, backend-independent estimate.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flatten.operators import CrumpleStyle

from .cloth import bench_cloth
from .workcell import PyBulletConfig, PyBulletWorkcell

PAPER_STEPS = 20  # conf/protocol/paper.yaml max_steps


@dataclass
class Clock:
    """Wall and CPU seconds since it was made (or since `lap`)."""

    wall0: float = field(default_factory=time.perf_counter)
    cpu0: float = field(default_factory=time.process_time)

    def read(self) -> tuple[float, float]:
        return time.perf_counter() - self.wall0, time.process_time() - self.cpu0


@dataclass
class StageTimes:
    """A `flatten.procedure.TrialObserver` that notes when each capture came in."""

    clock: Clock = field(default_factory=Clock)
    marks: list[tuple[int, str, float, float]] = field(default_factory=list)  # step, stage, wall, cpu

    def on_frame(self, step: int, stage: str, frame: Any, mask: np.ndarray) -> None:
        self.marks.append((step, stage, *self.clock.read()))

    def on_action(self, step: int, decided_on: Any, action: Any, record: Any) -> None:
        pass


def _rounded(d: dict[str, float], digits: int = 1) -> dict[str, float]:
    return {k: round(v, digits) for k, v in d.items()}


def bench_render(cell: PyBulletWorkcell, frames: int = 5) -> dict[str, Any]:
    cell.make_flat()
    cell.observe()
    clock = Clock()
    for _ in range(frames):
        cell.camera.capture()
    wall, cpu = clock.read()
    sc = cell.scene.config
    return {"part": "render", "image": f"{sc.width}x{sc.height}", "shadows": sc.shadows,
            "render_ms": round(1e3 * wall / frames, 1), "render_cpu_ms": round(1e3 * cpu / frames, 1)}


def bench_press_drag(cell: PyBulletWorkcell, distance: float = 0.08) -> dict[str, Any]:
    cell.make_flat()
    cell.observe()
    steps0 = cell.cloth.steps
    clock = Clock()
    result = cell.arm.press_drag(np.array([0.42, 0.03, 0.0]), np.array([1.0, 0.0, 0.0]), distance)
    wall, cpu = clock.read()
    return {"part": "arm+cloth press_drag", "distance_m": distance, "sim_s": round(result.duration, 2),
            "cloth_sim_s": round((cell.cloth.steps - steps0) * cell.cloth.params.dt, 2),
            "wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "sim_s_per_wall_s": round(result.duration / wall, 3)}


def bench_trial(config: PyBulletConfig, overrides: tuple[str, ...] = ()) -> dict[str, Any]:
    """One protocol=quick trial (the default method, operator and trial of conf/config.yaml,
    or `overrides`) on a workcell of `config`, timed per stage; a paper trial's estimate."""
    from hydra import compose, initialize_config_dir

    from flatten.config import CONF_DIR, TrialSpec
    from flatten.policies import make_policy
    from flatten.procedure import run_trial

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["backend=pybullet", "protocol=quick", *overrides])
    spec = TrialSpec.from_config(cfg)
    times = StageTimes()
    with PyBulletWorkcell(config, spec.operator) as cell:
        built = times.clock.read()
        cloth_steps0 = cell.cloth.steps
        result = run_trial(cell, make_policy(spec.method, **spec.policy_params()), spec.protocol, spec.segment,
                           np.random.default_rng(spec.seed), times)
        cloth_s = (cell.cloth.steps - cloth_steps0) * cell.cloth.params.dt
    total = times.clock.read()
    wrinkled = next((m for m in times.marks if m[1] == "wrinkled"), None)
    row: dict[str, Any] = {
        "part": "protocol=quick trial", "method": spec.method, "operator": spec.operator.name, "trial": spec.trial,
        "steps": result.steps, "stop_reason": result.stop_reason, "cloth_sim_s": round(cloth_s, 1),
        "wall_s": round(total[0], 1), "cpu_s": round(total[1], 1), "build_wall_s": round(built[0], 1)}
    if wrinkled is None or result.steps == 0:
        return row
    # set-up = building the workcell, flat, first capture, crumple, second capture
    setup = {"wall": wrinkled[2], "cpu": wrinkled[3]}
    step = {"wall": (times.marks[-1][2] - wrinkled[2]) / result.steps,
            "cpu": (times.marks[-1][3] - wrinkled[3]) / result.steps}
    row |= {"setup_wall_s": round(setup["wall"], 1), "step_wall_s": round(step["wall"], 2),
            "step_cpu_s": round(step["cpu"], 2)}
    row |= _rounded({"paper_trial_estimate_wall_s": setup["wall"] + PAPER_STEPS * step["wall"],
                     "paper_trial_estimate_cpu_s": setup["cpu"] + PAPER_STEPS * step["cpu"]})
    return row


def bench_pybullet(values: dict[str, Any], seconds: float = 2.0, trial: bool = True) -> list[dict[str, Any]]:
    """One dict per figure; `trial=True` adds a protocol=quick trial and a paper estimate."""
    config = PyBulletConfig.from_dict(values)
    res = config.cloth.resolution
    cloth_only = bench_cloth(seconds=seconds, params=config.cloth)
    rows = [{"part": "cloth", "resolution": res, "sim_s_per_wall_s": cloth_only["sim_seconds_per_wall_second"],
             "wall_s_per_sim_s": round(1.0 / cloth_only["sim_seconds_per_wall_second"], 2),
             "cpu_s_per_sim_s": cloth_only["cpu_seconds_per_sim_second"]}]
    with PyBulletWorkcell(config, CrumpleStyle(name="bench")) as cell:
        rows.append(bench_render(cell))
        rows.append(bench_press_drag(cell))
    if trial:
        rows.append(bench_trial(config))
    return rows
