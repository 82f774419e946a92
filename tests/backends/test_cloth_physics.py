"""Physical checks of the Warp cloth of the SAPIEN workcell (CPU, no renderer needed)."""

from __future__ import annotations

import dataclasses
import math
import os
import time
from pathlib import Path

import numpy as np
import pytest

wp = pytest.importorskip("warp")

import yaml  # noqa: E402

from backends.sapien.workcell import slide_palms  # noqa: E402
from backends.sim.cloth_health import sink_limit  # noqa: E402
from backends.warp_cloth.bench import bench_cloth  # noqa: E402
from backends.warp_cloth.cantilever import hang_flap  # noqa: E402
from backends.warp_cloth.cloth import WarpCloth  # noqa: E402
from backends.warp_cloth.params import ClothParams, Finger  # noqa: E402
from flatten.cloth import (  # noqa: E402
    ClothSpec,
    cantilever_chord_angle,
    peirce_bending_length,
    pressed_stack_motion,
    ruck_opening_height,
)
from flatten.operators import CrumpleMotion, Palm, PalmGesture  # noqa: E402

CONF = Path(__file__).resolve().parents[2] / "conf"

DT = 1.0 / 60.0  # the workcell's control step
R = 0.012  # fingertip ball radius
D = 0.08  # drag distance


def press_drag(cloth: WarpCloth, start_xy, direction, distance, *, radius=R, speed=0.05, press_gap=0.0005,
               hover=0.03, settle=1.0, on_step=None, force=None):
    """Lower the ball onto the cloth (bottom `press_gap` above the table), drag it by
    `distance` along `direction`, lift it, let the cloth settle."""
    low = cloth.table_z + radius + press_gap
    c = np.array([start_xy[0], start_xy[1], low + hover])
    d = np.array([direction[0], direction[1], 0.0], dtype=float)
    d /= np.linalg.norm(d)

    def go(target, spd):
        nonlocal c
        while True:
            delta = target - c
            length = np.linalg.norm(delta)
            if length < 1e-9:
                return
            vel = delta / length * min(length, spd * DT) / DT
            cloth.step(DT, Finger(c.copy(), radius, vel, force=force))
            c = c + vel * DT
            if on_step is not None:
                on_step(cloth, c)

    go(np.array([c[0], c[1], low]), speed)
    for _ in range(6):  # rest pressed, as the arm does before dragging
        cloth.step(DT, Finger(c.copy(), radius, np.zeros(3), force=force))
        if on_step is not None:
            on_step(cloth, c)
    go(c + d * distance, speed)
    go(np.array([c[0], c[1], low + hover]), speed)
    for _ in range(round(settle / DT)):
        cloth.step(DT)


def fold_corner(cloth: WarpCloth, reach=0.14, lift=0.04, settle=1.0):
    """SoftGym-style pick-lift-move-drop of the corner at the lowest x, y: the corner ends up
    folded over the cloth, `reach` along the diagonal."""
    n = cloth.params.resolution
    ids = np.array([0, 1, n])  # the corner and its two neighbours, like a pinch grasp
    x = cloth.positions()
    start = x[ids].copy()
    diag = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    path = [(0.6, np.array([0, 0, lift])), (1.6, diag * reach + [0, 0, lift]), (0.6, diag * reach + [0, 0, 0.005])]
    prev = np.zeros(3)
    for duration, offset in path:
        steps = round(duration / DT)
        for k in range(1, steps + 1):
            cloth.grab(ids, start + prev + (offset - prev) * k / steps)
            cloth.step(DT)
        prev = offset
    cloth.release()
    for _ in range(round(settle / DT)):
        cloth.step(DT)


@pytest.fixture(scope="module")
def params():
    return ClothParams()


@pytest.fixture()
def cloth(params):
    c = WarpCloth(params, center_xy=(0.0, 0.0), table_z=0.0)
    c.reset_flat()
    return c


# --------------------------------------------------------------------------- params


def test_params_validation_names_the_field():
    with pytest.raises(ValueError, match=r"ClothParams.resolution must be >= 2, got 0"):
        ClothParams(resolution=0)
    with pytest.raises(ValueError, match=r"ClothParams.mass_kg must be > 0"):
        ClothParams(mass_kg=-1.0)
    with pytest.raises(ValueError, match=r"ClothParams.cloth_table_friction must be finite"):
        ClothParams(cloth_table_friction=float("nan"))
    with pytest.raises(ValueError, match=r"ClothParams.iterations must be an int"):
        ClothParams(iterations=1.5)
    with pytest.raises(ValueError, match=r"ClothParams.thickness must be < the vertex spacing"):
        ClothParams(thickness=0.02)
    for f in dataclasses.fields(ClothParams):  # every field rejects garbage with its own name
        with pytest.raises(ValueError, match=rf"ClothParams.{f.name} "):
            ClothParams(**{f.name: "x"})


def test_finger_validation():
    with pytest.raises(ValueError, match="radius"):
        Finger(np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="finite"):
        Finger(np.array([np.nan, 0, 0]), 0.01)


# --------------------------------------------------------------------------- basics


def test_mesh_and_flat_state(cloth, params):
    n = params.resolution
    assert cloth.grid_shape == (n, n)
    x = cloth.positions()
    assert x.shape == (n * n, 3)
    f = cloth.faces()
    assert f.shape == (2 * (n - 1) ** 2, 3) and f.dtype == np.int32
    assert cloth.vertex_normals()[:, 2].min() > 0.999  # counter-clockwise seen from above
    assert cloth.coverage_area() == pytest.approx(cloth.flat_area(), rel=0.01)
    assert cloth.health() is None


def test_flat_cloth_rests_and_does_not_sink(cloth, params):
    x0 = cloth.positions()
    for _ in range(120):
        cloth.step(DT)
    x = cloth.positions()
    assert np.abs(x - x0).max() < 1e-4
    assert x[:, 2].min() >= cloth.table_z + params.thickness / 2 - 1e-6
    assert cloth.health() is None


def test_dropped_cloth_lands_flat_on_the_table(cloth, params):
    x0 = cloth.positions()
    cloth.set_positions(x0 + [0.0, 0.0, 0.05])
    for _ in range(90):
        cloth.step(DT)
    x = cloth.positions()
    assert x[:, 2].max() < cloth.table_z + params.thickness  # landed, no bounce, no sink
    assert x[:, 2].min() > cloth.table_z
    assert np.abs(x[:, :2] - x0[:, :2]).max() < 0.005
    assert cloth.health() is None


def test_deterministic(params):
    def run():
        c = WarpCloth(params)
        c.reset_flat()
        press_drag(c, (0.0, 0.1), (0.0, -1.0), 0.03, settle=0.2)
        return c.positions()

    a, b = run(), run()
    assert np.abs(a - b).max() <= 1e-6


# --------------------------------------------------------------------------- the towel under a finger
# The towel of conf/cloth/towel.yaml: 0.35 m square, 0.40 kg/m2, so it weighs W = 0.48 N; Coulomb
# coefficients cloth-table 0.26, cloth-cloth 0.8, finger-cloth 1.1; the finger presses F = 4 N.

W = ClothSpec().weight_n
PRESS = 4.0  # N
TABLE_PULL = ClothSpec().friction_table * W  # 0.125 N: what sliding the whole towel takes
GRIP_HEADROOM = (ClothSpec().friction_finger - ClothSpec().friction_table) * PRESS  # 3.4 N


def test_the_towels_parameters_are_the_defaults():
    """ClothParams() is the towel (from_spec of conf/cloth/towel.yaml), and the YAML is ClothSpec()."""
    towel = yaml.safe_load((CONF / "cloth" / "towel.yaml").read_text())
    assert ClothSpec(**towel) == ClothSpec()
    assert ClothParams.from_spec(ClothSpec()) == ClothParams()
    cotton = ClothParams.from_spec(ClothSpec(**yaml.safe_load((CONF / "cloth" / "cotton.yaml").read_text())))
    assert cotton.mass_kg == pytest.approx(0.15 * 0.35 ** 2) and cotton.bend_compliance > ClothParams().bend_compliance


def test_the_elastica_reads_back_peirces_bending_length():
    """Peirce defines the bending length c by the cantilever whose chord droops 41.5 deg at a
    free length of 2c; his formula reads c back off any (length, angle) within 2 % up to 2c."""
    assert cantilever_chord_angle(0.06, 0.03) == pytest.approx(41.5, abs=0.2)
    for length in (0.03, 0.045, 0.06):
        assert peirce_bending_length(length, cantilever_chord_angle(length, 0.03)) == pytest.approx(0.03, rel=0.02)
    # beyond the formula's range (0, 90) deg: its limits, real numbers (a flap hanging past plumb)
    assert peirce_bending_length(0.06, 95.0) == 0.0 and peirce_bending_length(0.06, 0.0) == math.inf


SPRINGS_TOO_SOFT = pytest.mark.xfail(
    strict=True, raises=AssertionError,
    reason="the skip-one bending springs have no stiffness at the few degrees a hinge turns in a drape "
    "(energy ~ t^4, matched to the cloth at a right angle): the flap hangs at 87.7 deg, a bending length of 0.96 cm "
    "against the towel's 3 cm")


@pytest.mark.parametrize("bending", [pytest.param("springs", marks=SPRINGS_TOO_SOFT), "hinges"])
def test_a_cantilevered_flap_droops_as_peirces_test_says(bending):
    """Peirce's cantilever (ASTM D1388), the measurement the towel's bending length comes from:
    a strip of free length L clamped horizontally droops, by the heavy elastica, to a chord angle
    that depends on L / c only (41.5 deg at L = 2c). Hanging the last 6 cm of the towel, the angle
    read back through Peirce's formula must give the towel's c = 3 cm within 15 % (the grid's
    9 mm cells: 7 hinges over the flap). The hinges measured 38.5 deg, c = 3.33 cm at their 1/2400 s
    substep (44.3 deg, 3.09 cm at 1/1200 s)."""
    cloth = WarpCloth(ClothParams.from_spec(ClothSpec(), bending=bending), center_xy=(0.0, 0.0), table_z=0.0)
    cloth.reset_flat()
    free, angle = hang_flap(cloth, 0.06)
    spec = ClothSpec()
    c = peirce_bending_length(free, angle)
    print(f"\n{bending}: flap of {free * 100:.2f} cm: chord {angle:.1f} deg (the elastica with c = "
          f"{spec.bending_length_m * 100:.1f} cm: {cantilever_chord_angle(free, spec.bending_length_m):.1f} deg), "
          f"bending length {c * 100:.2f} cm")
    assert c == pytest.approx(spec.bending_length_m, rel=0.15)
    assert cloth.health() is None


SPRINGS_SUBSTEP_DEPENDENT = pytest.mark.xfail(
    strict=True, raises=AssertionError,
    reason="the skip-one springs' stiffness at small angles is the discretisation's: the cantilever "
    "reads 0.96 cm at the engine's 1/1200 s, 0.76 cm at 1/2400 s and 0.60 cm at 1/4800 s (cloth_convergence.py)")


@pytest.mark.parametrize("bending", [pytest.param("springs", marks=SPRINGS_SUBSTEP_DEPENDENT), "hinges"])
def test_the_cantilever_reads_the_same_bending_length_at_half_the_substep(bending):
    """XPBD converges to the cloth's own stiffness as its substep shrinks: a bending model that
    is the towel's, not the solver's, droops the same at the engine's substep and at half of it.
    Peirce's cantilever (6 cm flap) must read the same bending length c within 5 % at both
    (the hinges: 3.33 cm at their 1/2400 s, 3.41 cm at 1/4800 s)."""
    readings = []
    for halve in (False, True):
        default = ClothParams.from_spec(ClothSpec(), bending=bending).substep_dt
        params = ClothParams.from_spec(ClothSpec(), bending=bending, substep_dt=default / (2.0 if halve else 1.0))
        cloth = WarpCloth(params, center_xy=(0.0, 0.0), table_z=0.0)
        cloth.reset_flat()
        free, angle = hang_flap(cloth, 0.06)
        readings.append((params.substep_dt, peirce_bending_length(free, angle)))
        assert cloth.health() is None
    print(f"\n{bending}: " + ", ".join(f"c {c * 100:.2f} cm at 1/{1 / dt:.0f} s" for dt, c in readings))
    assert readings[1][1] == pytest.approx(readings[0][1], rel=0.05)


def test_a_palm_push_rucks_a_flat_towel_on_hinges():
    """Coulomb, the operators' push on a towel laid perfectly flat: the holding palm grips with
    0.6 x 10 N = 6 N, while buckling the towel into a ruck ~15 cm long takes an Euler load of
    4 pi^2 G / l^2 x 0.35 m ~ 0.07 N and sliding it whole 0.125 N. So the held side stays put
    (within 1 cm) and the 5 cm the pushing palm travels rise into a ruck (above 3 cm high).
    At the springs' 1/1200 s substep with one sweep the hinges did neither: the held palm let
    go and the towel slid 55 mm whole, flat (the reason HINGE_SUBSTEP_DT is 1/2400 s)."""
    cloth = WarpCloth(ClothParams.from_spec(ClothSpec(), bending="hinges"))
    cloth.reset_flat()
    n = cloth.params.resolution
    far_edge = cloth.positions().reshape(n, n, 3)[:, -1, 0].copy()
    gesture = PalmGesture("push", (Palm((0.08, 0.5), (0.05, 0.0)), Palm((0.85, 0.5))))
    slide_palms(cloth, gesture, CrumpleMotion(), settle_s=0.0)
    held = cloth.positions()[:, 2].max()
    moved = float((cloth.positions().reshape(n, n, 3)[:, -1, 0] - far_edge).mean())
    print(f"\nhinges at 1/{1 / cloth.params.substep_dt:.0f} s, flat towel pushed 5 cm: ruck {held * 1000:.1f} mm high, "
          f"the held edge moved {moved * 1000:.1f} mm")
    assert held > 0.03
    assert abs(moved) < 0.01
    assert cloth.health() is None


@pytest.mark.slow
def test_a_folded_corner_let_go_on_hinges_opens_and_comes_to_rest_alike_at_half_the_substep():
    """A corner laid 25 cm along the diagonal and let go, not pressed: its loop bends a few
    bending lengths wide (curvature ~ 1/c = 33 1/m), below the towel's yield curvature
    (cloth.bending_yield_curvature_per_m, 85 1/m), so nothing sets and the loop's elastic moment
    lays the flap back (R back above 0.99); Coulomb friction only takes energy out, so 5 s after
    the hand let go every vertex is slower than the 2 mm/s below which the SAPIEN cell calls the
    towel at rest. The same at the hinges' substep and at half of it: the outcome is the
    physics', not the solver's (a pressed fold, which does set, is tests/backends/test_towel_plastic.py's)."""
    outcomes = []
    for halve in (False, True):
        params = ClothParams.from_spec(ClothSpec(), bending="hinges")
        params = ClothParams.from_spec(ClothSpec(), bending="hinges", substep_dt=params.substep_dt / (2 if halve else 1))
        cloth = WarpCloth(params, center_xy=(0.0, 0.0), table_z=0.0)
        cloth.reset_flat()
        fold_corner(cloth, reach=0.25, settle=5.0)
        x0 = cloth.positions()
        cloth.step(DT)
        speed = np.linalg.norm(cloth.positions() - x0, axis=1) / DT
        r = cloth.coverage_area() / cloth.flat_area()
        print(f"\nhinges at 1/{1 / params.substep_dt:.0f} s, corner folded 25 cm and let go: R {r:.3f}, after 5 s "
              f"the fastest vertex moves {speed.max() * 1000:.2f} mm/s")
        assert cloth.health() is None
        assert speed.max() < 0.002
        outcomes.append(r > 0.99)
    assert outcomes == [True, True]


def test_dahl_ratio_sets_the_stiffness_of_the_hinges_friction_spring():
    spec = ClothSpec()
    engine = ClothParams.from_spec(spec, bending="hinges")
    stiff = ClothParams.from_spec(spec, bending="hinges", dahl_ratio=100.0)
    hinge_k = 1.0 / engine.bend_compliance
    assert engine.bend_friction_compliance == pytest.approx(1.0 / (4.0 * hinge_k))
    assert stiff.bend_friction_compliance == pytest.approx(1.0 / (100.0 * hinge_k))
    assert stiff.bend_friction_n == engine.bend_friction_n  # the friction itself is the cloth's


def test_a_pushed_ruck_on_the_towels_hinges_flattens_once_released():
    """Dahl's model: a released bend first gives back 2 HB / (r B) of curvature (r the friction
    spring's ratio to the hinge's), then keeps curvatures up to HB / B. A palm pushing the -x
    side 5 cm in while the other holds the +x side rucks a towel laid with a 2 mm bump (~50 mm
    high); the ruck's bends are ~10-40 1/m. With the towel's 2HB/B = 80 1/m and the engine's
    r = 4 the give is 20 1/m, so the ruck springs back almost elastically, and the table (0.26)
    would need ~34 cm of towel a side to hold its thrust (the heavy elastica): it flattens, at
    every cloth substep from 1/1000 to 1/2000 s (`hinge_bending.py`). (A stiffer, stronger
    friction, 100x and 300 1/m, keeps 43 mm of it at the engine's 1/1200 s but 19 mm at 1/2000
    s: not converged, so not asserted.)"""
    cloth = WarpCloth(ClothParams.from_spec(ClothSpec(), bending="hinges"))
    cloth.reset_flat()
    x = cloth.positions()
    across = x[:, 0] - x[:, 0].mean()
    x[:, 2] += 0.002 * np.cos(np.pi * across / 0.06) ** 2 * (np.abs(across) < 0.03)
    cloth.set_positions(x)
    for _ in range(30):
        cloth.step(DT)
    gesture = PalmGesture("push", (Palm((0.08, 0.5), (0.05, 0.0)), Palm((0.85, 0.5))))
    slide_palms(cloth, gesture, CrumpleMotion(), settle_s=0.0)
    held = cloth.positions()[:, 2].max()
    for _ in range(72):  # 1.2 s after the palms let go
        cloth.step(DT)
    after = cloth.positions()[:, 2].max()
    r = cloth.coverage_area() / cloth.flat_area()
    print(f"\nhinges, 2HB/B 80 1/m, Dahl 4x: ruck {held * 1000:.1f} mm while held, {after * 1000:.1f} mm 1.2 s after, "
          f"R {r:.3f}")
    assert held > 0.04 and cloth.health() is None
    assert after < 0.006 and r > 0.995


@pytest.mark.parametrize("start, direction", [((0.0, 0.115), (0.0, 1.0)), ((0.115, 0.03), (1.0, 0.0)),
                                              ((-0.08, -0.08), (-1.0, -1.0))])
def test_a_flat_towel_dragged_outward_moves_whole_with_the_finger(start, direction):
    """Coulomb: sliding the whole towel takes 0.26 x 0.48 N = 0.125 N, far below the grip's
    headroom (1.1 - 0.26) x 4 N = 3.4 N. So the finger does not slip, the patch under it moves
    the full 8 cm, the towel behind follows as a whole (its centroid ~8 cm) and stays flat
    (R >= 0.98); the pull across the patch's edge (`grip()`) is the towel's table friction,
    ~0.125 N, and the finger drags with that and the table's friction under the pressed patch,
    0.26 x (4 N + 0.48 N) = 1.165 N in all (`finger_pull()`; MuJoCo reads 1.166 N, test_referee.py)."""
    cloth = WarpCloth(ClothParams())
    cloth.reset_flat()
    x0 = cloth.positions()
    under = np.hypot(x0[:, 0] - start[0], x0[:, 1] - start[1]) < R
    log, pulls = [], []

    def on_step(c: WarpCloth, _) -> None:
        log.append(c.grip())
        pulls.append(c.finger_pull())

    press_drag(cloth, start, direction, D, on_step=on_step)
    d = np.array(direction, float) / np.linalg.norm(direction)
    moved = cloth.positions() - x0
    patch, centroid = float(moved[under, :2].mean(axis=0) @ d), float(moved[:, :2].mean(axis=0) @ d)
    r = cloth.coverage_area() / cloth.flat_area()
    pull = max(f for f, _ in log)
    dragging = float(np.median(pulls[len(pulls) // 2:]))
    coulomb = ClothSpec().friction_table * (PRESS + W)
    print(f"\nflat towel, {D} m outward: patch {patch / D:.2f} d, centroid {centroid / D:.2f} d, R {r:.3f}, "
          f"grip pull {pull:.3f} N (Coulomb {TABLE_PULL:.3f} N, headroom {GRIP_HEADROOM:.2f} N), "
          f"the finger's pull {dragging:.3f} N (Coulomb {coulomb:.3f} N), slipped {any(s for _, s in log)}")
    assert not any(s for _, s in log)
    assert patch >= 0.95 * D and centroid >= 0.9 * D
    assert r >= 0.98
    assert pull == pytest.approx(TABLE_PULL, rel=0.3)
    assert dragging == pytest.approx(coulomb, rel=0.05)
    assert cloth.health() is None


@pytest.mark.parametrize("force, slips", [(0.1, True), (0.5, False)])
def test_the_finger_slips_only_where_coulomb_says(force, slips):
    """Coulomb: the grip holds while the pull of the dragged towel (0.125 N) stays below
    (mu_finger - mu_table) x F: 0.084 N at F = 0.1 N (it slips, the towel stays), 0.42 N at
    F = 0.5 N (it holds, the towel comes along)."""
    cloth = WarpCloth(ClothParams())
    cloth.reset_flat()
    x0 = cloth.positions()
    log = []
    press_drag(cloth, (0.0, 0.115), (0.0, 1.0), D, on_step=lambda c, _: log.append(c.grip()), force=force)
    centroid = float((cloth.positions() - x0)[:, 1].mean())
    print(f"\nF = {force} N: headroom {(1.1 - 0.26) * force:.3f} N vs pull {TABLE_PULL:.3f} N; slipped "
          f"{any(s for _, s in log)}, centroid moved {centroid / D:.2f} d")
    assert any(s for _, s in log) == slips
    assert (centroid < 0.3 * D) if slips else (centroid > 0.9 * D)


def push_ruck(cloth: WarpCloth, push_m: float = 0.05) -> float:
    """A palm pushes the patch 3 cm inside the -x edge 5 cm towards the middle while the other
    palm holds the cloth near the +x edge (a person rucking a towel). Returns the ruck's x."""
    slide_palms(cloth, PalmGesture("push", (Palm((0.08, 0.5), (push_m, 0.0)), Palm((0.85, 0.5)))),
                CrumpleMotion(), settle_s=0.6)
    n = cloth.params.resolution
    x = cloth.positions()
    col = int(np.argmax(x[:, 2].reshape(n, n).max(axis=0)))
    return float(x[:, 0].reshape(n, n)[:, col].mean())


@pytest.mark.parametrize("palm_force_n", [10.0, 1.0e4])
def test_palms_pulled_apart_slide_over_the_towel_once_it_pulls_harder_than_they_hold(palm_force_n):
    """Coulomb for a hand: a palm pressing with F holds its patch against mu_skin F of pull (0.6 x
    10 N = 6 N). Two palms moving 8 cm apart would stretch the 14 cm of towel between them by
    more than half, ~2800 N/m or ~200 N on a 7 cm palm: they slide over the cloth long before,
    within a step or two, and no edge stretches more than under a plain push (~1.1x next to a
    held patch). A hand that held with 6000 N would stretch it until the cloth's limits trip."""
    cloth = WarpCloth(ClothParams.from_spec(ClothSpec()), center_xy=(0.5, 0.0))
    apart = PalmGesture("pull", (Palm((0.3, 0.5), (-0.04, 0.0)), Palm((0.7, 0.5), (0.04, 0.0))))
    stretch = []
    original_step = cloth.step

    def step(dt, finger=None):
        original_step(dt, finger)
        stretch.append(cloth.max_stretch())

    cloth.step = step
    slide_palms(cloth, apart, CrumpleMotion(palm_force_n=palm_force_n), settle_s=0.3)
    grip = ClothSpec().friction_skin * palm_force_n
    print(f"\npalm grip {grip:.0f} N: largest edge {max(stretch):.3f}x its rest length, health {cloth.health()}")
    if palm_force_n < 100:
        assert max(stretch) < 1.2 and cloth.health() is None
    else:
        assert max(stretch) > 1.5


def middle_row_length(cloth: WarpCloth) -> float:
    n = cloth.params.resolution
    row = cloth.positions().reshape(n, n, 3)[n // 2, :, 0]
    return float(row.max() - row.min())


def crest_height(x: np.ndarray, table_z: float, thickness: float) -> float:
    """The ruck's height: the highest vertex above where a vertex lying flat sits."""
    return float(x[:, 2].max() - table_z - thickness / 2)


def test_a_drag_away_from_a_ruck_slides_the_towel_once_the_crest_holds_more_than_the_table():
    """Coulomb, with the towel's numbers. The finger grips with (1.1 - 0.26) x 4 N = 3.4 N to
    spare: it carries the cloth under it whatever the cloth pulls back. The cloth beyond the
    ruck, L_b of the towel's length, slides once the pull across the ruck reaches its friction,
    0.26 q L_b per unit width (q = 3.92 N/m^2; ~0.25 N/m for L_b ~ 25 cm, 0.09 N over the 0.35 m,
    the whole towel's 0.125 N at most). The pull T opens the ruck by bending its crest, height
    h, with the moment T h; the bending hysteresis holds a bend up to HB = 40 1/m x B =
    4.2e-3 N m/m (2HB/B = 80 1/m), and a bend that has yielded one way (the push) unbends only
    at HB. So the ruck opens while T h >= HB at T below the table's hold, i.e. while its crest
    stands higher than h* = HB / (0.26 q L_b) (~17 mm); below h* the pull reaches the cloth
    beyond first and the towel slides with the finger, the ruck kept. Predicted: the ruck keeps
    at least half of min(h0, h*) after a 5 cm drag, and the cloth beyond moves by the drag less
    what the ruck gave back (within 20 %). An elastic ruck (HB = 0: h* = 0) opens whole first."""
    spec = ClothSpec()
    cloth = WarpCloth(ClothParams())
    cloth.reset_flat()
    thickness = cloth.params.thickness
    ruck_x = push_ruck(cloth)
    x1 = cloth.positions()
    h0 = crest_height(x1, cloth.table_z, thickness)
    slack = cloth.params.size_m - middle_row_length(cloth)
    beyond = x1[:, 0] > ruck_x + 0.03
    length_beyond = float(x1[beyond, 0].max() - x1[beyond, 0].min())
    h_star = ruck_opening_height(spec, length_beyond)
    drag = 0.05
    press_drag(cloth, (0.5 * (x1[:, 0].min() + ruck_x), 0.0), (-1.0, 0.0), drag)
    x2 = cloth.positions()
    h1 = crest_height(x2, cloth.table_z, thickness)
    slack_after = cloth.params.size_m - middle_row_length(cloth)
    moved = float(np.linalg.norm((x2 - x1)[beyond, :2], axis=1).mean())
    opened = slack - slack_after
    print(f"\n5 cm push: ruck at x {ruck_x:.3f} m, crest {h0 * 1000:.1f} mm, slack {slack * 1000:.1f} mm; "
          f"h* {h_star * 1000:.1f} mm (L_b {length_beyond * 100:.1f} cm); a {drag * 100:.0f} cm drag: crest "
          f"{h1 * 1000:.1f} mm, slack {slack_after * 1000:.1f} mm, the cloth beyond moved {moved * 1000:.1f} mm "
          f"(the drag less what the ruck gave back: {(drag - opened) * 1000:.1f} mm)")
    assert h0 > thickness and slack > 0.002  # the push left a ruck
    assert h1 >= 0.5 * min(h0, h_star)
    assert moved == pytest.approx(drag - opened, rel=0.2)
    assert cloth.health() is None


def test_a_press_on_a_flipped_corner_moves_both_layers_together(cloth):
    """Coulomb on the pressed stack: the flap (top layer) grips the layer under it with
    0.8 x 4 N, the table holds that layer with only 0.26 x 4 N, so the weakest interface is the
    table: both layers move with the finger and the fold stays folded (a press and drag from
    above cannot unfold it: that takes lifting the flap, which a finger cannot). Coverage
    changes by little: less than a quarter of what the fold took comes back."""
    fold_corner(cloth)
    folded = cloth.coverage_area()
    x0 = cloth.positions()
    tip = x0[0]  # the corner now lies on top of the cloth
    start = tip[:2] - 0.01 / np.sqrt(2)
    below = (np.hypot(x0[:, 0] - start[0], x0[:, 1] - start[1]) < R) & (x0[:, 2] < tip[2] - 0.001)
    assert below.sum() >= 2
    assert pressed_stack_motion(ClothSpec(), layers=2, force_n=4.0).moving_layers == 2
    press_drag(cloth, start, (-1.0, -1.0), 0.08)
    after = cloth.coverage_area()
    moved_below = float(np.linalg.norm((cloth.positions() - x0)[below, :2], axis=1).mean())
    print(f"\nflap: coverage folded {folded / cloth.flat_area():.3f}, after the drag {after / cloth.flat_area():.3f}; "
          f"the layer under the finger moved {moved_below * 1000:.0f} mm of 80")
    assert after < folded + 0.25 * (cloth.flat_area() - folded)
    assert moved_below > 0.06  # the lower layer came along
    assert cloth.health() is None


def covered_vertices(cloth: WarpCloth) -> int:
    """Vertices with another, non-neighbouring part of the cloth lying on them."""
    for _ in range(13):
        cloth.step(DT)  # a layer search has run
    return int((cloth.layer_load() > 0).sum())


@pytest.mark.parametrize("rucked", [False, True])
def test_an_outward_drag_near_an_edge_lays_no_cloth_over_cloth(rucked):
    """Coulomb: a drag pulling away from the towel puts the cloth behind the finger in tension
    (it follows, sliding on the table at 0.125 N); nothing pushes cloth onto cloth, so no new
    layer forms: the count of vertices lying under other cloth does not grow."""
    cloth = WarpCloth(ClothParams())
    cloth.reset_flat()
    if rucked:
        push_ruck(cloth)
    before = covered_vertices(cloth)
    x = cloth.positions()
    for start, d in [((x[:, 0].max() - 0.03, 0.0), (1.0, 0.0)), ((0.0, x[:, 1].min() + 0.03), (0.0, -1.0)),
                     ((x[:, 0].min() + 0.03, x[:, 1].max() - 0.03), (-1.0, 1.0))]:
        press_drag(cloth, start, d, D)
    after = covered_vertices(cloth)
    print(f"\n{'rucked' if rucked else 'flat'} towel, 3 outward drags near edges: covered vertices {before} -> {after}")
    assert after <= before
    assert cloth.health() is None


def test_layers_never_pass_through_each_other(cloth):
    """Self-collision: a folded corner pressed and dragged keeps its two layers in order: every
    vertex of the flap stays above the lower layer under it."""
    fold_corner(cloth)
    press_drag(cloth, cloth.positions()[0, :2] - 0.02, (1.0, 1.0), 0.04)
    x = cloth.positions()
    n = cloth.params.resolution
    rows, cols = np.divmod(np.arange(n * n), n)
    flap = (rows + cols) < 0.14 / cloth.params.spacing * np.sqrt(2) / 2  # the corner triangle folded over
    lower = ~flap & ((rows + cols) > 0.14 / cloth.params.spacing * np.sqrt(2))
    d = np.hypot(x[flap, None, 0] - x[None, lower, 0], x[flap, None, 1] - x[None, lower, 1])
    over = d.min(axis=1) < 0.5 * cloth.params.spacing
    dz = x[flap][over, 2] - x[lower][d[over].argmin(axis=1), 2]
    print(f"\n{over.sum()} flap vertices over the lower layer: lowest {dz.min() * 1000:.2f} mm above it")
    assert over.sum() >= 10
    assert dz.min() > 0.0


def test_ball_does_not_sink_into_the_cloth(cloth, params):
    worst = [0.0]

    def check(c, centre):
        x = c.positions()
        rho = np.hypot(x[:, 0] - centre[0], x[:, 1] - centre[1])
        near = rho < R
        # the ball surface above each vertex vs. the top of the cloth there
        surface = centre[2] - np.sqrt(np.maximum(R * R - rho[near] ** 2, 0.0))
        top = x[near, 2] + params.thickness / 2
        below_bottom = x[near, 2] < centre[2]  # cloth draped over the ball does not count
        if below_bottom.any():
            worst[0] = max(worst[0], float((top - surface)[below_bottom].max()))

    press_drag(cloth, (0.0, 0.05), (1.0, 0.0), 0.05, press_gap=0.0, on_step=check)
    print(f"\nworst sink of the ball below the cloth top: {worst[0] * 1000:.2f} mm")
    assert worst[0] <= 0.005


def test_pinch_holds_and_releases(cloth):
    c = np.array([0.0, 0.0, R + 0.0005])
    cloth.step(DT, Finger(c, R))
    assert cloth.pinched().sum() >= 1
    held = cloth.pinched().copy()
    x0 = cloth.positions()
    for _ in range(30):  # the towel's grip (headroom 3.4 N) carries it
        cloth.step(DT, Finger(c, R, [0.05, 0.0, 0.0]))
        c = c + [0.05 * DT, 0, 0]
    moved = cloth.positions()[held] - x0[held]
    assert np.allclose(moved[:, 0], 0.05 * 30 * DT, atol=1e-4)  # stuck to the ball
    cloth.step(DT, Finger(c + [0, 0, 0.02], R, [0.0, 0.0, 0.1]))
    assert cloth.pinched().sum() == 0  # lifted: released


def crumple(cloth: WarpCloth, seed: int, picks: int = 3):
    """Pick a small patch, lift it 12 cm, carry it up to 10 cm, drop it; `picks` times."""
    rng = np.random.default_rng(seed)
    for _ in range(picks):
        x = cloth.positions()
        ids = np.flatnonzero(np.linalg.norm(x[:, :2] - x[rng.integers(len(x)), :2], axis=1) < 0.012)
        s = x[ids].copy()
        off = np.r_[rng.uniform(-0.1, 0.1, 2), 0.0]
        for k in range(1, 31):
            cloth.grab(ids, s + [0.0, 0.0, 0.12 * k / 30])
            cloth.step(DT)
        for k in range(1, 31):
            cloth.grab(ids, s + [0.0, 0.0, 0.12] + off * k / 30)
            cloth.step(DT)
        cloth.release()
        for _ in range(40):
            cloth.step(DT)


def test_a_drag_on_a_crumpled_pile_stays_healthy_and_loads_the_bottom_layers(cloth):
    crumple(cloth, seed=1)
    for _ in range(13):
        cloth.step(DT)  # a layer search has run since the last drop
    load = cloth.layer_load()
    assert load.max() >= 2.0  # the bottom of a stack carries every layer above it
    x = cloth.positions()
    com = x[:, :2].mean(axis=0)
    d = np.array([1.0, 0.0])
    worst = [0.0]
    press_drag(cloth, com, d, D, on_step=lambda c, _: worst.__setitem__(0, max(worst[0], c.max_stretch())))
    print(f"\nmax stretch during the drag {worst[0]:.2f}, centroid moved "
          f"{(cloth.positions()[:, :2].mean(axis=0) - com) @ d / D:.2f} d")
    assert worst[0] < 2.0  # an anchored or jammed vertex never lets the grip tear an edge
    assert cloth.health() is None


def test_grab_lift_drop_crumple_stays_healthy(cloth):
    n = cloth.params.resolution
    centre = (n // 2) * n + n // 2
    ids = np.array([centre, centre + 1, centre + n])
    start = cloth.positions()[ids]
    for k in range(1, 31):  # lift 0.15 m in 0.5 s
        cloth.grab(ids, start + [0.0, 0.0, 0.15 * k / 30])
        cloth.step(DT)
    for k in range(1, 31):  # sideways 0.08 m
        cloth.grab(ids, start + [0.08 * k / 30, 0.0, 0.15])
        cloth.step(DT)
    assert cloth.positions()[ids, 2].min() > 0.14
    assert cloth.health() is None
    cloth.release()
    for _ in range(120):
        cloth.step(DT)
    assert cloth.health() is None
    assert cloth.positions()[:, 2].max() < 0.10  # it fell (a heap of a limp towel, not a standing sheet)
    assert cloth.coverage_area() < 0.8 * cloth.flat_area()  # and is crumpled


# --------------------------------------------------------------------------- health


def test_health_reports_nan(cloth):
    x = cloth.positions()
    x[5] = np.nan
    cloth.set_positions(x)
    reason = cloth.health()
    assert reason is not None and "NaN" in reason
    cloth.step(DT)  # must not hang or crash, and keeps the reason
    assert cloth.health() == reason
    cloth.reset_flat()
    assert cloth.health() is None


def test_health_reports_far_vertex(cloth):
    x = cloth.positions()
    x[7] += [5.0, 0.0, 0.0]
    cloth.set_positions(x)
    assert "from the cloth centre" in cloth.health()


def test_health_reports_sinking_and_overstretch(cloth):
    """A vertex deeper than one cloth thickness below the table top is sinking
    (backends/sim/cloth_health.py sink_limit); one just above that depth is the contact's give."""
    limit = sink_limit(cloth.params.thickness)
    assert cloth.params.sink_tolerance == pytest.approx(limit)
    for depth, sinking in [(0.9 * limit, False), (1.1 * limit, True), (0.05, True)]:
        cloth.reset_flat()
        x = cloth.positions()
        x[3, 2] = cloth.table_z - depth
        cloth.set_positions(x)
        assert ("below" in (cloth.health() or "")) == sinking, depth
    cloth.reset_flat()
    x = cloth.positions()
    x[3] += [0.0, 0.0, 0.1]  # a single vertex 0.1 m up: its edges are ~11x rest length
    cloth.set_positions(x)
    assert "stretched" in cloth.health()


def sane(cloth: WarpCloth) -> bool:
    """The state as the health check's limits define it, read off the positions directly."""
    p, x = cloth.params, cloth.positions()
    if not np.isfinite(x).all():
        return False
    n = p.resolution
    grid = x.reshape(n, n, 3)
    edges = np.concatenate([np.linalg.norm(np.diff(grid, axis=0), axis=2).ravel(),
                            np.linalg.norm(np.diff(grid, axis=1), axis=2).ravel()])
    return bool(x[:, 2].min() - cloth.table_z >= -p.sink_tolerance
                and np.hypot(x[:, 0] - cloth.center_xy[0], x[:, 1] - cloth.center_xy[1]).max() <= p.blowup_distance
                and edges.max() / p.spacing <= p.max_stretch_ratio)


# a soft, damping-free cloth; the state it is thrown into decides whether it survives
ABSURD = dict(stretch_compliance=10.0, shear_compliance=10.0, bend_compliance=10.0, damping=0.0)


@pytest.mark.parametrize("throw", ["fall", "fling"])
def test_absurd_params_are_caught(throw):
    """health() is None exactly when the state is sane. A fall at 50 m/s is clamped to the speed
    limit and the table stops it: sane, and health() says nothing. One vertex flung sideways at
    1000 m/s with no speed limit leaves the soft cloth's edges 100x their rest length after
    three steps: health() must say so."""
    p = ClothParams(**ABSURD, max_speed=100.0 if throw == "fall" else 1e4)
    c = WarpCloth(p)
    c.reset_flat()
    v = np.zeros((c.n_vertices, 3))
    if throw == "fall":
        v[:, 2] = -50.0
    else:
        v[7] = [1000.0, 0.0, 0.0]
    c.set_positions(c.positions(), velocities=v)
    for _ in range(30 if throw == "fall" else 3):
        c.step(DT)
    print(f"\n{throw}: health {c.health()}")
    assert sane(c) == (throw == "fall")
    assert (c.health() is None) == sane(c)


def test_bad_step_arguments(cloth):
    with pytest.raises(ValueError):
        cloth.step(0.0)
    with pytest.raises(ValueError):
        cloth.step(float("nan"))
    with pytest.raises(ValueError):
        cloth.grab([0, 1], np.zeros((3, 3)))
    with pytest.raises(ValueError):
        cloth.grab([10**6], np.zeros((1, 3)))


def test_cuda_request_without_gpu_is_explicit():
    wp.init()
    if wp.is_cuda_available():
        pytest.skip("a GPU is present")
    with pytest.raises(RuntimeError, match="CUDA"):
        WarpCloth(ClothParams(resolution=4), device="cuda")


# --------------------------------------------------------------------------- speed


@pytest.mark.parametrize("bending", ["springs", "hinges"])
def test_one_launch_for_all_colours_on_the_cpu_is_the_same_sweep(bending):
    """On the CPU a launch runs its threads in order, so the constraint colours in one launch
    are the same Gauss-Seidel sweep as one launch a colour: the same cloth, bit for bit."""
    params = ClothParams.from_spec(ClothSpec(), bending=bending)
    fused, coloured = (WarpCloth(params, center_xy=(0.5, 0.0)) for _ in range(2))
    end = fused._bend_offset if bending == "hinges" else sum(n for _, n in fused._colours)
    assert fused._sweeps == [(0, end)]
    coloured._sweeps = [c for c in coloured._colours if c[0] < end]
    coloured._hinge_sweeps = [c for c in coloured._colours if c[0] >= end]
    assert len(coloured._hinge_sweeps) == (6 if bending == "hinges" else 0)
    for cloth in (fused, coloured):
        for k in range(40):
            z = params.thickness + 0.0125 - 0.001 if k > 8 else 0.05
            cloth.step(0.02, Finger(center=np.array([0.5 + 0.002 * k, 0.0, z]), radius=0.0125,
                                    velocity=np.array([0.1, 0.0, 0.0]), force=4.0))
    moved = np.abs(fused.positions() - fused.rest_positions()).max()
    assert moved > 0.01  # the finger dragged the cloth
    np.testing.assert_array_equal(fused.positions(), coloured.positions())


def test_bench_prints_speed(monkeypatch):
    """The speed is printed, not asserted (it is the machine's); what is asserted is that the
    figure times what it says: every cloth step of the simulated second, and nothing else."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    timed = []
    step = WarpCloth.step

    def clocked(self, *args, **kwargs):
        t = time.perf_counter()
        step(self, *args, **kwargs)
        timed.append(time.perf_counter() - t)

    monkeypatch.setattr(WarpCloth, "step", clocked)
    t0 = time.perf_counter()
    r = bench_cloth(seconds=1.0)
    outside = time.perf_counter() - t0
    print(f"\ncloth 40x40 on {r['device']}: {r['wall_per_sim_second']:.3f} s wall per simulated second "
          f"({r['sim_seconds_per_wall_second']:.1f} simulated s per wall s)")
    assert r["health"] is None
    # what the figures claim: the steps of 1 s at 60 Hz, inside the bench's clock, inside ours
    assert r["sim_seconds"] == pytest.approx(1.0) and len(timed) == 1 + 60
    assert sum(timed[1:]) <= r["wall_seconds"] <= outside
    assert r["wall_per_sim_second"] == pytest.approx(r["wall_seconds"] / r["sim_seconds"])
    assert r["sim_seconds_per_wall_second"] == pytest.approx(1.0 / r["wall_per_sim_second"])
