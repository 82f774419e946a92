"""The Warp kernels of the cloth's own forces in one substep (backends/warp_cloth/cloth.py
launches them): the distance constraints (stretch, shear, skip-one bending springs and their
plastic flow) and the hinges (bending along the normal, with Dahl's friction and plastic set).

Warp reads these functions' annotations (`wp.array(dtype=...)`) to compile them: they are
Warp's types, not Python's.
"""

from __future__ import annotations

import warp as wp


@wp.kernel
def solve_distance(x: wp.array(dtype=wp.vec3), w: wp.array(dtype=float),
                    ci: wp.array(dtype=int), cj: wp.array(dtype=int), rest: wp.array(dtype=float),
                    compliance: wp.array(dtype=float), compliance_c: wp.array(dtype=float),
                    lam: wp.array(dtype=float),
                    sub_dt: wp.array(dtype=float), offset: int, first: int):
    # one colour: no two constraints share a vertex, so threads never race (Gauss-Seidel
    # across colours, deterministic on CPU and CUDA alike)
    t = wp.tid() + offset
    i = ci[t]
    j = cj[t]
    if first != 0:
        lam[t] = 0.0
    wsum = w[i] + w[j]
    if wsum == 0.0:
        return
    d = x[i] - x[j]
    length = wp.length(d)
    if length < 1.0e-9:
        return
    dt = sub_dt[0]
    c = length - rest[t]
    alpha = compliance[t] / (dt * dt)
    if c < 0.0:
        alpha = compliance_c[t] / (dt * dt)
    dlam = (-c - alpha * lam[t]) / (wsum + alpha)
    lam[t] = lam[t] + dlam
    n = d / length
    x[i] = x[i] + n * (w[i] * dlam)
    x[j] = x[j] - n * (w[j] * dlam)


_PLASTIC_MIN_CHORD = wp.constant(0.7071)  # cos(45 deg): the chord of a hinge bent by 90 deg


@wp.kernel
def bend_plastic(x: wp.array(dtype=wp.vec3), ci: wp.array(dtype=int), cj: wp.array(dtype=int),
                  rest: wp.array(dtype=float), rest_flat: wp.array(dtype=float), slack: float, offset: int):
    # Coulomb friction in bending: within +-slack of its rest length a chord's elastic pull is
    # held by the yarns' friction; beyond, the rest length slides along (never past the flat chord)
    t = wp.tid() + offset
    length = wp.length(x[ci[t]] - x[cj[t]])
    r = rest[t]
    if length < r - slack:
        r = length + slack
    elif length > r + slack:
        r = length - slack
    # ... down to a right angle's chord at most: past it the hinge closes onto another layer,
    # where a chord that kept shrinking would press the layers into the table and lock them
    rest[t] = wp.clamp(r, _PLASTIC_MIN_CHORD * rest_flat[t], rest_flat[t])


@wp.kernel
def hinge_axes(x: wp.array(dtype=wp.vec3), axis: wp.array(dtype=wp.vec3), n_side: int):
    # each vertex's two hinge axes, the grid's tangents across its row and its column (central
    # differences, one-sided at the edges), held for the substep: axis[i] for the hinge along
    # the row through i, axis[n + i] for the one along its column. A sharp fold of a row
    # leaves the column's tangent intact, where a normal from the row's tangent would turn
    # into the fold's plane; oriented so that a bend towards the flat cloth's +z is positive.
    i = wp.tid()
    n = n_side * n_side
    r = i // n_side
    c = i - r * n_side
    u = x[r * n_side + wp.min(c + 1, n_side - 1)] - x[r * n_side + wp.max(c - 1, 0)]
    v = x[wp.min(r + 1, n_side - 1) * n_side + c] - x[wp.max(r - 1, 0) * n_side + c]
    axis[i] = -wp.normalize(v)
    axis[n + i] = wp.normalize(u)


@wp.func
def _axis(axis: wp.array(dtype=wp.vec3), m: int, b: int, n: int):
    if b - m == 1:
        return axis[m]  # a hinge along a row
    return axis[n + m]


@wp.func
def _bend(x: wp.array(dtype=wp.vec3), axis: wp.array(dtype=wp.vec3), a: int, m: int, b: int, h: float):
    # a hinge's signed bend: h x the turn of its two edges about the hinge's axis (exact at
    # any angle up to a flat fold, where a second difference along a normal stops growing
    # and its gradient vanishes: an elastic fold pressed flat then never reopened)
    ax = _axis(axis, m, b, x.shape[0])
    e1 = x[m] - x[a]
    e2 = x[b] - x[m]
    return h * wp.atan2(wp.dot(wp.cross(e1, e2), ax), wp.dot(e1, e2))


@wp.func
def _edge_grad(ax: wp.vec3, e: wp.vec3, h: float):
    # d(turn of e about ax)/de, times h
    perp2 = wp.max(wp.dot(e, e) - wp.dot(e, ax) * wp.dot(e, ax), 1.0e-12)
    return wp.cross(ax, e) * (h / perp2)


@wp.func
def _move_hinge(x: wp.array(dtype=wp.vec3), w: wp.array(dtype=float), axis: wp.array(dtype=wp.vec3),
                a: int, m: int, b: int, h: float, c: float, alpha: float, lam: float, limit: float):
    # one XPBD step of a hinge constraint of value c; returns the multiplier's change. limit >= 0:
    # the multiplier (a force times dt^2) stays within +-limit (a friction)
    ax = _axis(axis, m, b, x.shape[0])
    ga = _edge_grad(ax, x[m] - x[a], h)
    gb = _edge_grad(ax, x[b] - x[m], h)
    gm = -(ga + gb)
    wsum = w[a] * wp.dot(ga, ga) + w[m] * wp.dot(gm, gm) + w[b] * wp.dot(gb, gb)
    if wsum == 0.0:
        return 0.0
    dlam = (-c - alpha * lam) / (wsum + alpha)
    if limit >= 0.0:
        dlam = wp.clamp(lam + dlam, -limit, limit) - lam
    x[a] = x[a] + ga * (w[a] * dlam)
    x[m] = x[m] + gm * (w[m] * dlam)
    x[b] = x[b] + gb * (w[b] * dlam)
    return dlam


@wp.kernel
def solve_hinge(x: wp.array(dtype=wp.vec3), w: wp.array(dtype=float), axis: wp.array(dtype=wp.vec3),
                ci: wp.array(dtype=int), cj: wp.array(dtype=int), cm: wp.array(dtype=int),
                rest: wp.array(dtype=float), compliance: wp.array(dtype=float), lam: wp.array(dtype=float),
                sub_dt: wp.array(dtype=float), h: float, offset: int, first: int):
    # bending: C = bend - rest on three consecutive vertices of a grid line (their axis held
    # for the substep); one colour shares no vertex
    t = wp.tid() + offset
    a = ci[t]
    b = cj[t]
    m = cm[t]
    if first != 0:
        lam[t] = 0.0
    dt = sub_dt[0]
    c = _bend(x, axis, a, m, b, h) - rest[t]
    lam[t] = lam[t] + _move_hinge(x, w, axis, a, m, b, h, c, compliance[t] / (dt * dt), lam[t], -1.0)


@wp.kernel
def hold_hinge(x: wp.array(dtype=wp.vec3), w: wp.array(dtype=float), axis: wp.array(dtype=wp.vec3),
               ci: wp.array(dtype=int), cj: wp.array(dtype=int), cm: wp.array(dtype=int),
               anchor: wp.array(dtype=float), lam: wp.array(dtype=float), friction: float, hold_compliance: float,
               sub_dt: wp.array(dtype=float), h: float, offset: int, first: int):
    # bending hysteresis, friction between the yarns (Dahl's model of KES-FB2's loop): a spring
    # of compliance hold_compliance pulls each hinge's bend towards its anchor with at most
    # `friction` (N, on the bend); slide_anchor lets the anchor follow a bend pulled past that
    t = wp.tid() + offset
    a = ci[t]
    b = cj[t]
    m = cm[t]
    if first != 0:
        lam[t] = 0.0
    dt = sub_dt[0]
    c = _bend(x, axis, a, m, b, h) - anchor[t]
    lam[t] = lam[t] + _move_hinge(x, w, axis, a, m, b, h, c, hold_compliance / (dt * dt), lam[t],
                                  friction * dt * dt)


@wp.kernel
def slide_anchor(x: wp.array(dtype=wp.vec3), axis: wp.array(dtype=wp.vec3), ci: wp.array(dtype=int),
                 cj: wp.array(dtype=int), cm: wp.array(dtype=int), anchor: wp.array(dtype=float), give: float,
                 h: float, offset: int):
    # the anchor stays while the bend is within `give` of it, and is dragged along at that
    # distance beyond. Dahl's slider (the friction's spring holds the anchor); the perfect
    # plasticity of the bending rest state (ARCSim's yield_curv, MuJoCo's flex `yield`: the rest
    # bend is the anchor, `give` the yield bend, so a crease pressed past the yield keeps all but
    # that of its bend when released); give 0: the bend itself (each hinge's rest bend on the flat
    # cloth's relief)
    t = wp.tid() + offset
    bend = _bend(x, axis, ci[t], cm[t], cj[t], h)
    if bend > anchor[t] + give:
        anchor[t] = bend - give
    elif bend < anchor[t] - give:
        anchor[t] = bend + give

