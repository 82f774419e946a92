"""The procedure's stopping rules, on the synthetic workcell (milliseconds a trial)."""

from __future__ import annotations

import numpy as np
import pytest

from flatten.policies import make_policy
from flatten.procedure import ProtocolParams, run_trial
from flatten.record.testing import SyntheticWorkcell
from flatten.report import Trial
from flatten.segmentation import SegmentParams


def trial(cell: SyntheticWorkcell, **protocol) -> object:
    return run_trial(cell, make_policy("random"), ProtocolParams(**protocol), SegmentParams(), np.random.default_rng(0))


def test_a_cloth_that_grows_back_is_flat():
    result = trial(SyntheticWorkcell(gain=0.6), max_steps=10)
    assert result.success and result.stop_reason == "flat" and 0.99 < result.relative_coverage[-1] < 1.15


def test_a_view_with_more_than_the_flat_cloth_stops_as_bad_view_never_flat():
    # each drag overshoots the flat shape (scale 0.8 -> 1.3): R ~ 1.7, which a cloth cannot cover
    result = trial(SyntheticWorkcell(gain=2.5), max_steps=10)
    assert not result.success and result.steps == 1
    assert result.stop_reason.startswith("bad_view: R = 1.")
    assert "protocol.max_relative_coverage 1.15" in result.stop_reason
    # the report leaves such a trial out, as it does an unstable simulation
    row = Trial(path=None, method="random", operator="x", trial=0, steps=result.steps, success=result.success,
                stop_reason=result.stop_reason, relative_coverage=result.relative_coverage)
    assert row.excluded
    # a looser bound lets the same trial count as flat: the bound is what decides
    assert trial(SyntheticWorkcell(gain=2.5), max_steps=10, max_relative_coverage=2.5).success


def test_the_bound_must_be_above_one():
    with pytest.raises(ValueError, match="protocol.max_relative_coverage must be > 1"):
        ProtocolParams(max_relative_coverage=0.99)
