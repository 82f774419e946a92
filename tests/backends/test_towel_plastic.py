"""Plastic set at creases on the Warp towel's hinges (bending="hinges", cloth.bending_yield_curvature_per_m):
each check states what physics predicts, then measures it on the simulated towel (CPU)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

pytest.importorskip("warp")

from backends.sapien.workcell import slide_palms  # noqa: E402
from backends.warp_cloth.cantilever import CONTROL_DT, hang_flap  # noqa: E402
from backends.warp_cloth.cloth import WarpCloth  # noqa: E402
from backends.warp_cloth.crease import crease_recovery, flipped_corner, plastic_set, pressed_fold  # noqa: E402
from backends.warp_cloth.params import ClothParams  # noqa: E402
from flatten.cloth import ClothSpec, peirce_bending_length  # noqa: E402
from flatten.operators import CrumpleMotion, Palm, PalmGesture  # noqa: E402

# AATCC 66 / ISO 2313 on untreated woven cotton (the nearest measured class to a terry towel):
# roughly 40-90 deg of recovery out of 180 (conf/cloth/towel.yaml)
PUBLISHED_RECOVERY_DEG = (40.0, 90.0)


def towel(spec: ClothSpec | None = None, **solver) -> WarpCloth:
    cloth = WarpCloth(ClothParams.from_spec(spec or ClothSpec(), bending="hinges", **solver))
    cloth.reset_flat()
    return cloth


def settle(cloth: WarpCloth, seconds: float) -> None:
    for _ in range(round(seconds / CONTROL_DT)):
        cloth.step(CONTROL_DT)


def test_peirces_cantilever_bends_below_the_yield_and_reads_the_bending_length():
    """Prediction: a horizontal cantilever of free length L carries at its root the moment of
    its own weight, w L^2 / 2 at most, so its largest curvature is L^2 / (2 c^3) (2 / c at the
    standard's L = 2c: 67 1/m for the towel's c = 3 cm), below the yield curvature: no hinge
    sets, and the flap reads the towel's bending length within 10 %."""
    spec = ClothSpec()
    flap = 2 * spec.bending_length_m
    largest = flap ** 2 / (2 * spec.bending_length_m ** 3)
    cloth = towel(spec)
    free, angle = hang_flap(cloth, flap)
    c = peirce_bending_length(free, angle)
    kept = plastic_set(cloth)
    print(f"\ncantilever: largest curvature {largest:.0f} 1/m (yield {spec.bending_yield_curvature_per_m:.0f} 1/m); "
          f"flap {free * 100:.2f} cm droops {angle:.1f} deg: c = {c * 100:.2f} cm "
          f"(towel {spec.bending_length_m * 100:.1f}); "
          f"largest plastic set {kept:.2f} 1/m")
    assert largest < spec.bending_yield_curvature_per_m
    assert kept < 1.0
    assert c == pytest.approx(spec.bending_length_m, rel=0.10)


def test_a_pressed_crease_recovers_to_the_published_angle():
    """Prediction: a 10 cm strip of the towel folded flat and held (AATCC 66's load), then
    released with one leg clamped and no moment of gravity on the crease (the instrument keeps
    the free leg plumb), recovers to the angle crease-recovery tests give woven cotton, 40-90
    deg out of 180, on a 10 mm grid (the towel's is 9 mm) and a 5 mm one alike. Perfect
    plasticity springs each yielded hinge back by the yield curvature x its length, so the
    recovery grows with the grid's spacing (the crease is narrower than a cell on both):
    the published range is the tolerance, and the two grids within 30 deg of each other."""
    spec = dataclasses.replace(ClothSpec(), size_m=0.1)
    angles = {}
    for res in (11, 21):
        angles[res] = crease_recovery(towel(spec, resolution=res, gravity=0.0))
    print(f"\ncrease recovery, yield {spec.bending_yield_curvature_per_m:.0f} 1/m: "
          f"{angles[11]:.1f} deg at 10 mm, {angles[21]:.1f} deg at 5 mm (published {PUBLISHED_RECOVERY_DEG})")
    lo, hi = PUBLISHED_RECOVERY_DEG
    assert lo <= angles[11] <= hi and lo <= angles[21] <= hi
    assert abs(angles[11] - angles[21]) <= 30.0


def test_a_gentle_ruck_released_on_the_table_flattens():
    """Prediction (Vella, Boudaoud, Adda-Bedia, PRL 103, 174301, 2009): an elastic ruck released
    on a table flattens unless its compression exceeds a critical value; an 8 mm high, 10 cm
    wide ruck across the towel bends at most 2 pi^2 A / lambda^2 = 16 1/m, far below the yield,
    so it sets nothing and falls flat: within 3 s its crest is below 2 mm."""
    cloth = towel()
    x = cloth.positions()
    a, lam = 0.008, 0.10
    u = x[:, 0] - x[:, 0].mean()
    # lay the ruck along its arc length: the cloth beyond it is drawn in by the extra length
    grid = np.linspace(-lam / 2, lam / 2, 2001)
    slope = -a * math.pi / lam * np.sin(2 * math.pi * grid / lam)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(1.0, 0.5 * (slope[1:] + slope[:-1])) * np.diff(grid))])
    arc -= arc[-1] / 2
    excess = arc[-1] - lam / 2
    inside = np.abs(u) < arc[-1]
    x[:, 0] = x[:, 0].mean() + np.where(inside, np.interp(u, arc, grid), u - np.sign(u) * excess)
    x[inside, 2] += a * np.cos(math.pi * np.interp(u[inside], arc, grid) / lam) ** 2
    largest = 2 * math.pi ** 2 * a / lam ** 2
    cloth.set_positions(x)
    settle(cloth, 3.0)
    crest = cloth.positions()[:, 2].max() - cloth.table_z
    print(f"\nruck {a * 1000:.0f} mm x {lam * 100:.0f} cm, largest curvature {largest:.0f} 1/m "
          f"(yield {ClothSpec().bending_yield_curvature_per_m:.0f}): crest {crest * 1000:.2f} mm 3 s after release, "
          f"largest plastic set {plastic_set(cloth):.1f} 1/m")
    assert largest < ClothSpec().bending_yield_curvature_per_m
    assert crest < 0.002


FLAP_M = 0.085


def test_a_fold_pressed_by_a_palm_stays_folded():
    """Prediction: the towel's last 8.5 cm folded back over it and pressed flat by a palm for 1 s
    (the palm: the layer held where it lies) keeps its crease once the palm lifts. A crease that
    has set springs back with at most the yield's moment, B k_y = 0.0090 N m/m at 85 1/m, less
    than the moment of the flap's weight about it, w L^2 / 2 = 0.0142 N m/m: the flap stays down.
    An elastic crease pressed flat pushes with ~B pi / h = 0.037 N m/m (the fold line's hinge
    turned half a turn), more than the weight: it lifts the flap until its moment falls to the
    weight's. Measured 3 s
    after the palm lifts: the flap's tip within 5 mm of where the palm left it; on elastic hinges
    (no yield) the same fold lifts it farther than that."""
    cloth = towel()
    moved = pressed_fold(cloth, FLAP_M)
    elastic = WarpCloth(dataclasses.replace(cloth.params, bend_yield_m=0.0))
    elastic.reset_flat()
    sprung = pressed_fold(elastic, FLAP_M)
    print(f"\nfold {FLAP_M * 100:.1f} cm pressed 1 s: the flap's tip moved {moved * 1000:.1f} mm 3 s after "
          f"the palm lifted (largest plastic set {plastic_set(cloth):.0f} 1/m); "
          f"{sprung * 1000:.1f} mm on elastic hinges")
    assert moved < 0.005 < sprung
    assert cloth.health() is None


HAND_HEEL_M = 0.03  # radius of what presses the crease: the heel of a hand (a 1.2 cm fingertip set nothing)


def test_a_flipped_corner_stays_once_a_hand_presses_its_crease():
    """Prediction: a corner laid over the towel 14 cm along the diagonal (the flap a triangle 7 cm
    high, about 2c) bends round a loop of curvature ~1/c = 33 1/m, below the yield: elastic, its
    flap weighs too little to hold it down, and it opens. Pressed along its fold line while the
    hand holds the corner (a person creasing it), the crease bends to ~1/thickness, far past the
    yield, and sets: the fold stays. Measured 3 s after letting go: laid, the coverage is back
    above 0.99; pressed, it stays below 0.95; pressed on elastic hinges (no yield), above 0.99
    again: the set is what keeps it."""
    def run(yields: bool, press: float | None) -> float:
        params = ClothParams.from_spec(ClothSpec(), bending="hinges")
        cloth = WarpCloth(params if yields else dataclasses.replace(params, bend_yield_m=0.0))
        cloth.reset_flat()
        r = flipped_corner(cloth, 0.14, press)
        assert cloth.health() is None
        return r

    laid, pressed, elastic = run(True, None), run(True, HAND_HEEL_M), run(False, HAND_HEEL_M)
    print(f"\n14 cm corner flip: coverage 3 s after, laid {laid:.4f}, its crease pressed {pressed:.4f}, "
          f"pressed on elastic hinges {elastic:.4f}")
    assert laid > 0.99 and elastic > 0.99
    assert pressed < 0.95


def test_a_ruck_tucked_by_the_hand_heel_stays_and_an_elastic_one_opens():
    """Prediction: a palm pushing the towel's edge 8 cm towards the other, held, raises a ruck
    that holds the 8 cm of excess (a 35 cm towel: coverage ~0.77 while held). The operator's
    tuck (`slide_palms`, kind "tuck") rolls it over with the hand heel and presses its three
    layers: its two fold lines bend to ~1/thickness (~500 1/m), far past the yield, and set. Once
    everything lets go, a set crease springs back with at most B k_y = 0.0090 N m/m, and the
    tuck's layers lie on each other (cloth on cloth 0.8): most of the excess stays, coverage
    below 1 - push / (2 size) = 0.886 3 s after. On elastic hinges (no yield) the walls spring
    open and the ruck flattens as a released elastic ruck does (Vella et al.): above 0.98."""
    def tucked(yields: bool) -> float:
        params = ClothParams.from_spec(ClothSpec(), bending="hinges")
        cloth = WarpCloth(params if yields else dataclasses.replace(params, bend_yield_m=0.0))
        cloth.reset_flat()
        push = PalmGesture("tuck", (Palm((0.15, 0.5), (0.08, 0.0)), Palm((0.85, 0.5))))
        slide_palms(cloth, push, CrumpleMotion(), settle_s=3.0)
        assert cloth.health() is None
        return cloth.coverage_area() / cloth.flat_area()

    kept, elastic = tucked(True), tucked(False)
    print(f"\n8 cm push tucked and pressed by the heel: coverage 3 s after {kept:.4f}; "
          f"on elastic hinges {elastic:.4f}")
    assert kept < 1 - 0.08 / (2 * 0.35)
    assert elastic > 0.98
