"""The procedure's stopping rules, on the synthetic workcell (milliseconds a trial)."""

from __future__ import annotations

import numpy as np
import pytest

from backends.synthetic.workcell import SyntheticWorkcell
from flatten.perception.segmentation import SegmentParams
from flatten.policies.registry import make_policy
from flatten.procedure import run_trial
from flatten.report.results import LoadedTrial
from flatten.trial import ProtocolParams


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
    row = LoadedTrial(path=None, method="random", operator="x", trial=0, steps=result.steps, success=result.success,
                stop_reason=result.stop_reason, relative_coverage=result.relative_coverage)
    assert row.excluded
    # a looser bound lets the same trial count as flat: the bound is what decides
    assert trial(SyntheticWorkcell(gain=2.5), max_steps=10, max_relative_coverage=2.5).success


def test_the_bound_must_be_above_one():
    with pytest.raises(ValueError, match="protocol.max_relative_coverage must be > 1"):
        ProtocolParams(max_relative_coverage=0.99)


class RefusingArm:
    """Wraps the synthetic arm: refuses the first `n` drags it is asked about."""

    def __init__(self, arm, n: int) -> None:
        self.arm, self.left = arm, n

    def press_refusal(self, start, direction, distance):
        if self.left > 0:
            self.left -= 1
            return "the drag's end (0.900, 0.000) m is out of the arm's reach"
        return None

    def __getattr__(self, name):
        return getattr(self.arm, name)


def refusing_cell(n: int) -> SyntheticWorkcell:
    cell = SyntheticWorkcell(gain=0.6)
    cell.arm = RefusingArm(cell.arm, n)  # type: ignore[assignment]  # a proxy of the SyntheticArm (__getattr__)
    return cell


def test_a_refused_drag_ends_the_trial_unless_the_protocol_asks_again():
    stopped = trial(refusing_cell(2), max_steps=10, on_unreachable="stop")
    assert stopped.steps == 0 and stopped.stop_reason == "unreachable: the drag's end (0.900, 0.000) m is out of the arm's reach"
    again = trial(refusing_cell(2), max_steps=10)  # (the default: ask again)
    assert again.success and [a.refused for a in again.actions][:2] == [2, 0]
    gave_up = trial(refusing_cell(5), max_steps=10, on_unreachable="next", max_refusals=3)
    assert gave_up.steps == 0 and gave_up.stop_reason.endswith("(after 3 operation points)")


def test_protocol_values_are_checked():
    with pytest.raises(ValueError, match="protocol.on_unreachable must be stop or next"):
        ProtocolParams(on_unreachable="retry")
    with pytest.raises(ValueError, match="protocol.max_refusals must be >= 1"):
        ProtocolParams(max_refusals=0)


class AlreadyFlatCell(SyntheticWorkcell):
    """The operator leaves the cloth flat; each drag multiplies its scale by `per_drag`."""

    def __init__(self, per_drag: float = 1.0) -> None:
        super().__init__()
        self.per_drag = per_drag
        self.operator_steps.make_wrinkles = lambda rng: 0  # type: ignore[method-assign]

    def drag_done(self) -> None:
        self.state.scale *= self.per_drag


def test_stop_at_flat_false_makes_every_drag_and_success_is_the_final_R():
    stopped = trial(AlreadyFlatCell(), max_steps=4)
    assert (stopped.steps, len(stopped.actions), stopped.success, stopped.stop_reason) == (0, 0, True, "flat")
    horizon = trial(AlreadyFlatCell(), max_steps=4, stop_at_flat=False)
    assert (horizon.steps, len(horizon.actions), horizon.stop_reason) == (4, 4, "max_steps")
    assert horizon.success and len(horizon.relative_coverage) == 5 and horizon.relative_coverage[0] > 0.99
    # flat at step 0, then each drag shrinks it: success says where it ended, not that it was once flat
    spoiled = trial(AlreadyFlatCell(per_drag=0.9), max_steps=3, stop_at_flat=False)
    assert spoiled.steps == 3 and spoiled.stop_reason == "max_steps" and not spoiled.success
    assert spoiled.relative_coverage[0] > 0.99 > spoiled.relative_coverage[-1]
    with pytest.raises(ValueError, match="protocol.stop_at_flat must be true or false, got 'no'"):
        ProtocolParams(stop_at_flat="no")
