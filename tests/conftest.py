from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
REAL_CLOTH = REPO.parent / "shared" / "real-cloth"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


def synthetic_run(out: Path, monkeypatch, *overrides: str) -> dict:
    """`flatten.run.run_job` of a quick random trial on the synthetic workcell (milliseconds:
    no simulator starts), with `overrides`."""
    from hydra import compose, initialize_config_dir

    import flatten.run
    from flatten.config import CONF_DIR
    from flatten.record.testing import SyntheticWorkcell

    monkeypatch.setattr(flatten.run, "make_workcell", lambda *args: SyntheticWorkcell(gain=0.6))
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["method=random", "protocol=quick", "record.rerun=false", "record.mcap=false",
                                           "perception=default", *overrides])
    return flatten.run.run_job(cfg, out)


# The tests that run PyBullet trials (one to four minutes each on a core, its cloth solver) or
# other long simulations. make test's workers take tests in collection order (franky-sim's
# group first: xdist sorts groups by size); left where they are, these came last (test_workcells)
# and one worker ran the tail alone. Collected first, the short tests fill in behind them.
LONG_FIRST = (
    "test_oracle.py::test_oracle_flattens_faster_than_random",
    "test_workcells.py::test_same_trial_twice_gives_the_same_results",
    "test_workcells.py::test_quick_trial_end_to_end[pybullet",
    "test_workcells.py::test_cli_runs_a_quick_trial_on_pybullet",
    "test_pybullet_towel.py::test_a_drag_on_a_heavily_wrinkled_towel_stays_healthy",
    "test_workcells.py::test_cli_runs_a_trial_and_refuses_bad_input",
    "test_calibration.py::test_calibration_on_sapien_end_to_end_then_a_trial_uses_the_file",
)


def _long_rank(item: pytest.Item) -> int:
    return next((k for k, name in enumerate(LONG_FIRST) if name in item.nodeid), len(LONG_FIRST))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    items.sort(key=_long_rank)  # stable: the rest keep pytest's order (module fixtures shared as before)
