"""The referee's checks (backends/mujoco_towel/checks.py) run on the Warp towel, set up as closely
as the two engines allow: tests/backends/test_referee.py runs both and prints both figures.

The Warp towel is the simulator's: `ClothParams.from_spec(spec, bending="hinges")` at its default
40 x 40 grid (9 mm cells) and substep (HINGE_SUBSTEP_DT). What differs from MuJoCo's setups, and
why, is said at each function. A test helper, not a backend: backends/warp_cloth never imports
the MuJoCo referee, nor it Warp."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from backends.warp_cloth.cantilever import CONTROL_DT, hang_flap
from backends.warp_cloth.cloth import WarpCloth
from backends.warp_cloth.params import ClothParams, Finger
from flatten.cloth import ClothSpec, peirce_bending_length

DT = CONTROL_DT  # the workcell's control step, 1/60 s
PRESS_GAP = 0.0005  # m, the ball's bottom above the table while it presses (test_cloth_physics.py)


def towel(spec: ClothSpec | None = None) -> WarpCloth:
    cloth = WarpCloth(ClothParams.from_spec(spec or ClothSpec(), bending="hinges"))
    cloth.reset_flat()
    return cloth


def settle(cloth: WarpCloth, seconds: float) -> None:
    for _ in range(round(seconds / DT)):
        cloth.step(DT)


# ----------------------------------------------------------------------------- Peirce's cantilever


def cantilever(spec: ClothSpec | None = None, flap_m: float = 0.06) -> dict:
    """hang_flap on the whole towel: all but its last flap_m held still in the air (the clamp),
    the flap droops for 4 s. MuJoCo's is a 6 cm-wide strip on 4 mm cells clamped over 2 cm; the
    Warp cloth is square, so its flap is the towel's full 35 cm width on the towel's own 9 mm
    grid (the chord is read off the middle of the tip on both; the elastica is per unit width)."""
    spec = spec or ClothSpec()
    cloth = towel(spec)
    free, angle = hang_flap(cloth, flap_m)
    return dict(free_m=free, chord_deg=angle, bending_length_m=peirce_bending_length(free, angle),
                spacing_m=cloth.params.spacing, healthy=cloth.health() is None)


# ----------------------------------------------------------------------------- press and drag


def press_drag(cloth: WarpCloth, start_xy, direction, distance: float, *, radius: float, force: float,
               speed: float = 0.05, hover: float = 0.025, settle_s: float = 0.2,
               on_drag_step: Callable[[WarpCloth], None] | None = None,
               on_pressed: Callable[[WarpCloth], None] | None = None) -> None:
    """As backends/mujoco_towel/checks.py press_drag: the ball comes down at `speed` over
    start_xy until its bottom is PRESS_GAP above the table (Warp's finger is kinematic: it
    presses with `force`, the figure Warp's Coulomb rules use), rests 0.1 s, drags `distance`
    along `direction` at `speed` (on_pressed before, on_drag_step after each control step of the
    drag), rests 0.1 s, lifts, and the cloth settles."""
    low = cloth.table_z + radius + PRESS_GAP
    c = np.array([start_xy[0], start_xy[1], low + hover])
    u = np.array([direction[0], direction[1], 0.0], dtype=float)
    u /= np.linalg.norm(u)

    def go(target, after=None):
        nonlocal c
        while True:
            delta = target - c
            length = float(np.linalg.norm(delta))
            if length < 1e-9:
                return
            vel = delta / length * min(length, speed * DT) / DT
            cloth.step(DT, Finger(c.copy(), radius, vel, force=force))
            c = c + vel * DT
            if after is not None:
                after(cloth)

    def rest(seconds):
        for _ in range(round(seconds / DT)):
            cloth.step(DT, Finger(c.copy(), radius, np.zeros(3), force=force))

    go(np.array([c[0], c[1], low]))
    rest(0.1)
    if on_pressed is not None:
        on_pressed(cloth)
    go(c + u * distance, on_drag_step)
    rest(0.1)
    go(np.array([c[0], c[1], low + hover]))
    settle(cloth, settle_s)


def drag_check(spec: ClothSpec | None = None, *, radius: float, start=(0.0, 0.115), direction=(0.0, 1.0),
               distance: float = 0.08, press_n: float = 4.0) -> dict:
    """The flat towel pressed at `start` with press_n and dragged `distance` along `direction`
    (checks.py drag_check). The patch is the cloth within max(radius, 0.6 h) of the start, as
    there. The grip's figures are medians over the drag's second half: `grip_n` is WarpCloth.grip(),
    the sliding friction of the cloth the gripped patch drags (every free vertex's table friction;
    the patch itself is kinematic, so its own friction under the press is in no vertex's);
    `finger_n` adds the friction under the patch, mu_under x F, which Warp's slip rule
    (kernels.py grip_state: it slips once grip > (mu_finger - mu_under) F) charges the finger with:
    the horizontal force the finger exerts by Warp's Coulomb rule."""
    spec = spec or ClothSpec()
    cloth = towel(spec)
    x0 = cloth.positions()
    cov0 = cloth.coverage_area() / cloth.flat_area()
    under = np.hypot(x0[:, 0] - start[0], x0[:, 1] - start[1]) < max(radius, 0.6 * cloth.params.spacing)
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    log: list[tuple[float, bool]] = []
    press_drag(cloth, start, direction, distance, radius=radius, force=press_n,
               on_drag_step=lambda c: log.append(c.grip()))
    x = cloth.positions()
    moved = (x - x0)[:, :2] @ u
    grips = np.array([g for g, _ in log])
    grip_n = float(np.median(grips[len(grips) // 2:]))
    mu_under = cloth.params.cloth_table_friction  # a flat towel: the patch rubs on the table
    return dict(ball_m=distance, patch_m=float(moved[under].mean()), centroid_m=float(moved.mean()),
                coverage_before=cov0, coverage_after=cloth.coverage_area() / cloth.flat_area(),
                height_after_m=float(x[:, 2].max() - cloth.table_z - cloth.params.thickness / 2),
                grip_n=grip_n, finger_n=mu_under * press_n + grip_n, slipped=any(s for _, s in log),
                healthy=cloth.health() is None)


# ----------------------------------------------------------------------------- a ruck, released


def ruck_release(profile: Callable[[int], tuple[np.ndarray, np.ndarray]], spec: ClothSpec | None = None, *,
                 seconds: float = 1.2, every: float = 0.1) -> dict:
    """The towel laid with the ruck `profile(n)` across it (checks.py ruck_release: the x and
    the height above the flat cloth of each of the n columns, laid by arc length, so unstretched),
    at rest, then let go. Returns the crest's height above a flat vertex at the start and every
    `every` s, the span along x and the coverage at the end."""
    spec = spec or ClothSpec()
    cloth = towel(spec)
    n = cloth.params.resolution
    x = cloth.positions()
    px, pz = profile(n)
    col = np.arange(cloth.n_vertices) % n  # rest_grid: rows along y, columns along x
    x[:, 0] = cloth.center_xy[0] + px[col]
    x[:, 2] += pz[col]
    cloth.set_positions(x)

    def crest() -> float:
        return float(cloth.positions()[:, 2].max() - cloth.table_z - cloth.params.thickness / 2)

    heights = [crest()]
    for _ in range(round(seconds / every)):
        settle(cloth, every)
        heights.append(crest())
    y = cloth.positions()
    return dict(heights_m=heights, span_start_m=float(px.max() - px.min()), span_m=float(y[:, 0].max() - y[:, 0].min()),
                coverage=cloth.coverage_area() / cloth.flat_area(), healthy=cloth.health() is None)


# ----------------------------------------------------------------------------- a flipped corner


def flipped_corner(spec: ClothSpec | None = None, *, radius: float, reach: float = 0.15, distance: float = 0.08,
                   press_n: float = 4.0, inside: float = 0.02) -> dict:
    """checks.py flipped_corner on the Warp towel: the corner at the lowest x and highest y
    folded over the towel along a line of the grid's diagonals through vertices (`reach`, the
    fold's leg along the edges, rounded to whole cells: 17 of 9 mm, 15.3 cm, for MuJoCo's 15 cm
    of 6 x 25 mm), laid a layer gap + 0.5 mm above the layer under it, not lifted and dropped,
    at rest. One difference: the fold line's own vertices lie half-way up (crease.py
    folded_in_half's crease): on 9 mm cells an edge from the table to a flap vertex 3.5 mm up is
    stretched 7 % (on MuJoCo's 25 mm cells 1 %), half-way up 2 %. The ball presses `inside`
    from the flap's tip and drags `distance` towards the corner (press_drag, as MuJoCo's).
    Returns how far the layer under the ball, the flap and the rest moved along the drag, and
    the coverage as laid, when the ball has come down and rested (`coverage_pressed`), and after.

    A sharp fold along the diagonal is not isometric on Warp's grid as it is on MuJoCo's: Warp's
    cells carry both diagonals (MuJoCo's triangles only the one along the fold), so in every
    cell the fold line crosses, the other diagonal spans the crease and the sharp fold shortens
    it from 12.7 mm to the 3.5 mm between the layers."""
    spec = spec or ClothSpec()
    cloth = towel(spec)
    p = cloth.params
    x = cloth.positions()
    half, h = p.size_m / 2, p.spacing
    cells = max(2, round(reach / h))
    rel = x[:, :2] - cloth.center_xy
    diag = ((rel[:, 0] + half) + (half - rel[:, 1])) / math.sqrt(2)  # from the corner along (1, -1)
    fold_at = cells * h / math.sqrt(2)
    on_line = np.abs(diag - fold_at) < 0.25 * h
    flap = (diag < fold_at) & ~on_line
    shift = 2 * (fold_at - diag[flap]) / math.sqrt(2)
    x[flap, 0] += shift
    x[flap, 1] -= shift
    lift = p.self_collision_distance + 0.0005
    x[flap, 2] += lift
    x[on_line, 2] += 0.5 * lift
    cloth.set_positions(x)
    x0 = cloth.positions()
    cov0 = cloth.coverage_area() / cloth.flat_area()
    tip = x0[np.argmin(diag)]
    u = np.array([-1.0, 1.0]) / math.sqrt(2)
    start = tip[:2] + inside * u
    near = np.hypot(x0[:, 0] - start[0], x0[:, 1] - start[1]) < max(radius, 0.75 * h)
    below, top = near & ~flap, near & flap
    pressed: list[float] = []
    press_drag(cloth, start, u, distance, radius=radius, force=press_n,
               on_pressed=lambda c: pressed.append(c.coverage_area() / c.flat_area()))
    y = cloth.positions()
    moved = (y - x0)[:, :2] @ u
    return dict(reach_m=cells * h, below_n=int(below.sum()), moved_below_m=float(moved[below].mean()),
                moved_top_m=float(moved[top].mean()), moved_flap_m=float(moved[flap].mean()),
                moved_rest_m=float(moved[~flap].mean()), ball_m=distance, coverage_folded=cov0,
                coverage_pressed=pressed[0], coverage_after=cloth.coverage_area() / cloth.flat_area(),
                healthy=cloth.health() is None)


# ----------------------------------------------------------------------------- crease recovery


def crease_recovery(spec: ClothSpec | None = None, *, resolution: int = 11) -> dict:
    """backends/warp_cloth/crease.py crease_recovery (test_towel_plastic.py's) on a 10 cm square of
    the towel, weightless (gravity 0), on `resolution` x `resolution` vertices (11: 10 mm cells),
    hinges with the plastic set: folded flat in half with the layer gap self_collision_distance
    (3 mm), both legs held 2 s, the lower one 3 s. MuJoCo's (checks.py) holds its legs by making
    the held vertices heavy; Warp's grab holds them kinematically."""
    import dataclasses

    from backends.warp_cloth.crease import crease_recovery as recover
    from backends.warp_cloth.crease import plastic_set

    spec = dataclasses.replace(spec or ClothSpec(), size_m=0.1)
    cloth = WarpCloth(ClothParams.from_spec(spec, bending="hinges", resolution=resolution, gravity=0.0))
    cloth.reset_flat()
    angle = recover(cloth)
    return dict(angle_deg=angle, spacing_m=cloth.params.spacing, plastic_set_per_m=plastic_set(cloth),
                healthy=cloth.health() is None)


# ----------------------------------------------------------------------------- a fold pressed by a palm


def pressed_fold(spec: ClothSpec | None = None, *, flap_m: float = 0.085, plastic: bool = True) -> dict:
    """backends/warp_cloth/crease.py pressed_fold (test_towel_plastic.py's) on the whole towel on
    the table, with gravity, 40 x 40 hinges: the last flap_m along x folded back over it 3 mm above
    (self_collision_distance), the flap held 1 s by the grab (kinematic; MuJoCo's is made heavy and
    gravity-compensated), released, 3 s; the tip's displacement. `plastic` False: the same hinges
    with the yield off (bend_yield_m 0), as the Warp test's elastic control. MuJoCo's runs on a
    4.5 cm strip of the same grid (checks.py pressed_fold), Warp's on the whole towel."""
    import dataclasses

    from backends.warp_cloth.crease import plastic_set
    from backends.warp_cloth.crease import pressed_fold as press

    cloth = towel(spec)
    if not plastic:
        cloth = WarpCloth(dataclasses.replace(cloth.params, bend_yield_m=0.0))
        cloth.reset_flat()
    moved = press(cloth, flap_m)
    return dict(tip_moved_m=moved, plastic_set_per_m=plastic_set(cloth), healthy=cloth.health() is None)
