"""The Warp cloth's square grid, before any of it is on a device (numpy only): the rest
positions over the weave's relief, the triangles, the lumped masses and the XPBD constraints
sorted into race-free colours."""

from __future__ import annotations

import math

import numpy as np

from .params import ClothParams

# the weave's relief is the same on every cloth: a fixed seed of its own
RELIEF_SEED = 12345


def rest_grid(params: ClothParams, center_xy: np.ndarray, table_z: float) -> tuple[np.ndarray, np.ndarray]:
    """(rest positions (n*n, 3), rows along y and columns along x, centred on `center_xy` and
    lying on the table at `table_z`; the relief under each vertex (n*n,)), float32."""
    n, h = params.resolution, params.spacing
    gx, gy = np.meshgrid(np.arange(n) * h - params.size_m / 2, np.arange(n) * h - params.size_m / 2)
    # a fixed 0-0.2 mm relief (thickness variation of the weave): a perfectly planar sheet
    # pushed in its plane slides whole instead of buckling into wrinkles as cloth does
    texture = np.random.default_rng(RELIEF_SEED).uniform(0.0, params.relief_m, n * n).astype(np.float32)
    rest = np.stack([gx.ravel() + center_xy[0], gy.ravel() + center_xy[1],
                     table_z + params.thickness / 2 + texture], axis=1).astype(np.float32)
    return rest, texture


def grid_faces(n: int) -> np.ndarray:
    """The (2 (n-1)^2, 3) triangles of an n x n grid, read-only."""
    idx = np.arange(n * n, dtype=np.int32).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int32)
    faces.setflags(write=False)
    return faces


def lumped_masses(params: ClothParams) -> np.ndarray:
    """(n*n,) kg: edge and corner vertices own half / a quarter of a cell."""
    n = params.resolution
    wgt = np.ones((n, n))
    wgt[0, :] *= 0.5
    wgt[-1, :] *= 0.5
    wgt[:, 0] *= 0.5
    wgt[:, -1] *= 0.5
    return wgt.ravel() * params.mass_kg / wgt.sum()


def grid_edges(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The stretch edges of an n x n grid (along the rows, then the columns) as their ends."""
    idx = np.arange(n * n, dtype=np.int32).reshape(n, n)
    return np.concatenate([idx[:, :-1].ravel(), idx[:-1, :].ravel()]), \
        np.concatenate([idx[:, 1:].ravel(), idx[1:, :].ravel()])


# m/N: a diagonal pushed shorter on the hinges' grid carries next to no force (see grid_constraints)
SHEAR_COMPRESSION_COMPLIANCE = 1.0e6


def grid_constraints(n: int, h: float, p: ClothParams):
    """Distance constraints of an n x n grid, then the bending ones (p.bending: skip-one
    distance springs, or hinges on every three consecutive vertices of a row or a column,
    their ends in ci, cj and their middle in cm; cm is -1 for a distance constraint), sorted
    into colours in which no vertex repeats (so each colour is one race-free parallel
    launch). A hinge's rest bend is the caller's to fill in."""
    idx = np.arange(n * n, dtype=np.int32).reshape(n, n)  # idx[row, col], x along col
    groups: list[tuple[np.ndarray, np.ndarray, np.ndarray, float, float, float]] = []
    none = np.full((n, n), -1, dtype=np.int32)

    def add(a, b, m, rest, compliance, colour_of, colours=2, compliance_c=None):
        for colour in range(colours):
            sel = colour_of == colour
            groups.append((a[sel].ravel(), b[sel].ravel(), m[sel].ravel(), rest, compliance,
                           compliance if compliance_c is None else compliance_c))

    cols = np.arange(n)[None, :]
    rows = np.arange(n)[:, None]
    cc, rr = np.broadcast_to(cols, (n, n)), np.broadcast_to(rows, (n, n))
    s2 = math.sqrt(2.0) * h
    add(idx[:, :-1], idx[:, 1:], none[:, :-1], h, p.stretch_compliance, cc[:, :-1] % 2,
        compliance_c=p.compression_compliance)
    add(idx[:-1, :], idx[1:, :], none[:-1, :], h, p.stretch_compliance, rr[:-1, :] % 2,
        compliance_c=p.compression_compliance)
    # In-plane shear lengthens one diagonal of a cell and shortens the other; a fold along a
    # grid line shortens both (to a third across a crease). On the hinges, which carry the
    # bending, the diagonals pull in tension only, each twice as stiff (the same shear modulus):
    # pushing in compression, they were struts that sprang folds open. The springs keep both ways.
    shear, shear_c = p.shear_compliance, None
    if p.bending == "hinges":
        shear, shear_c = p.shear_compliance / 2.0, SHEAR_COMPRESSION_COMPLIANCE
    add(idx[:-1, :-1], idx[1:, 1:], none[:-1, :-1], s2, shear, rr[:-1, :-1] % 2, compliance_c=shear_c)
    add(idx[:-1, 1:], idx[1:, :-1], none[:-1, 1:], s2, shear, rr[:-1, 1:] % 2, compliance_c=shear_c)
    if n >= 3 and p.bending == "hinges":  # hinges three apart share no vertex
        add(idx[:, :-2], idx[:, 2:], idx[:, 1:-1], 0.0, p.bend_compliance, cc[:, :-2] % 3, colours=3)
        add(idx[:-2, :], idx[2:, :], idx[1:-1, :], 0.0, p.bend_compliance, rr[:-2, :] % 3, colours=3)
    elif n >= 3:
        add(idx[:, :-2], idx[:, 2:], none[:, :-2], 2 * h, p.bend_compliance, (cc[:, :-2] // 2) % 2)
        add(idx[:-2, :], idx[2:, :], none[:-2, :], 2 * h, p.bend_compliance, (rr[:-2, :] // 2) % 2)
    groups = [g for g in groups if len(g[0])]
    ci = np.concatenate([g[0] for g in groups]).astype(np.int32)
    cj = np.concatenate([g[1] for g in groups]).astype(np.int32)
    cm = np.concatenate([g[2] for g in groups]).astype(np.int32)
    rest = np.concatenate([np.full(len(g[0]), g[3]) for g in groups]).astype(np.float32)
    comp = np.concatenate([np.full(len(g[0]), g[4]) for g in groups]).astype(np.float32)
    comp_c = np.concatenate([np.full(len(g[0]), g[5]) for g in groups]).astype(np.float32)
    offsets, o = [], 0
    for g in groups:
        offsets.append((o, len(g[0])))
        o += len(g[0])
    return ci, cj, cm, rest, comp, comp_c, offsets
