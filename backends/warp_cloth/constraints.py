"""The Warp kernels of the cloth's own forces in one substep (backends/warp_cloth/cloth.py
launches them): the distance constraints (stretch, shear, skip-one bending springs and their
plastic flow) and the hinges (bending along the normal, with Dahl's friction).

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
def cloth_normals(x: wp.array(dtype=wp.vec3), normal: wp.array(dtype=wp.vec3), n_side: int):
    # the cloth's normal at each vertex, from its row's and its column's central differences
    # (one-sided at the edges); a degenerate vertex keeps its last normal
    i = wp.tid()
    r = i // n_side
    c = i - r * n_side
    u = x[r * n_side + wp.min(c + 1, n_side - 1)] - x[r * n_side + wp.max(c - 1, 0)]
    v = x[wp.min(r + 1, n_side - 1) * n_side + c] - x[wp.max(r - 1, 0) * n_side + c]
    nrm = wp.cross(u, v)
    length = wp.length(nrm)
    if length > 1.0e-12:
        normal[i] = nrm / length


@wp.func
def _bend(x: wp.array(dtype=wp.vec3), normal: wp.array(dtype=wp.vec3), a: int, m: int, b: int):
    # a hinge's signed bend: the grid line's second difference along the cloth's normal (~ h x
    # its turn, positive bending towards the normal); its in-plane part is the membrane's
    return wp.dot(x[a] - 2.0 * x[m] + x[b], normal[m])


@wp.func
def _move_hinge(x: wp.array(dtype=wp.vec3), w: wp.array(dtype=float), nrm: wp.vec3, a: int, m: int, b: int,
                dlam: float):
    # a hinge constraint's correction: along its gradients N, -2 N, N, weighted by inverse mass
    x[a] = x[a] + nrm * (w[a] * dlam)
    x[m] = x[m] - nrm * (2.0 * w[m] * dlam)
    x[b] = x[b] + nrm * (w[b] * dlam)


@wp.kernel
def solve_hinge(x: wp.array(dtype=wp.vec3), w: wp.array(dtype=float), normal: wp.array(dtype=wp.vec3),
                ci: wp.array(dtype=int), cj: wp.array(dtype=int), cm: wp.array(dtype=int),
                rest: wp.array(dtype=float), compliance: wp.array(dtype=float), lam: wp.array(dtype=float),
                sub_dt: wp.array(dtype=float), offset: int, first: int):
    # bending: C = bend - rest on three consecutive vertices of a grid line, gradients N, -2 N,
    # N (N the middle vertex's normal, held for the substep); one colour shares no vertex
    t = wp.tid() + offset
    a = ci[t]
    b = cj[t]
    m = cm[t]
    if first != 0:
        lam[t] = 0.0
    wsum = w[a] + 4.0 * w[m] + w[b]
    if wsum == 0.0:
        return
    dt = sub_dt[0]
    c = _bend(x, normal, a, m, b) - rest[t]
    alpha = compliance[t] / (dt * dt)
    dlam = (-c - alpha * lam[t]) / (wsum + alpha)
    lam[t] = lam[t] + dlam
    _move_hinge(x, w, normal[m], a, m, b, dlam)


@wp.kernel
def hold_hinge(x: wp.array(dtype=wp.vec3), w: wp.array(dtype=float), normal: wp.array(dtype=wp.vec3),
               ci: wp.array(dtype=int), cj: wp.array(dtype=int), cm: wp.array(dtype=int),
               anchor: wp.array(dtype=float), lam: wp.array(dtype=float), friction: float, hold_compliance: float,
               sub_dt: wp.array(dtype=float), offset: int, first: int):
    # bending hysteresis, friction between the yarns (Dahl's model of KES-FB2's loop): a spring
    # of compliance hold_compliance pulls each hinge's bend towards its anchor with at most
    # `friction` (N, on the bend); slide_anchor lets the anchor follow a bend pulled past that
    t = wp.tid() + offset
    a = ci[t]
    b = cj[t]
    m = cm[t]
    if first != 0:
        lam[t] = 0.0
    wsum = w[a] + 4.0 * w[m] + w[b]
    if wsum == 0.0:
        return
    dt = sub_dt[0]
    limit = friction * dt * dt  # XPBD's multiplier is a force times dt^2
    alpha = hold_compliance / (dt * dt)
    c = _bend(x, normal, a, m, b) - anchor[t]
    total = wp.clamp(lam[t] + (-c - alpha * lam[t]) / (wsum + alpha), -limit, limit)
    dlam = total - lam[t]
    lam[t] = total
    _move_hinge(x, w, normal[m], a, m, b, dlam)


@wp.kernel
def slide_anchor(x: wp.array(dtype=wp.vec3), normal: wp.array(dtype=wp.vec3), ci: wp.array(dtype=int),
                 cj: wp.array(dtype=int), cm: wp.array(dtype=int), anchor: wp.array(dtype=float), give: float,
                 offset: int):
    # Dahl's slider: the anchor stays while the bend is within `give` of it (the friction's
    # spring holds it), and is dragged along at that distance beyond; give 0: the bend itself
    t = wp.tid() + offset
    bend = _bend(x, normal, ci[t], cm[t], cj[t])
    if bend > anchor[t] + give:
        anchor[t] = bend - give
    elif bend < anchor[t] - give:
        anchor[t] = bend + give
