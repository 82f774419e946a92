from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
REAL_CLOTH = REPO.parent / "shared" / "real-cloth"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


def synthetic_run(out: Path, *overrides: str) -> dict:
    """`flatten.job.run_job` of a quick random trial on the synthetic backend (milliseconds:
    no simulator starts), with `overrides`."""
    from flatten.config import compose_config
    from flatten.job import run_job

    cfg = compose_config(["backend=synthetic", "method=random", "protocol=quick", "record.rerun=false",
                          "record.mcap=false", *overrides])
    return run_job(cfg, out)


# The longest tests, longest first (their durations in make test on 2 cores; the order is the
# schedule: a long test taken last keeps one worker running alone).
# make test's workers take tests in collection order (franky-sim's group first: xdist sorts
# groups by size); collected first, these start first and the short tests fill in behind them.
# None uses a module-scoped fixture, so moving them sets nothing up twice.
LONG_FIRST = (
    "test_oracle.py::test_oracle_flattens_faster_than_random_on_pybullet",  # ~120 s
    "test_pybullet_towel.py::test_a_drag_on_a_heavily_wrinkled_towel_stays_healthy",  # ~47 s
    "test_pybullet_towel.py::test_a_press_on_a_flipped_corner_moves_both_layers",  # ~32 s
    "test_workcells.py::test_same_trial_twice_gives_the_same_results[sapien",  # ~30 s
    "test_towel_plastic.py::test_a_flipped_corner_stays_once_a_hand_presses_its_crease",  # ~28 s
    "test_learning.py::test_a_value_training_on_random_drags_finds_the_best_drag",  # ~27 s
    "test_pybullet_towel.py::test_bullets_stretch_limit_is_its_own",  # ~25 s
    "test_workcells.py::test_cli_runs_a_trial_and_refuses_bad_input",  # ~25 s
    "test_pybullet_towel.py::test_layers_never_pass_through_each_other",  # ~24 s
    "test_calibration.py::test_calibration_on_sapien_end_to_end_then_a_trial_uses_the_file",  # ~22 s
    "test_workcells.py::test_multirun_on_both_cores_with_joblib",  # ~21 s
    "test_workcells.py::test_cli_runs_a_quick_trial_on_pybullet",  # ~20 s
    "test_resume.py::test_the_same_sweep_run_again_skips_finished_trials_and_redoes_the_rest",  # ~20 s
)


def _long_rank(item: pytest.Item) -> int:
    return next((k for k, name in enumerate(LONG_FIRST) if name in item.nodeid), len(LONG_FIRST))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    items.sort(key=_long_rank)  # stable: the rest keep pytest's order (module fixtures shared as before)
