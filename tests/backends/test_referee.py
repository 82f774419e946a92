"""The towel's behaviour checks on MuJoCo 4.0's flex towel, the referee, and on the Warp towel the
simulator uses (issue 36 item 3; backends/mujoco_towel, backends/warp_cloth through
tests/backends/warp_twins.py). Each test states what physics predicts, runs the same experiment on
both engines, prints both figures on one line (`MuJoCo ... | Warp ...`), asserts the prediction on
each, and asserts that the two agree within the tolerance its docstring and the constants below
state (fixed before either engine was run on it: experiments/paper-study/towel/referee/README.md
gives the figures, the tolerances and why, and the contact settings that hold)."""

from __future__ import annotations

import functools
import math

import pytest

pytest.importorskip("mujoco")

pytest.importorskip("warp")

import warp_twins  # noqa: E402  (tests/backends/warp_twins.py: the same checks on the Warp towel)

from backends.mujoco_towel.checks import (  # noqa: E402
    Towel,
    cantilever,
    crease_recovery,
    drag_check,
    flipped_corner,
    ruck_profile,
    ruck_release,
)
from backends.mujoco_towel.model import BALL_RADIUS, Referee, shell_constants  # noqa: E402
from flatten.cloth import GRAVITY, ClothSpec, cantilever_chord_angle, pressed_stack_motion  # noqa: E402

SPEC = ClothSpec()
D = 0.08  # drag distance (m)
TABLE_PULL = SPEC.friction_table * SPEC.weight_n  # sliding the towel alone: 0.125 N

# Warp vs MuJoCo: the tolerances, fixed before the Warp twins were run (the README's proposals)
CANTILEVER_TO_TOWEL = 0.10  # each engine's c within 10 % of the towel's 3 cm (the bar)
CANTILEVER_TO_MUJOCO = 0.15  # Warp's c within 15 % of MuJoCo's
DRAG_FRACTIONS = 0.05  # patch and centroid, in fractions of the ball's travel
MIN_COVERAGE = 0.98  # the dragged flat towel, on both
PULL_TO_MUJOCO = 0.10  # the finger's horizontal force while dragging the flat towel
RUCK_FLAT_M = 0.006  # both crests under 2 towel thicknesses 1.2 s after release
FLAP_STACK_MOVES = 0.75  # cloth on cloth 0.8: the layer under the ball follows >= 0.75 of the travel
FLAP_COVERAGE = 0.03  # ... and the fold stays folded
FLAP_SLIDES = 0.5  # cloth on cloth 0.2: the layer under it follows < 0.5 of the travel, on both


def test_the_shell_has_the_towels_stretch_and_bending_and_the_contacts_its_coefficients():
    """MuJoCo's isotropic shell: tension per width per strain E t, bending rigidity
    D = E t^3 / (12 (1 - nu^2)) (its discrete shell normalised to the Kirchhoff plate energy).
    Setting E t to the towel's stretch 4900 N/m and D to w c^3 = 1.06e-4 N m fixes E and t; the
    shear E t / (2 (1 + nu)) = 2450 N/m at nu = 0 is then MuJoCo's, not the towel's 85 N/m. By
    MuJoCo's priority rule (the higher-priority geom's coefficients) cloth-table contacts carry
    0.26, cloth-ball 1.1; the mass lumped by area is the towel's 0.049 kg."""
    young, t = shell_constants(SPEC, 0.0)
    assert young * t == pytest.approx(SPEC.stretch_stiffness_n_per_m)
    assert young * t ** 3 / 12 == pytest.approx(SPEC.areal_density_kg_m2 * GRAVITY * SPEC.bending_length_m ** 3)
    towel = Towel(SPEC, Referee(), press_n=4.0, finger_xyz=(0.0, 0.0, 0.05))
    towel.d.ctrl[2] = -0.06
    towel.step(0.5)
    seen = {}
    for i in range(towel.d.ncon):
        c = towel.d.contact[i]
        key = "ball" if towel.ball in (c.geom[0], c.geom[1]) else "table" if towel.table in (c.geom[0], c.geom[1]) else "self"
        seen.setdefault(key, set()).add(round(float(c.friction[0]), 6))
    mass = float(towel.m.body_mass[towel.bodies].sum())
    print(f"\nE {young:.3g} Pa, t {t * 1000:.3f} mm: stretch {young * t:.0f} N/m, D {young * t ** 3 / 12:.3g} N m, shear "
          f"{young * t / 2:.0f} N/m (towel: 85); contact friction {seen}; mass {mass * 1000:.1f} g")
    assert seen["ball"] == {SPEC.friction_finger} and seen["table"] == {SPEC.friction_table}
    assert mass == pytest.approx(SPEC.mass_kg, rel=1e-6)


def test_peirces_cantilever_reads_the_towels_bending_length():
    """Peirce's cantilever (as backends/warp_cloth/cantilever.py runs it): a strip held over its
    clamp droops its free 6 cm to the heavy elastica's 41.5 deg when c = 3 cm, and Peirce's
    formula reads c back. MuJoCo (a 6 cm strip on 4 mm cells, clamped over 2 cm): its hinges
    converge to it at first order in the cell, c 2.63 / 2.71 / 2.79 / 2.82 / 2.85 / 2.87 cm at
    10 / 7.5 / 5 / 4 / 3 / 2.5 mm cells, ~2.95 cm extrapolated. Warp (hang_flap: the towel's last
    6 cm, its full width, on its own 9 mm grid at HINGE_SUBSTEP_DT). Each must read 3 cm within
    10 % (CANTILEVER_TO_TOWEL), and Warp MuJoCo's figure within 15 % (CANTILEVER_TO_MUJOCO)."""
    r = cantilever(SPEC, Referee(flex_radius=0.001), spacing_m=0.004)
    w = warp_twins.cantilever(SPEC)
    print(f"\ncantilever (elastica at 6 cm: {cantilever_chord_angle(0.06, SPEC.bending_length_m):.1f} deg, c "
          f"{SPEC.bending_length_m * 100:.1f} cm): MuJoCo 4 mm cells, free {r['free_m'] * 100:.1f} cm, chord "
          f"{r['chord_deg']:.1f} deg, c {r['bending_length_m'] * 100:.2f} cm ({r['cpu_per_sim_s']:.2f} CPU s per simulated s) "
          f"| Warp {w['spacing_m'] * 1000:.1f} mm cells, free {w['free_m'] * 100:.1f} cm, chord {w['chord_deg']:.1f} deg, "
          f"c {w['bending_length_m'] * 100:.2f} cm; Warp / MuJoCo {w['bending_length_m'] / r['bending_length_m']:.3f}")
    assert r["tip_motion_last_half_s_m"] < 1e-4  # at rest
    assert w["healthy"]
    for c in (r["bending_length_m"], w["bending_length_m"]):
        assert c == pytest.approx(SPEC.bending_length_m, rel=CANTILEVER_TO_TOWEL)
    assert w["bending_length_m"] == pytest.approx(r["bending_length_m"], rel=CANTILEVER_TO_MUJOCO)


@pytest.mark.skipif(not hasattr(SPEC, "bending_yield_curvature_per_m"), reason="the spec has no yield curvature yet")
def test_the_cantilever_does_not_yield_on_the_plastic_towel():
    """With bending plasticity on (MuJoCo's `elasticity yield`, outer-fiber strain t k_y / 2 from
    the spec's yield curvature), Peirce's cantilever still reads the same bending length: its
    largest curvature, at the clamp, is w L^2 / (2 B) = 67 1/m at L = 6 cm, under the towel's
    yield curvature (85 1/m in conf/cloth/towel.yaml). Same figure as elastic within 1 %."""
    k_root = SPEC.areal_density_kg_m2 * GRAVITY * 0.06 ** 2 / 2 / SPEC.flexural_rigidity_nm
    elastic = cantilever(SPEC, Referee(flex_radius=0.001), spacing_m=0.004)
    plastic = cantilever(SPEC, Referee(flex_radius=0.001, plastic=True), spacing_m=0.004)
    print(f"\nroot curvature {k_root:.0f} 1/m vs yield {SPEC.bending_yield_curvature_per_m:.0f} 1/m: c elastic "
          f"{elastic['bending_length_m'] * 100:.2f} cm, plastic {plastic['bending_length_m'] * 100:.2f} cm")
    assert k_root < SPEC.bending_yield_curvature_per_m
    assert plastic["bending_length_m"] == pytest.approx(elastic["bending_length_m"], rel=0.01)


def _print_drag(kw, r, w):
    print(f"\n{kw}: MuJoCo ball {r['ball_m'] * 1000:.1f} mm, patch {r['patch_m'] / r['ball_m']:.2f} of it, "
          f"centroid {r['centroid_m'] / r['ball_m']:.2f}, coverage {r['coverage_before']:.3f} -> {r['coverage_after']:.3f}, "
          f"height after {r['height_after_m'] * 1000:.1f} mm, pull on the ball {r['pull_n']:.3f} N at press "
          f"{r['press_n']:.2f} N (table normal {r['table_n']:.2f} N; {r['cpu_per_sim_s']:.1f} CPU s per simulated s) "
          f"| Warp ball {w['ball_m'] * 1000:.1f} mm, patch {w['patch_m'] / w['ball_m']:.2f} of it, centroid "
          f"{w['centroid_m'] / w['ball_m']:.2f}, coverage {w['coverage_before']:.3f} -> {w['coverage_after']:.3f}, "
          f"height after {w['height_after_m'] * 1000:.1f} mm, grip() {w['grip_n']:.3f} N + the patch's "
          f"{SPEC.friction_table} x {kw.get('press_n', 4.0)} N = finger {w['finger_n']:.3f} N, slipped {w['slipped']}")


def _drags(start=(0.0, 0.115), direction=(0.0, 1.0), press_n=4.0):
    """The drag run on both engines: (MuJoCo's figures, Warp's)."""
    return _both_drags(tuple(start), tuple(direction), float(press_n))


@functools.cache
def _both_drags(start, direction, press_n):  # cached: the pull test reads the first start's runs again
    kw = dict(start=start, direction=direction, press_n=press_n)
    return drag_check(SPEC, Referee(), distance=D, **kw), warp_twins.drag_check(SPEC, radius=BALL_RADIUS, distance=D, **kw)


@pytest.mark.parametrize("start, direction", [
    ((0.0, 0.115), (0.0, 1.0)),
    pytest.param((0.115, 0.03), (1.0, 0.0), marks=pytest.mark.slow),
    pytest.param((-0.08, -0.08), (-1.0, -1.0), marks=pytest.mark.slow)])
def test_a_flat_towel_dragged_outward_moves_whole_with_the_finger(start, direction):
    """Coulomb: the ball at 4 N grips with 1.1 x 4 = 4.4 N; the table holds the towel with
    0.26 x (4 N + 0.48 N) = 1.17 N (the press goes through the patch to the table), so the grip
    holds: the patch and the towel's centroid move with the ball (>= 0.95 of its travel), the
    towel stays flat (coverage >= 0.98, nothing over 3 mm), and the pull on the ball is the
    table's kinetic friction, 0.26 x 4.48 = 1.17 N, within 10 % (MuJoCo; the same quantity on Warp
    is test_the_pull_on_the_finger_...). On both engines; they agree when the patch's and the
    centroid's fractions of the ball's travel are within 0.05 (DRAG_FRACTIONS) and both keep
    coverage >= 0.98 (MIN_COVERAGE)."""
    r, w = _drags(start, direction)
    _print_drag(dict(start=start, direction=direction), r, w)
    assert r["ball_bottom_min_m"] > 0.0005  # the ball stayed on the cloth
    assert r["pull_n"] == pytest.approx(SPEC.friction_table * (4.0 + SPEC.weight_n), rel=0.10)
    assert not w["slipped"] and w["healthy"]
    for e in (r, w):
        assert e["patch_m"] >= 0.95 * e["ball_m"] and e["centroid_m"] >= 0.95 * e["ball_m"]
        assert e["coverage_after"] >= MIN_COVERAGE and e["height_after_m"] < 0.003
    for key in ("patch_m", "centroid_m"):
        assert abs(r[key] / r["ball_m"] - w[key] / w["ball_m"]) <= DRAG_FRACTIONS


def test_the_pull_on_the_finger_is_the_tables_friction_under_the_press_and_the_towel_on_both():
    """Coulomb, for the horizontal force the finger exerts while it drags the flat towel at 4 N
    (the first start above): the patch under it is pressed onto the table with the 4 N and rubs
    on it, and the rest of the towel slides with its weight, 0.26 x (4 N + 0.48 N) = 1.165 N.
    MuJoCo reads it as the cloth's contact force on the ball. Warp's gripped patch is kinematic:
    WarpCloth.grip() sums the table friction of the free vertices only, 0.26 x the towel's weight
    bar the patch's (0.125 N at most), and its slip rule (kernels.py grip_state: slip once
    grip() > (mu_finger - mu_under) F) charges the finger with mu_under F for the patch on top.
    Warp's figure is the sum, the force its Coulomb rule has the finger exert. Each is Coulomb's
    within 10 % (as MuJoCo's drag test asserts), and they agree within 10 % (PULL_TO_MUJOCO).
    (Printed, not asserted: grip() alone against the towel's sliding friction, 0.125 N.)"""
    r, w = _drags()
    coulomb = SPEC.friction_table * (4.0 + SPEC.weight_n)
    print(f"\npull on the finger (Coulomb {coulomb:.3f} N): MuJoCo {r['pull_n']:.3f} N at press {r['press_n']:.2f} N "
          f"(of which the table under the press, 0.26 x {r['press_n']:.2f} N: {SPEC.friction_table * r['press_n']:.3f} N, "
          f"the rest {r['pull_n'] - SPEC.friction_table * r['press_n']:.3f} N) | Warp {w['finger_n']:.3f} N "
          f"(the patch 0.26 x 4 N: {SPEC.friction_table * 4.0:.3f} N, grip() {w['grip_n']:.3f} N; the towel alone "
          f"{TABLE_PULL:.3f} N)")
    for pull in (r["pull_n"], w["finger_n"]):
        assert pull == pytest.approx(coulomb, rel=0.10)
    assert w["finger_n"] == pytest.approx(r["pull_n"], rel=PULL_TO_MUJOCO)


@pytest.mark.parametrize("force, slips", [pytest.param(0.1, True, marks=pytest.mark.slow), (0.5, False)])
def test_the_finger_slips_only_where_coulomb_says(force, slips):
    """Coulomb: the grip mu_f F holds while the table's hold mu_t (F + W) is smaller:
    0.11 N against 0.151 N at F = 0.1 N (it slips, the towel stays: centroid < 0.3 of the drag),
    0.55 N against 0.255 N at F = 0.5 N (it holds: centroid >= 0.95 of the ball's travel).
    On both engines, with the same outcome (Warp's slip flag says the same as its centroid)."""
    grip, hold = SPEC.friction_finger * force, SPEC.friction_table * (force + SPEC.weight_n)
    assert (grip < hold) == slips
    r, w = _drags(press_n=force)
    _print_drag(dict(press_n=force), r, w)
    print(f"grip {grip:.3f} N vs the table's hold {hold:.3f} N")
    assert w["slipped"] == slips and w["healthy"]
    for e in (r, w):
        if slips:
            assert e["centroid_m"] < 0.3 * D
        else:
            assert e["centroid_m"] >= 0.95 * e["ball_m"]


def test_a_released_ruck_flattens():
    """Vella, Boudaoud and Adda-Bedia (PRL 2009): a released ruck flattens unless its compression
    is past a critical value; the heavy elastica (docs/towel.md) says a ruck of 5 cm excess on
    c = 3 cm pushes the towel apart harder than a 0.26 table can hold any side shorter than 34 cm,
    and this ruck leaves 7.2 cm of towel a side. So the ruck, laid unstretched at 62 mm high and let go,
    is under 6 mm (2 thicknesses, RUCK_FLAT_M) 1.2 s later and the towel spans its length again,
    on both engines (the same raised cosine, checks.py ruck_profile, laid on each one's grid;
    only the end state is compared). (On 0.8 and 1.2 tables the 15 x 15 grid, which bends like
    c = 2.2 cm, keeps it: not asserted; see experiments/paper-study/towel/referee/README.md.)"""
    r = ruck_release(SPEC, Referee())
    w = warp_twins.ruck_release(lambda n: ruck_profile(SPEC.size_m, 0.05, 0.156, n)[:2], SPEC)
    print(f"\nruck, every 0.1 s: MuJoCo {', '.join(f'{h * 1000:.1f}' for h in r['heights_m'])} mm; span "
          f"{r['span_start_m'] * 100:.1f} -> {r['span_m'] * 100:.1f} cm, coverage {r['coverage']:.3f} "
          f"({r['cpu_per_sim_s']:.1f} CPU s per simulated s) | Warp {', '.join(f'{h * 1000:.1f}' for h in w['heights_m'])} "
          f"mm; span {w['span_start_m'] * 100:.1f} -> {w['span_m'] * 100:.1f} cm, coverage {w['coverage']:.3f}")
    assert w["healthy"]
    for e in (r, w):
        assert e["heights_m"][0] > 0.04
        assert e["heights_m"][-1] < RUCK_FLAT_M and e["span_m"] > SPEC.size_m - 0.005 and e["coverage"] > 0.99


@functools.cache
def _flaps(friction_cloth):
    """The flipped corner pressed and dragged on both engines: (MuJoCo's figures, Warp's)."""
    spec = ClothSpec(friction_cloth=friction_cloth)
    return (flipped_corner(spec, Referee(), distance=D),
            warp_twins.flipped_corner(spec, radius=BALL_RADIUS, distance=D))


def _print_flaps(friction_cloth, r, w):
    def line(e):
        pressed = f" -> {e['coverage_pressed']:.3f} when pressed" if "coverage_pressed" in e else ""
        return (f"fold {e['reach_m'] * 100:.1f} cm, coverage {e['coverage_folded']:.3f}{pressed} -> {e['coverage_after']:.3f}; "
                f"ball {e['ball_m'] * 1000:.0f} mm, the layer under it {e['moved_below_m'] * 1000:.0f} mm "
                f"({e['moved_below_m'] / e['ball_m']:.2f}; {e['below_n']} vertices), the flap {e['moved_flap_m'] * 1000:.0f} mm, "
                f"the rest {e['moved_rest_m'] * 1000:.0f} mm")

    print(f"\nflap, cloth on cloth {friction_cloth}: MuJoCo {line(r)} ({r['cpu_per_sim_s']:.1f} CPU s per simulated s) "
          f"| Warp {line(w)}")


FLAP_CASES = [(SPEC.friction_cloth, 2), (0.2, 1)]


@pytest.mark.slow
@pytest.mark.parametrize("friction_cloth, layers", FLAP_CASES)
def test_a_press_on_a_flipped_corner_moves_the_layers_coulomb_says(friction_cloth, layers):
    """Coulomb on the pressed stack (pressed_stack_motion): with cloth on cloth 0.8 above the
    table's 0.26, the table gives way, so the layer under the flap moves with the ball (>= 0.75
    of its travel, FLAP_STACK_MOVES) and the fold stays folded (coverage within 0.03 of the
    folded one, FLAP_COVERAGE). The control, which fails if the engine's layers just stick:
    cloth on cloth 0.2, below the table's 0.26, and the flap slides over the layer under it,
    which stays (MuJoCo on 15 x 15: < 0.25 of the travel; the bar both engines must pass, which
    still separates "slides" from "stuck", < 0.5, FLAP_SLIDES: MuJoCo's 21 x 21 grid reads 0.32).
    The corner is laid folded (not lifted and dropped), 15 cm along the edges (Warp: 15.3 cm, its
    whole cells), the ball presses 2 cm inside the flap's tip and drags 8 cm towards the crease.
    MuJoCo's prediction here; the Warp towel's, and the agreement, in the next test (the same
    runs): Warp's fold does not stay folded, and a strict xfail there must not hide MuJoCo's."""
    assert pressed_stack_motion(ClothSpec(friction_cloth=friction_cloth), layers=2, force_n=4.0).moving_layers == layers
    r, w = _flaps(friction_cloth)
    _print_flaps(friction_cloth, r, w)
    assert r["below_n"] >= 1 and math.isfinite(r["moved_flap_m"])
    if layers == 2:
        assert r["moved_below_m"] >= FLAP_STACK_MOVES * r["ball_m"]
        assert abs(r["coverage_after"] - r["coverage_folded"]) < FLAP_COVERAGE
    else:
        assert r["moved_below_m"] < 0.25 * r["ball_m"]
        assert r["moved_below_m"] < FLAP_SLIDES * r["ball_m"]


@pytest.mark.slow
@pytest.mark.parametrize("friction_cloth, layers", FLAP_CASES)
def test_the_warp_towel_moves_the_layers_of_a_flipped_corner_as_mujoco(friction_cloth, layers):
    """The same runs as test_a_press_on_a_flipped_corner_moves_the_layers_coulomb_says, read on
    the Warp towel with the same bars (they agree when both pass): with cloth on cloth 0.8 the
    layer under the ball follows >= 0.75 of the travel and the coverage changes by < 0.03; with
    0.2 it follows < 0.5. The premise first: the fold is still folded (coverage within 0.03 of
    the laid one) once the ball has come down on it. (It held only once the hinges' shear
    diagonals pull in tension alone: pushing, the one crossing each cell of the fold line,
    squeezed from 12.7 to 3.5 mm, sprang the fold open before the ball came down.)"""
    r, w = _flaps(friction_cloth)
    _print_flaps(friction_cloth, r, w)
    assert w["healthy"] and w["below_n"] >= 1 and math.isfinite(w["moved_flap_m"])
    assert abs(w["coverage_pressed"] - w["coverage_folded"]) < FLAP_COVERAGE
    if layers == 2:
        assert w["moved_below_m"] >= FLAP_STACK_MOVES * w["ball_m"]
        assert abs(w["coverage_after"] - w["coverage_folded"]) < FLAP_COVERAGE
    else:
        assert w["moved_below_m"] < FLAP_SLIDES * w["ball_m"]


# AATCC 66 / ISO 2313 on untreated woven cotton (test_towel_plastic.py, conf/cloth/towel.yaml)
PUBLISHED_RECOVERY_DEG = (40.0, 90.0)
# Warp vs MuJoCo, fixed before MuJoCo's crease was run: within 30 deg of each other, the spread
# test_towel_plastic.py allows the Warp towel between its 10 mm and 5 mm grids
CREASE_TO_WARP_DEG = 30.0
ELASTIC_RECOVERY_DEG = 150.0  # with the yield off the crease springs (nearly) flat again


@functools.cache
def _mujoco_crease(plastic: bool, spacing_m: float = 0.005) -> dict:
    return crease_recovery(SPEC, Referee(), plastic=plastic, spacing_m=spacing_m)


MUJOCO_FINE_CREASE = pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "measured on 5 mm cells (21 x 21): MuJoCo 26.9 deg | Warp 54.4 deg: MuJoCo's below the published "
    "40-90 deg. With perfect plasticity each yielded hinge springs back by about the yield curvature x its "
    "cell, and the crease is narrower than a cell, so the recovery shrinks with the cell, MuJoCo's faster "
    "than Warp's (75.6 -> 26.9 deg against 67.6 -> 54.4 deg from 10 to 5 mm): the yield per unit length "
    "means the same on every grid, the crease's width does not"))


@pytest.mark.parametrize("cells", [11, pytest.param(21, marks=MUJOCO_FINE_CREASE)], ids=["10mm", "5mm"])
def test_a_pressed_crease_recovers_to_the_published_angle_on_mujoco_as_on_warp(cells):
    """Prediction (AATCC 66 / ISO 2313): a weightless 10 cm square of the towel folded flat in
    half (the upper leg laid back 3 mm above the lower, the fold line half-way up), both legs held
    2 s (every vertex farther than 1.5 cells from the fold line), then the lower leg alone 3 s,
    recovers to the angle crease-recovery tests give woven cotton, 40-90 deg out of 180
    (PUBLISHED_RECOVERY_DEG), with the bending yield on (MuJoCo: yield strain k_y t / 2, k_y = 85
    1/m). Both engines on the same grid, `cells` x `cells` (10 mm: near the towel's 9 mm; 5 mm).
    MuJoCo (checks.py crease_recovery): 2 ms, gravity 0, no self-collision, Rayleigh damping
    0.01 s, the held vertices made 1e4 kg heavy. Warp: backends/warp_cloth/crease.py, as
    test_towel_plastic.py runs it. They agree within CREASE_TO_WARP_DEG (30 deg), fixed before
    MuJoCo was run."""
    r = _mujoco_crease(True, 0.1 / (cells - 1))
    w = warp_twins.crease_recovery(SPEC, resolution=cells)
    print(f"\ncrease recovery, yield {SPEC.bending_yield_curvature_per_m:.0f} 1/m (published {PUBLISHED_RECOVERY_DEG}): "
          f"MuJoCo {r['spacing_m'] * 1000:.0f} mm cells {r['angle_deg']:.1f} deg (every 0.5 s: "
          f"{', '.join(f'{a:.1f}' for a in r['angles_deg'])}; pressed {r['pressed_deg']:.1f} deg, held drift "
          f"{r['held_drift_m'] * 1000:.3f} mm; {r['cpu_per_sim_s']:.1f} CPU s per simulated s) "
          f"| Warp {w['spacing_m'] * 1000:.0f} mm cells {w['angle_deg']:.1f} deg "
          f"(largest plastic set {w['plastic_set_per_m']:.0f} 1/m)")
    assert r["finite"] and r["held_drift_m"] < 1e-4 and r["pressed_deg"] < 5.0
    assert w["healthy"]
    lo, hi = PUBLISHED_RECOVERY_DEG
    assert lo <= w["angle_deg"] <= hi
    assert lo <= r["angle_deg"] <= hi
    assert abs(r["angle_deg"] - w["angle_deg"]) <= CREASE_TO_WARP_DEG


def test_an_elastic_crease_springs_back_flat_on_mujoco():
    """The control: the same crease on MuJoCo with the yield off (elastic: nothing sets) springs
    back far more, past ELASTIC_RECOVERY_DEG (150 deg): the yield is what keeps the crease."""
    r = _mujoco_crease(False)
    print(f"\nelastic crease: MuJoCo {r['spacing_m'] * 1000:.0f} mm cells {r['angle_deg']:.1f} deg (every 0.5 s: "
          f"{', '.join(f'{a:.1f}' for a in r['angles_deg'])}; pressed {r['pressed_deg']:.1f} deg; "
          f"{r['cpu_per_sim_s']:.1f} CPU s per simulated s)")
    assert r["finite"] and r["held_drift_m"] < 1e-4 and r["pressed_deg"] < 5.0
    assert r["angle_deg"] > ELASTIC_RECOVERY_DEG


# A fold pressed by a palm (test_towel_plastic.py test_a_fold_pressed_by_a_palm_stays_folded): the
# towel's last 8.5 cm folded back over it on the table, held 1 s, released; a set crease springs
# back with at most B k_y = 0.0090 N m/m < the flap's weight moment w L^2 / 2 = 0.0142 N m/m.
# Warp vs MuJoCo, fixed before MuJoCo's fold was run: both tips within 5 mm of where the palm left
# them 3 s after it lifts, with the yield on (the Warp test's bar)
PRESSED_FOLD_TIP_M = 0.005
PRESSED_FOLD_FLAP_M = 0.085
PRESSED_FOLD_STRIP_M = 0.045  # MuJoCo's strip (6 vertices wide): 0.1 m costs 24 CPU s per simulated s


@functools.cache
def _mujoco_fold(plastic: bool) -> dict:
    from backends.mujoco_towel.checks import pressed_fold

    return pressed_fold(SPEC, Referee(), plastic=plastic, flap_m=PRESSED_FOLD_FLAP_M, width_m=PRESSED_FOLD_STRIP_M)


def _print_fold(label: str, r: dict, w: dict) -> None:
    sx, sy, sz = r["tip_shift_m"]
    print(f"\npressed fold {PRESSED_FOLD_FLAP_M * 100:.1f} cm, {label}: MuJoCo {r['grid'][0]} x {r['grid'][1]} "
          f"({r['spacing_m'] * 1000:.2f} mm, flap {r['flap_m'] * 100:.2f} cm) tip moved {r['tip_moved_m'] * 1000:.1f} mm "
          f"(x {sx * 1000:.1f}, y {sy * 1000:.1f}, z {sz * 1000:.2f} mm; lift {r['tip_lift_m'] * 1000:.2f} mm; "
          f"{r['cpu_per_sim_s']:.1f} CPU s per simulated s) | Warp 40 x 40 tip moved {w['tip_moved_m'] * 1000:.1f} mm "
          f"(largest plastic set {w['plastic_set_per_m']:.0f} 1/m)")


MUJOCO_PRESSED_FOLD = pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "measured: MuJoCo (40 x 6 strip of the Warp grid, 8.97 mm, self-collision on) tip moved 8.9 mm | Warp "
    "0.7 mm. MuJoCo's flap does not lift (tip z -0.02 mm): it slides 8.4 mm sideways, along the fold line, "
    "most of it within 0.1 s of the palm lifting; the elastic fold slides 37 mm along y and 15 mm along x and "
    "lifts 0.5 mm. The same with a 3.5 mm gap, with flex radii 0.75 and 0.5 mm and with the fold line's "
    "vertices set back to make the crease edges unstretched. The push is the shell's passive force: 0.028 N "
    "along y on the flap at release, with elastic2d 'both' only ('stretch' alone: 0.003 N, which friction "
    "holds; 'bend' alone: 0). Likely cause: the 180 deg crease on flexcomp's (1, 1)-split cells, whose "
    "mirrored flap makes the crease's triangles chiral; the flap's friction on the layer under it "
    "(0.8 x 0.012 N) does not hold it"))


@MUJOCO_PRESSED_FOLD
def test_a_fold_pressed_by_a_palm_stays_folded_on_mujoco_as_on_warp():
    """Prediction (test_towel_plastic.py): with the yield on, the pressed crease has set and
    springs back with at most B k_y = 0.0090 N m/m, less than the flap's weight moment
    w L^2 / 2 = 0.0142 N m/m: the flap stays, its tip within PRESSED_FOLD_TIP_M (5 mm) of where the
    palm left it 3 s after the palm lifts. MuJoCo (checks.py pressed_fold): a 35 x 4.5 cm strip on
    the Warp towel's grid (8.97 mm cells, 40 x 6), on the table with gravity, self-collision on,
    2 ms, Rayleigh damping 0.01 s, the flap made 1e4 kg heavy and gravity-compensated while held.
    Warp: crease.py pressed_fold on the whole 40 x 40 towel. Agreement: both under 5 mm, fixed
    before MuJoCo was run."""
    r = _mujoco_fold(True)
    w = warp_twins.pressed_fold(SPEC, flap_m=PRESSED_FOLD_FLAP_M)
    _print_fold(f"yield {SPEC.bending_yield_curvature_per_m:.0f} 1/m", r, w)
    assert r["finite"] and r["held_drift_m"] < 1e-4 and r["plastic_after_press"] > 0.0
    assert w["healthy"] and w["tip_moved_m"] < PRESSED_FOLD_TIP_M
    assert r["tip_moved_m"] < PRESSED_FOLD_TIP_M


def test_an_elastic_pressed_fold_moves_on_mujoco_as_on_warp():
    """The control: the same fold with the yield off (elastic hinges, nothing sets) pushes with
    ~B pi / h = 0.037 N m/m, more than the weight's moment: its tip moves farther than
    PRESSED_FOLD_TIP_M (5 mm) on both (Warp 9.2 mm, its test's control). MuJoCo's figure is
    printed with its components: it moves the flap along the fold line, not up (see
    MUJOCO_PRESSED_FOLD)."""
    r = _mujoco_fold(False)
    w = warp_twins.pressed_fold(SPEC, flap_m=PRESSED_FOLD_FLAP_M, plastic=False)
    _print_fold("elastic", r, w)
    assert r["finite"] and r["held_drift_m"] < 1e-4 and r["plastic_max"] == 0.0
    assert w["healthy"] and w["tip_moved_m"] > PRESSED_FOLD_TIP_M
    assert r["tip_moved_m"] > PRESSED_FOLD_TIP_M
