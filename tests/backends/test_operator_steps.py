"""The simulated operator's step 3 (backends/sim/workcell.py SimulatedOperatorSteps) on the Warp
towel: a person who sees the towel still nearly flat goes on (operator.until_coverage)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("warp")

from backends.sapien.workcell import SapienOperatorSteps  # noqa: E402
from backends.warp_cloth.cloth import WarpCloth  # noqa: E402
from backends.warp_cloth.params import ClothParams  # noqa: E402
from flatten.cloth import ClothSpec  # noqa: E402
from flatten.operators import CrumpleMotion, CrumpleStyle  # noqa: E402


def operator(style: CrumpleStyle) -> SapienOperatorSteps:
    cloth = WarpCloth(ClothParams.from_spec(ClothSpec(), bending="hinges"), center_xy=(0.5, 0.0))
    cloth.reset_flat()
    # (the arm only waits at the observe pose during step 3; make_flat is not called here)
    return SapienOperatorSteps(cloth, None, style, CrumpleMotion(), cloth.health, cloth.table_z)  # type: ignore[arg-type]


def test_the_operator_goes_on_until_the_towel_looks_wrinkled_and_stops_there():
    """No drawn gesture, tucks only, until the towel covers less than 0.94: a tuck of a 6-10 cm
    push keeps most of its excess on the plastic towel (test_towel_plastic.py), so one tuck is
    enough and the operator stops after it (1 move, coverage at rest below 0.94). Asked for a
    coverage no tuck reaches (0.3), it makes its `more_moves` (2) and stops there."""
    tucks = dict(gestures=(0, 0), kinds=("tuck",), slide_m=(0.06, 0.10), settle_s=0.3)
    enough = operator(CrumpleStyle("tucks", until_coverage=0.94, more_moves=3, **tucks))
    made = enough.make_wrinkles(np.random.default_rng(3))
    reached = enough.coverage()
    never = operator(CrumpleStyle("tucks", until_coverage=0.3, more_moves=2, **tucks))
    capped = never.make_wrinkles(np.random.default_rng(3))
    print(f"\nuntil 0.94: {made} move(s), coverage {reached:.3f}; until 0.3: {capped} moves, coverage {never.coverage():.3f}")
    assert made == 1 and reached < 0.94
    assert capped == 2 and never.coverage() >= 0.3
    assert enough.cloth.health() is None and never.cloth.health() is None


def test_without_until_coverage_the_operator_makes_the_drawn_moves_only():
    none = operator(CrumpleStyle("none"))
    assert none.make_wrinkles(np.random.default_rng(0)) == 0
    assert none.coverage() == pytest.approx(1.0, abs=0.005)


@pytest.mark.parametrize(("field", "value", "message"), [
    ("until_coverage", 1.5, "operator.until_coverage must be in (0, 1]"),
    ("until_coverage", 0.0, "operator.until_coverage must be in (0, 1]"),
    ("more_moves", -1, "operator.more_moves must be >= 0"),
    ("kinds", ("tuk",), "operator.kinds must be a non-empty list of push, squeeze, drag, twist, tuck"),
])
def test_a_style_out_of_range_is_refused_by_name(field, value, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        CrumpleStyle("bad", **{field: value})
