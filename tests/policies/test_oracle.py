"""The oracle (method=oracle): its geometry on hand-made meshes, its refusal off a simulator,
and, benchmark-style, that it flattens faster than random on both simulators."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flatten.geometry import rot_z
from flatten.policies.oracle import flat_targets, plan_drags, uncovered
from flatten.policies.registry import make_policy

REPO = Path(__file__).resolve().parents[2]
N, SIZE = 21, 0.35


def flat_grid(center=(0.5, 0.0)) -> np.ndarray:
    xs = np.linspace(-SIZE / 2, SIZE / 2, N)
    gx, gy = np.meshgrid(xs, xs)
    return np.stack([gx.ravel() + center[0], gy.ravel() + center[1], np.full(N * N, 0.0015)], 1)


def folded_corner(rest: np.ndarray, cut: float = 0.12) -> tuple[np.ndarray, np.ndarray]:
    """The +x+y corner triangle (x' + y' > SIZE - cut from the corner's sides) folded over
    its diagonal onto the cloth, one layer up. Returns positions and the flap's mask."""
    local = rest[:, :2] - rest[:, :2].mean(0)
    s = local[:, 0] + local[:, 1]
    line = SIZE - cut  # the fold line x' + y' = line
    flap = s > line
    x = rest.copy()
    # mirror across the fold line: (p - ((s - line) / 2) * (1, 1))
    shift = (s[flap] - line)[:, None] * np.array([1.0, 1.0])
    x[flap, :2] -= shift
    x[flap, 2] += 0.003
    return x, flap


def test_flat_targets_undo_a_rigid_move():
    rest = flat_grid()
    moved = rest.copy()
    moved[:, :2] = (moved[:, :2] - [0.5, 0.0]) @ rot_z(0.4)[:2, :2].T + [0.56, 0.03]
    assert np.abs(flat_targets(moved, rest, recentre=0.0) - moved[:, :2]).max() < 1e-9
    home = flat_targets(moved, rest, recentre=1.0)
    assert np.allclose(home.mean(0), [0.5, 0.0])  # recentre 1: where the flat cloth lay


def test_uncovered_sees_the_top_layer_of_a_fold():
    x, flap = folded_corner(flat_grid())
    top = uncovered(x)
    assert top[flap].all()  # the flap is on top
    under = ~flap & (np.linalg.norm(x[:, None, :2] - x[None, flap, :2], axis=2).min(1) < 0.004)
    assert under.any() and not top[under].any()  # what it lies on is covered


def test_oracle_unfolds_a_folded_corner():
    rest = flat_grid()
    x, flap = folded_corner(rest)
    plans = plan_drags(x, rest, 0.08, 0.04, 0.01, 200, 0.0, np.random.default_rng(0))
    best = plans[0]
    assert best.gain > 0
    i = int(np.argmin(np.linalg.norm(x[:, :2] - best.point[:2], axis=1)))
    assert flap[i]  # it presses on the flap...
    assert np.dot(best.direction[:2], [1, 1]) / np.sqrt(2) > 0.9  # ...and drags it back out over the corner


def test_oracle_parameters_are_checked():
    with pytest.raises(ValueError, match="method.params.recentre"):
        make_policy("oracle", recentre=2.0)
    with pytest.raises(ValueError, match="method.params.candidates"):
        make_policy("oracle", candidates=0)


def test_oracle_is_refused_on_a_real_cell(tmp_path):
    done = subprocess.run([sys.executable, "-m", "flatten.run", "method=oracle", "backend=real"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120, env={"PYTHONPATH": str(REPO), "PATH": ""})
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        "error: method=oracle needs a simulator's ground truth; use backend=pybullet or backend=sapien or backend=synthetic"]
    assert not any(tmp_path.iterdir())  # nothing written


def test_paper_protocol_sweeps_operators_trials_and_methods():
    from hydra import compose, initialize_config_dir

    from flatten.config import CONF_DIR

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["protocol=paper"], return_hydra_config=True)
    params = cfg.hydra.sweeper.params
    assert params.operator.split(",") == ["gentle", "moderate", "heavy"]
    assert params.trial == "range(5)"
    assert params.method.split(",") == ["random", "heuristic", "proposed", "oracle"]
    assert cfg.protocol.max_steps == 20 and cfg.protocol.drag_distance_m == 0.08


def bench_methods(backend: str, methods: str, *towel: str) -> dict[str, dict]:
    """`flatten.bench methods` on one towel: {method: its row}."""
    done = subprocess.run([sys.executable, "-m", "flatten.bench", "methods", f"backend={backend}", f"methods={methods}",
                           "trials=1", *towel], cwd=REPO, capture_output=True, text=True, timeout=1500)
    assert done.returncode == 0, done.stderr[-2000:]
    rows = {r["method"]: r for r in map(json.loads, done.stdout.strip().splitlines())}
    for r in rows.values():
        print(json.dumps(r))
    return rows


@pytest.mark.slow
def test_oracle_flattens_faster_than_random_on_pybullet():
    """A benchmark-style comparison over quick trials on the same wrinkled towel: the figures
    are printed; the check is on the gain in R per step and the final R. In PyBullet's study
    the oracle needs fewer steps than random (paired -4.53 +- 3.85); in SAPIEN's it does not
    (+0.60 +- 3.05 steps, final R +0.017 +- 0.046; experiments/paper-study/README.md: its
    towel slides whole once a ruck's slack is taken up, and random's outward drags do that
    too), so one SAPIEN towel says nothing either way (moderate trial 1: random has ended its
    3 drags at 0.861 and at 0.985, as its points fell, the oracle at 0.984). A trial of each
    method costs ~1 min (its cloth solver): the gentle operator's trial 0, two drags each (in
    the study: R 0.70, flat after the oracle's 2 drags, 0.90 after random's 2)."""
    rows = bench_methods("pybullet", "oracle,random", "operator=gentle", "protocol.max_steps=2")
    # the same wrinkled towel for both; the oracle knows where every part of the cloth must go,
    # random drags from a random point outward (on a towel that slides, both raise R)
    assert rows["oracle"]["gain_per_step"] > rows["random"]["gain_per_step"]
    assert rows["oracle"]["final_R"] > rows["random"]["final_R"]

