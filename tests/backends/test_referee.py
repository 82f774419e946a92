"""The towel's behaviour checks on MuJoCo 4.0's flex towel, the referee the Warp towel is compared
with (issue 36 item 3; backends/mujoco_towel). Each test states what physics predicts, prints
MuJoCo's figure and asserts the prediction. The figures, the tolerances proposed for comparing
the Warp towel with them and why, and the contact settings that hold are in
experiments/paper-study/towel/referee/README.md."""

from __future__ import annotations

import math

import pytest

pytest.importorskip("mujoco")

from backends.mujoco_towel.checks import (  # noqa: E402
    Towel,
    cantilever,
    drag_check,
    flipped_corner,
    ruck_release,
)
from backends.mujoco_towel.model import Referee, shell_constants  # noqa: E402
from flatten.cloth import GRAVITY, ClothSpec, cantilever_chord_angle, pressed_stack_motion  # noqa: E402

SPEC = ClothSpec()
D = 0.08  # drag distance (m)
TABLE_PULL = SPEC.friction_table * SPEC.weight_n  # sliding the towel alone: 0.125 N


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
    """Peirce's cantilever (as backends/warp_cloth/cantilever.py runs it): a 6 cm-wide strip
    held over 2 cm droops its free 6 cm to the heavy elastica's 41.5 deg when c = 3 cm, and
    Peirce's formula reads c back. MuJoCo's hinges converge to it at first order in the cell:
    c 2.63 / 2.71 / 2.79 / 2.82 / 2.85 / 2.87 cm at 10 / 7.5 / 5 / 4 / 3 / 2.5 mm cells, ~2.95 cm
    extrapolated. So at 4 mm cells it must read 3 cm within 10 %."""
    r = cantilever(SPEC, Referee(flex_radius=0.001), spacing_m=0.004)
    print(f"\nMuJoCo cantilever, 4 mm cells: free {r['free_m'] * 100:.1f} cm, chord {r['chord_deg']:.1f} deg (elastica "
          f"{cantilever_chord_angle(r['free_m'], SPEC.bending_length_m):.1f}), c {r['bending_length_m'] * 100:.2f} cm; "
          f"{r['cpu_per_sim_s']:.2f} CPU s per simulated s")
    assert r["tip_motion_last_half_s_m"] < 1e-4  # at rest
    assert r["bending_length_m"] == pytest.approx(SPEC.bending_length_m, rel=0.10)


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


def _drag(**kw):
    r = drag_check(SPEC, Referee(), distance=D, **kw)
    print(f"\nMuJoCo, {kw}: ball {r['ball_m'] * 1000:.1f} mm, patch {r['patch_m'] / r['ball_m']:.2f} of it, "
          f"centroid {r['centroid_m'] / r['ball_m']:.2f}, coverage {r['coverage_before']:.3f} -> {r['coverage_after']:.3f}, "
          f"height after {r['height_after_m'] * 1000:.1f} mm, pull on the ball {r['pull_n']:.3f} N at press "
          f"{r['press_n']:.2f} N (table normal {r['table_n']:.2f} N); {r['cpu_per_sim_s']:.1f} CPU s per simulated s")
    return r


@pytest.mark.parametrize("start, direction", [
    ((0.0, 0.115), (0.0, 1.0)),
    pytest.param((0.115, 0.03), (1.0, 0.0), marks=pytest.mark.slow),
    pytest.param((-0.08, -0.08), (-1.0, -1.0), marks=pytest.mark.slow)])
def test_a_flat_towel_dragged_outward_moves_whole_with_the_finger(start, direction):
    """Coulomb: the ball at 4 N grips with 1.1 x 4 = 4.4 N; the table holds the towel with
    0.26 x (4 N + 0.48 N) = 1.17 N (the press goes through the patch to the table), so the grip
    holds: the patch and the towel's centroid move with the ball (>= 0.95 of its travel), the
    towel stays flat (coverage >= 0.98, nothing over 3 mm), and the pull on the ball is the
    table's kinetic friction, 0.26 x 4.48 = 1.17 N, within 10 %."""
    r = _drag(start=start, direction=direction)
    assert r["ball_bottom_min_m"] > 0.0005  # the ball stayed on the cloth
    assert r["patch_m"] >= 0.95 * r["ball_m"] and r["centroid_m"] >= 0.95 * r["ball_m"]
    assert r["coverage_after"] >= 0.98 and r["height_after_m"] < 0.003
    assert r["pull_n"] == pytest.approx(SPEC.friction_table * (4.0 + SPEC.weight_n), rel=0.10)


@pytest.mark.parametrize("force, slips", [pytest.param(0.1, True, marks=pytest.mark.slow), (0.5, False)])
def test_the_finger_slips_only_where_coulomb_says(force, slips):
    """Coulomb: the grip mu_f F holds while the table's hold mu_t (F + W) is smaller:
    0.11 N against 0.151 N at F = 0.1 N (it slips, the towel stays: centroid < 0.3 of the drag),
    0.55 N against 0.255 N at F = 0.5 N (it holds: centroid >= 0.95 of the ball's travel)."""
    grip, hold = SPEC.friction_finger * force, SPEC.friction_table * (force + SPEC.weight_n)
    assert (grip < hold) == slips
    r = _drag(press_n=force)
    print(f"grip {grip:.3f} N vs the table's hold {hold:.3f} N")
    if slips:
        assert r["centroid_m"] < 0.3 * D
    else:
        assert r["centroid_m"] >= 0.95 * r["ball_m"]


def test_a_released_ruck_flattens():
    """Vella, Boudaoud and Adda-Bedia (PRL 2009): a released ruck flattens unless its compression
    is past a critical value; the heavy elastica (docs/towel.md) says a ruck of 5 cm excess on
    c = 3 cm pushes the towel apart harder than a 0.26 table can hold any side shorter than 34 cm,
    and this ruck leaves 7.2 cm of towel a side. So the ruck, laid unstretched at 62 mm high and let go,
    is under 6 mm (2 thicknesses) 1.2 s later and the towel spans its length again. (On 0.8 and
    1.2 tables the 15 x 15 grid, which bends like c = 2.2 cm, keeps it: not asserted; see
    experiments/paper-study/towel/referee/README.md.)"""
    r = ruck_release(SPEC, Referee())
    heights = ", ".join(f"{h * 1000:.1f}" for h in r["heights_m"])
    print(f"\nMuJoCo ruck, every 0.1 s: {heights} mm; span {r['span_start_m'] * 100:.1f} -> {r['span_m'] * 100:.1f} cm, "
          f"coverage {r['coverage']:.3f}; {r['cpu_per_sim_s']:.1f} CPU s per simulated s")
    assert r["heights_m"][0] > 0.04
    assert r["heights_m"][-1] < 0.006 and r["span_m"] > SPEC.size_m - 0.005 and r["coverage"] > 0.99


@pytest.mark.slow
@pytest.mark.parametrize("friction_cloth, layers", [(SPEC.friction_cloth, 2), (0.2, 1)])
def test_a_press_on_a_flipped_corner_moves_the_layers_coulomb_says(friction_cloth, layers):
    """Coulomb on the pressed stack (pressed_stack_motion): with cloth on cloth 0.8 above the
    table's 0.26, the table gives way, so the layer under the flap moves with the ball (>= 0.75
    of its travel) and the fold stays folded (coverage within 0.03 of the folded one). The
    control, which fails if the engine's layers just stick: cloth on cloth 0.2, below the table's
    0.26, and the flap slides over the layer under it, which stays (< 0.25 of the travel). (The
    ball presses 2 cm inside the flap's tip, drags towards the crease.)"""
    spec = ClothSpec(friction_cloth=friction_cloth)
    assert pressed_stack_motion(spec, layers=2, force_n=4.0).moving_layers == layers
    r = flipped_corner(spec, Referee(), distance=D)
    print(f"\nMuJoCo flap, cloth on cloth {friction_cloth}: fold {r['reach_m'] * 100:.0f} cm, coverage "
          f"{r['coverage_folded']:.3f} -> {r['coverage_after']:.3f}; ball {r['ball_m'] * 1000:.0f} mm, the layer under it "
          f"{r['moved_below_m'] * 1000:.0f} mm "
          f"({r['below_n']} vertices), the flap {r['moved_flap_m'] * 1000:.0f} mm, the rest {r['moved_rest_m'] * 1000:.0f} mm; "
          f"{r['cpu_per_sim_s']:.1f} CPU s per simulated s")
    assert r["below_n"] >= 1
    if layers == 2:
        assert r["moved_below_m"] >= 0.75 * r["ball_m"]
        assert abs(r["coverage_after"] - r["coverage_folded"]) < 0.03
    else:
        assert r["moved_below_m"] < 0.25 * r["ball_m"]
    assert math.isfinite(r["moved_flap_m"])
