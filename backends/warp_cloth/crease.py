"""The crease-recovery test (AATCC 66 / ISO 2313) on the Warp cloth: a strip folded flat in
half, held folded under its load, released with one leg clamped and the other free; the angle
the free leg recovers to (0: still folded flat, 180: flat again). As in the standard's
instrument, which turns so that the free leg hangs plumb, gravity puts no moment on the crease:
the test cloth is weightless (ClothParams.gravity 0), in the air."""

from __future__ import annotations

import math

import numpy as np

from .cantilever import CONTROL_DT
from .cloth import WarpCloth
from .params import Finger


def folded_in_half(flat: np.ndarray, gap: float, line_x: float | None = None) -> tuple[np.ndarray, float]:
    """The flat cloth folded along its grid line nearest x = line_x (its middle where None): the
    cloth beyond laid back over the rest, `gap` above it, the fold line's own vertices half-way
    up (the crease: sharper than the grid can resolve). Returns the folded positions and the
    fold line's x. A round crease of the layers' gap between two vertices a grid cell apart
    would squeeze the edge across it by a third, and that strut lifted the layer under it."""
    x = flat.copy()
    columns = np.unique(flat[:, 0].round(6))  # (a micron: the columns of a float32 grid)
    wanted = 0.5 * (columns[0] + columns[-1]) if line_x is None else line_x
    line = float(columns[np.argmin(np.abs(columns - wanted))])
    s = flat[:, 0] - line  # along the cloth from the fold line
    on_line = np.abs(s) < 0.25 * float(np.min(np.diff(columns)))
    top = (s > 0) & ~on_line
    x[top, 0] = line - s[top]
    x[top, 2] += gap
    x[on_line, 2] += 0.5 * gap
    return x, line


def crease_recovery(cloth: WarpCloth, hold_s: float = 2.0, recover_s: float = 3.0) -> float:
    """Folds the (weightless) cloth flat in half, holds both legs (the load) for `hold_s`, then
    releases the upper leg with the lower one clamped; returns the recovery angle (deg) after
    `recover_s`: the angle between the lower leg and the chord from the crease to the middle of
    the free leg's tip."""
    flat = cloth.rest_positions() + [0.0, 0.0, 0.3]
    h = cloth.params.spacing
    x, line = folded_in_half(flat, cloth.params.self_collision_distance)
    s = flat[:, 0] - line
    cloth.set_positions(x)
    legs = np.nonzero(np.abs(s) > 1.5 * h)[0]  # all but the crease's own hinges: the press
    lower = np.nonzero(s < -1.5 * h)[0]
    for ids, seconds in ((legs, hold_s), (lower, recover_s)):
        cloth.release()
        for _ in range(round(seconds / CONTROL_DT)):
            cloth.grab(ids, x[ids])
            cloth.step(CONTROL_DT)
    cloth.release()
    y = cloth.positions()
    middle = np.abs(flat[:, 1] - flat[:, 1].mean()) < 0.25 * (flat[:, 1].max() - flat[:, 1].min())
    tip = middle & (s > s.max() - 1e-6)
    crease = middle & (np.abs(s) < 0.25 * h)  # the fold line's vertices
    chord = y[tip].mean(axis=0) - y[crease].mean(axis=0)
    along = np.array([-1.0, 0.0, 0.0])  # the lower leg runs from the crease towards -x
    cos = float(np.dot(chord, along) / np.linalg.norm(chord))
    return math.degrees(math.acos(np.clip(cos, -1.0, 1.0)))  # 0 along the lower leg: still folded


def plastic_set(cloth: WarpCloth) -> float:
    """The largest curvature (1/m) any hinge's rest state has moved from the flat cloth's."""
    if not cloth._hinges:
        return 0.0
    off, h = cloth._bend_offset, cloth.params.spacing
    moved = cloth._crest.numpy()[off:] - cloth._crest_flat.numpy()[off:]
    return float(np.abs(moved).max()) / h ** 2


def pressed_fold(cloth: WarpCloth, flap_m: float, press_s: float = 1.0, settle_s: float = 3.0) -> float:
    """The cloth's last `flap_m` along x folded back over it on the table, pressed flat (the
    flap held where it lies: a palm) for `press_s`, then left `settle_s`; returns how far (m)
    the flap's tip moved from where the palm left it."""
    flat = cloth.positions()
    x, line = folded_in_half(flat, cloth.params.self_collision_distance, line_x=flat[:, 0].max() - flap_m)
    cloth.set_positions(x)
    flap = np.nonzero(flat[:, 0] > line + 1.5 * cloth.params.spacing)[0]
    for _ in range(round(press_s / CONTROL_DT)):
        cloth.grab(flap, x[flap])
        cloth.step(CONTROL_DT)
    cloth.release()
    for _ in range(round(settle_s / CONTROL_DT)):
        cloth.step(CONTROL_DT)
    tip = flat[:, 0] > flat[:, 0].max() - 1e-6
    return float(np.linalg.norm(cloth.positions()[tip] - x[tip], axis=1).max())


def flipped_corner(cloth: WarpCloth, reach_m: float, press_radius_m: float | None = None,
                   settle_s: float = 3.0) -> float:
    """The corner at the lowest x, y (with its two neighbours, a pinch) lifted 4 cm, carried
    `reach_m` along the diagonal and laid on the cloth; with `press_radius_m`, while the hand
    still holds the corner down, a fingertip of that radius runs along the fold line and back,
    its underside on the two layers (a person creasing the fold). Then everything lets go;
    returns the top-down coverage over the flat cloth's `settle_s` later."""
    p = cloth.params
    ids = np.array([0, 1, p.resolution])
    start = cloth.positions()[ids].copy()
    diagonal = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    previous = np.zeros(3)
    for seconds, offset in ((0.6, np.array([0.0, 0.0, 0.04])), (1.6, diagonal * reach_m + [0.0, 0.0, 0.04]),
                            (0.6, diagonal * reach_m + [0.0, 0.0, 0.005])):
        steps = round(seconds / CONTROL_DT)
        for k in range(1, steps + 1):
            cloth.grab(ids, start + previous + (offset - previous) * k / steps)
            cloth.step(CONTROL_DT)
        previous = offset
    held = start + previous
    if press_radius_m is not None:
        corner, laid = start[0, :2], held[0, :2]
        middle = 0.5 * (corner + laid)
        along = np.array([corner[1] - laid[1], laid[0] - corner[0]]) / np.linalg.norm(laid - corner)
        z = cloth.table_z + 2.0 * p.thickness + press_radius_m  # the underside on the two layers
        ends = [middle - 0.9 * reach_m * along, middle + 0.9 * reach_m * along]
        centre = np.array([*ends[0], z + 0.03])
        for goal, seconds in ((np.array([*ends[0], z]), 0.3), (np.array([*ends[1], z]), 1.5),
                              (np.array([*ends[0], z]), 1.5), (np.array([*ends[0], z + 0.05]), 0.3)):
            velocity = (goal - centre) / seconds
            for _ in range(round(seconds / CONTROL_DT)):
                cloth.grab(ids, held)
                cloth.step(CONTROL_DT, Finger(centre.copy(), press_radius_m, velocity))
                centre = centre + velocity * CONTROL_DT
    cloth.release()
    for _ in range(round(settle_s / CONTROL_DT)):
        cloth.step(CONTROL_DT)
    return cloth.coverage_area() / cloth.flat_area()
