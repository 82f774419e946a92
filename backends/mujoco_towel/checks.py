"""The towel's behaviour checks run on the MuJoCo flex towel. Each returns its figures as a dict;
tests/backends/test_referee.py states the predictions and prints them."""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np

from flatten.cloth import ClothSpec, peirce_bending_length

from .model import BALL_RADIUS, DEFAULT, TOWEL, Referee, towel_xml


def step_stable(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """One mj_step. MuJoCo resets an unstable simulation (NaN or huge accelerations) to its initial
    state, warns in MUJOCO_LOG.TXT and goes on; a check's figure from such a run would be a reset
    towel's, so it raises instead."""
    mujoco.mj_step(m, d)
    if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
        raise RuntimeError(f"MuJoCo's simulation went unstable (NaN or huge accelerations) at t = {d.time:.4f} s")


class Towel:
    """A compiled model and its data, with the vertices' positions in world coordinates."""

    def __init__(self, spec: ClothSpec = TOWEL, ref: Referee = DEFAULT, **xml_kwargs):
        self.spec, self.ref = spec, ref
        self.m = mujoco.MjModel.from_xml_string(towel_xml(spec, ref, **xml_kwargs))
        self.d = mujoco.MjData(self.m)
        mujoco.mj_forward(self.m, self.d)
        self.rest = self.d.flexvert_xpos.copy()
        self.bodies = self.m.flex_vertbodyid[: self.m.flex_vertnum[0]].copy()
        self._lump_mass_by_area()
        self.ball = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_GEOM, "ball")
        self.table = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_GEOM, "table")
        self.cpu_s = 0.0
        self.sim_s = 0.0

    def _lump_mass_by_area(self) -> None:
        """flexcomp gives each point mass / npoints; a node of the cloth carries the area of its
        quarter-cells (an edge node half an interior one's, a corner a quarter), so the edges
        do not weigh twice what they should (it would lengthen a cantilever's tip moment)."""
        x = self.rest
        h = np.min(np.linalg.norm(np.diff(x[:2], axis=0), axis=1))
        share = np.ones(len(x))
        for axis in (0, 1):
            lo, hi = x[:, axis].min(), x[:, axis].max()
            share *= np.where((np.abs(x[:, axis] - lo) < 1e-9) | (np.abs(x[:, axis] - hi) < 1e-9), 0.5, 1.0)
        for i, b in enumerate(self.bodies):
            if b != 0:  # pinned vertices belong to the world
                self.m.body_mass[b] = self.spec.areal_density_kg_m2 * h * h * share[i]
        mujoco.mj_setConst(self.m, self.d)

    def positions(self) -> np.ndarray:
        return self.d.flexvert_xpos.copy()

    def set_positions(self, x: np.ndarray) -> None:
        """Moves each free vertex to x (its three slide joints), at rest."""
        for i, b in enumerate(self.bodies):
            if b == 0:
                continue
            adr = self.m.jnt_qposadr[self.m.body_jntadr[b]]
            self.d.qpos[adr:adr + 3] = x[i] - self.rest[i]
        self.d.qvel[:] = 0.0
        mujoco.mj_forward(self.m, self.d)

    def step(self, seconds: float, on_step=None) -> None:
        t0 = time.process_time()
        for _ in range(round(seconds / self.m.opt.timestep)):
            step_stable(self.m, self.d)
            if on_step is not None:
                on_step(self)
        self.cpu_s += time.process_time() - t0
        self.sim_s += seconds

    @property
    def cpu_per_sim_s(self) -> float:
        return self.cpu_s / max(self.sim_s, 1e-9)

    def ball_xyz(self) -> np.ndarray:
        return self.d.geom_xpos[self.ball].copy()

    def contact_forces(self) -> tuple[np.ndarray, float]:
        """(world force of the cloth on the ball, normal force of the table on the cloth); a ball
        touching the bare table counts in neither."""
        on_ball, table_n, f6 = np.zeros(3), 0.0, np.zeros(6)
        for i in range(self.d.ncon):
            c = self.d.contact[i]
            mujoco.mj_contactForce(self.m, self.d, i, f6)
            world = c.frame.reshape(3, 3).T @ f6[:3]  # the force on geom[1] (normal from geom[0] to geom[1])
            touches = (c.geom[0], c.geom[1])
            if self.ball in touches and self.table in touches:
                continue  # the ball on the bare table: not the cloth's
            if self.ball in touches:
                on_ball += world if c.geom[1] == self.ball else -world
            elif self.table in touches:
                table_n += f6[0]
        return on_ball, table_n

    def coverage(self, cell: float = 0.002) -> float:
        """Area of the table under the cloth (xy projection of its triangles), over the flat area."""
        x = self.positions()
        tri = self.m.flex_elem[: 3 * self.m.flex_elemnum[0]].reshape(-1, 3)
        lo, hi = x[:, :2].min(axis=0), x[:, :2].max(axis=0)
        gx, gy = np.meshgrid(np.arange(lo[0], hi[0], cell) + cell / 2, np.arange(lo[1], hi[1], cell) + cell / 2)
        p = np.stack([gx.ravel(), gy.ravel()], axis=1)
        covered = np.zeros(len(p), bool)
        for a, b, c in x[tri][:, :, :2]:
            v0, v1, v2 = b - a, c - a, p - a
            den = v0[0] * v1[1] - v1[0] * v0[1]
            if abs(den) < 1e-12:
                continue
            u = (v2[:, 0] * v1[1] - v1[0] * v2[:, 1]) / den
            w = (v0[0] * v2[:, 1] - v2[:, 0] * v0[1]) / den
            covered |= (u >= 0) & (w >= 0) & (u + w <= 1)
        rx = self.rest
        flat = (rx[:, 0].max() - rx[:, 0].min()) * (rx[:, 1].max() - rx[:, 1].min())
        return float(covered.sum() * cell * cell / flat)


# ----------------------------------------------------------------------------- Peirce's cantilever


def cantilever(spec: ClothSpec = TOWEL, ref: Referee = DEFAULT, *, flap_m: float = 0.06,
               width_m: float = 0.06, spacing_m: float = 0.005, clamp_m: float = 0.02, seconds: float = 3.0) -> dict:
    """Peirce's cantilever as backends/warp_cloth/cantilever.py runs it: a strip width_m wide is
    held flat over clamp_m (its vertices pinned to the world, which also holds the slope at the
    clamp) and its last flap_m hangs free, high above any table, for `seconds`; the chord angle of
    the middle of the tip below the clamp's edge gives the bending length by Peirce's formula."""
    nx, ny = round((clamp_m + flap_m) / spacing_m) + 1, round(width_m / spacing_m) + 1
    ids = np.arange(nx * ny)
    # flexcomp numbers grid points with the last axis fastest: id = ix * ny + iy
    ix = ids // ny
    clamp_cols = round(clamp_m / spacing_m)
    pins = tuple(int(i) for i in ids[ix <= clamp_cols])
    # Rayleigh damping settles the swing (no effect on the rest shape). No self-collision: a flat
    # grid's triangles that share no vertex lie h / sqrt(2) apart, so with a flex radius over
    # h / (2 sqrt 2) they touch for good and stiffen the strip (4 mm cells with the 1.5 mm radius:
    # the flap stood out at 4 deg instead of ~47), and a cantilever never meets itself.
    ref = Referee(**{**ref.__dict__, "damping": max(ref.damping, 0.01), "selfcollide": "none"})
    towel = Towel(spec, ref, count=(nx, ny), spacing=spacing_m, pos=(0.0, 0.0, 0.3), pins=pins, finger_xyz=None,
                  table=False)
    x0 = towel.rest
    assert np.allclose(np.rint((x0[:, 0] - x0[:, 0].min()) / spacing_m), ix)  # the numbering above
    towel.step(seconds)
    x = towel.positions()
    clamp_x = x0[ix == clamp_cols, 0].mean()
    tip = (ix == nx - 1) & (np.abs(x0[:, 1] - x0[:, 1].mean()) < 0.26 * width_m)
    drop = x0[tip, 2].mean() - x[tip, 2].mean()
    run = x[tip, 0].mean() - clamp_x
    free = x0[tip, 0].mean() - clamp_x
    angle = math.degrees(math.atan2(drop, run))
    towel.step(0.5)
    still = float(np.abs(towel.positions()[tip, 2].mean() - x[tip, 2].mean()))
    return dict(free_m=float(free), chord_deg=angle, bending_length_m=peirce_bending_length(free, angle),
                tip_motion_last_half_s_m=still, cpu_per_sim_s=towel.cpu_per_sim_s, grid=(nx, ny))


# ----------------------------------------------------------------------------- press and drag


def press_drag(towel: Towel, start_xy, direction, distance: float, *, speed: float = 0.05, settle: float = 0.2,
               log: list | None = None) -> None:
    """Lower the ball onto the cloth at start_xy (its z servo's target below the table, so it
    presses with the clipped force), rest 0.1 s, drag `distance` along `direction` at `speed`,
    lift it, let the cloth settle. The servo targets are offsets from the ball's body origin."""
    d = towel.d
    origin = towel.ball_xyz()
    dt = towel.m.opt.timestep
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    target = np.array([start_xy[0] - origin[0], start_xy[1] - origin[1], 0.0])
    d.ctrl[:] = target
    towel.step(0.1)  # over the start point, in the air
    # down at `speed` until the target is 1 cm below where the ball would touch the bare table:
    # the servo then asks for over 10 N and its clip presses with press_n
    depth = origin[2] - BALL_RADIUS + 0.01
    steps = round(depth / speed / dt)
    for k in range(steps):
        d.ctrl[2] = -depth * (k + 1) / steps
        towel.step(dt)
    towel.step(0.1)

    def record(t):
        if log is not None:
            f, n = t.contact_forces()
            log.append((t.ball_xyz(), f, n))

    steps = round(distance / speed / dt)
    for k in range(steps):
        d.ctrl[:2] = target[:2] + u * distance * (k + 1) / steps
        towel.step(dt, on_step=record)
    towel.step(0.1)
    d.ctrl[2] = 0.0  # back up to the ball's starting height
    towel.step(0.2)
    towel.step(settle)


def drag_check(spec: ClothSpec = TOWEL, ref: Referee = DEFAULT, *, start=(0.0, 0.115), direction=(0.0, 1.0),
               distance: float = 0.08, press_n: float = 4.0) -> dict:
    """A flat towel pressed at start by the ball with press_n and dragged `distance` along
    `direction`. Returns how far the ball, the patch under it and the towel's centroid moved along
    the drag, the coverage before and after, the largest height of the cloth after, and the
    horizontal pull on the ball while dragging (its median over the drag's second half)."""
    towel = Towel(spec, ref, press_n=press_n, finger_xyz=(0.0, 0.0, 0.025))
    x0 = towel.positions()
    cov0 = towel.coverage()
    under = np.hypot(x0[:, 0] - start[0], x0[:, 1] - start[1]) < max(BALL_RADIUS, 0.6 * spec.size_m / (ref.n - 1))
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    log: list = []
    press_drag(towel, start, direction, distance, log=log)
    x = towel.positions()
    moved = (x - x0)[:, :2] @ u[:2]
    ball = np.array([b for b, _, _ in log])
    pulls = np.array([-(f[:2] @ u[:2]) for _, f, _ in log])  # the cloth pulls the ball back
    press = np.array([f[2] for _, f, _ in log])
    half = len(log) // 2
    return dict(ball_m=float((ball[-1] - ball[0])[:2] @ u[:2]), patch_m=float(moved[under].mean()),
                centroid_m=float(moved.mean()), coverage_before=cov0, coverage_after=towel.coverage(),
                height_after_m=float(x[:, 2].max()), pull_n=float(np.median(pulls[half:])),
                press_n=float(np.median(press[half:])), table_n=float(np.median([n for _, _, n in log[half:]])),
                ball_bottom_min_m=float(ball[:, 2].min() - BALL_RADIUS), cloth_min_z_m=float(x[:, 2].min()),
                cpu_per_sim_s=towel.cpu_per_sim_s)


# ----------------------------------------------------------------------------- a ruck, released


def ruck_profile(size: float, excess: float, length: float, n: int):
    """Material coordinate s in [0, size] -> (x, z) of a line with a raised-cosine bump of base
    `length` in its middle whose arc is `excess` longer than its base (the cloth is not
    stretched: the line is parametrised by arc length)."""
    u = np.linspace(0.0, length, 4001)

    def arc(a):
        return np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(u), np.diff(a / 2 * (1 - np.cos(2 * math.pi * u / length)))))])

    lo, hi = 0.0, length
    for _ in range(60):
        a = 0.5 * (lo + hi)
        lo, hi = (a, hi) if arc(a)[-1] - length < excess else (lo, a)
    s_bump = arc(a)
    start = (size - (length + excess)) / 2  # material length before the bump
    s = np.linspace(0.0, size, n)
    x = np.where(s < start, s, 0.0)
    z = np.zeros(n)
    in_bump = (s >= start) & (s <= start + length + excess)
    ub = np.interp(s[in_bump] - start, s_bump, u)
    x[in_bump] = start + ub
    z[in_bump] = a / 2 * (1 - np.cos(2 * math.pi * ub / length))
    after = s > start + length + excess
    x[after] = s[after] - excess
    return x - (size - excess) / 2, z, a


def ruck_release(spec: ClothSpec = TOWEL, ref: Referee = DEFAULT, *, excess: float = 0.05,
                 length: float = 0.156, seconds: float = 1.2, every: float = 0.1) -> dict:
    """The towel laid with a ruck across it (a raised cosine along x of base `length`, arc
    `excess` longer: what a 5 cm palm push leaves; 15.6 cm is the length of the heavy elastica's
    ruck with 5 cm of excess on c = 3 cm, docs/towel.md), unstretched, then let go. Returns the
    ruck's height at the start and every `every` s, the towel's span along x and the coverage at
    the end."""
    towel = Towel(spec, ref, finger_xyz=None)
    n = ref.n
    x = towel.rest.copy()
    px, pz, amp = ruck_profile(spec.size_m, excess, length, n)
    ix = np.rint((x[:, 0] - x[:, 0].min()) / (spec.size_m / (n - 1))).astype(int)
    x[:, 0] = px[ix]
    x[:, 2] = ref.flex_radius + pz[ix]
    towel.set_positions(x)
    heights = [float(towel.positions()[:, 2].max() - ref.flex_radius)]
    for _ in range(round(seconds / every)):
        towel.step(every)
        heights.append(float(towel.positions()[:, 2].max() - ref.flex_radius))
    y = towel.positions()
    return dict(amplitude_m=amp, heights_m=heights, span_m=float(y[:, 0].max() - y[:, 0].min()),
                span_start_m=float(px.max() - px.min()), coverage=towel.coverage(), cpu_per_sim_s=towel.cpu_per_sim_s)


# ----------------------------------------------------------------------------- a flipped corner


def flipped_corner(spec: ClothSpec = TOWEL, ref: Referee = DEFAULT, *, reach: float = 0.14,
                   distance: float = 0.08, press_n: float = 4.0, settle: float = 0.0,
                   inside: float = 0.02) -> dict:
    """The corner at the lowest x and highest y folded over the towel: every vertex whose distance
    from the corner along the diagonal is under the fold line's reflected across it and laid one
    cloth thickness (2 flex radii) above the layer under it. The fold line runs along the grid's
    triangle diagonals (flexcomp splits each cell along (1, 1)) and through vertices, so the
    fold is isometric: `reach` (how far the corner lands along the diagonal) is rounded to a
    whole number of cells. After `settle` s, the ball presses on the flap `inside` from its tip
    and drags `distance` towards the corner, (-1, 1). Returns how far the layer under the ball,
    the flap and the rest of the towel moved, and the coverage before and after."""
    towel = Towel(spec, ref, press_n=press_n, finger_xyz=(0.0, 0.0, 0.025))
    x = towel.rest.copy()
    half, h = spec.size_m / 2, spec.size_m / (ref.n - 1)
    cells = max(2, round(reach / h))
    diag = ((x[:, 0] + half) + (half - x[:, 1])) / math.sqrt(2)  # distance from the corner along (1, -1)
    fold_at = cells * h / math.sqrt(2)
    flap = diag < fold_at - 1e-9
    shift = 2 * (fold_at - diag[flap]) / math.sqrt(2)
    x[flap, 0] += shift
    x[flap, 1] -= shift
    x[flap, 2] += 2 * ref.flex_radius + 0.0005
    towel.set_positions(x)
    cov_laid = towel.coverage()
    if settle > 0:
        towel.step(settle)
    x0 = towel.positions()
    cov0 = towel.coverage()
    tip = x0[np.argmin(diag)]
    u = np.array([-1.0, 1.0]) / math.sqrt(2)
    # 2 cm inside the tip (Warp's check: 1 cm): there the flap's 90 deg wedge is 4 cm wide, so the
    # ball, which reaches the layer below 8 mm from its axis, touches the flap alone
    start = tip[:2] + inside * u
    near = np.hypot(x0[:, 0] - start[0], x0[:, 1] - start[1]) < max(BALL_RADIUS, 0.75 * h)
    below, top = near & ~flap, near & flap
    log: list = []
    press_drag(towel, start, u, distance, log=log)
    y = towel.positions()
    moved = (y - x0)[:, :2] @ u
    ball = np.array([b for b, _, _ in log])
    return dict(reach_m=cells * h, below_n=int(below.sum()), moved_below_m=float(moved[below].mean()),
                moved_top_m=float(moved[top].mean()), moved_flap_m=float(moved[flap].mean()),
                moved_rest_m=float(moved[~flap].mean()), ball_m=float((ball[-1] - ball[0])[:2] @ u),
                coverage_laid=cov_laid, coverage_folded=cov0, coverage_after=towel.coverage(),
                cpu_per_sim_s=towel.cpu_per_sim_s)


# ----------------------------------------------------------------------------- crease recovery


def folded_back(flat: np.ndarray, gap: float, line_x: float) -> tuple[np.ndarray, np.ndarray]:
    """The flat strip folded along its grid line nearest x = line_x, as
    backends/warp_cloth/crease.py folds the Warp cloth: the cloth beyond laid back `gap` above
    the rest, the fold line's own vertices half-way up. Returns the folded positions and each
    vertex's distance along the strip from the fold line."""
    columns = np.unique(flat[:, 0].round(6))
    line = float(columns[np.argmin(np.abs(columns - line_x))])
    s = flat[:, 0] - line
    on_line = np.abs(s) < 0.25 * float(np.min(np.diff(columns)))
    top = (s > 0) & ~on_line
    x = flat.copy()
    x[top, 0] = line - s[top]
    x[top, 2] += gap
    x[on_line, 2] += 0.5 * gap
    return x, s


def crease_recovery(spec: ClothSpec = TOWEL, ref: Referee | None = None, *, plastic: bool = True,
                    size_m: float = 0.1, width_m: float = 0.1, spacing_m: float = 0.005, gap_m: float | None = None,
                    hold_s: float = 2.0, recover_s: float = 3.0, every_s: float = 0.5, held_kg: float = 1e4) -> dict:
    """The crease-recovery test (AATCC 66 / ISO 2313) as backends/warp_cloth/crease.py runs it on
    the Warp towel: a weightless strip (size_m along x, width_m along y, gravity off) high in the
    air is folded flat in half along its middle grid line (the half beyond laid back over the rest
    `gap_m` above it, by default the towel's thickness, Warp's self_collision_distance; the fold
    line's vertices half-way up), both legs held for hold_s (every vertex farther than 1.5 cells
    from the fold line), then only the lower leg for recover_s. Returns the recovery angle (deg):
    between the lower leg (-x) and the chord from the crease to the middle of the free leg's tip
    (0: still folded flat, 180: flat again), the same every every_s of the recovery, and how far
    the held vertices drifted.

    The hold: flexcomp's pins hold a vertex where the flat grid puts it, not where the fold does,
    and overwriting the held vertices' slide joints (and zeroing their velocities) every step, as
    Warp's grab does, blew the strip up under the discrete integrator (its free vertices at 50
    m/s within 0.2 s, at 90 and 30 deg folds as well; stable without the overwrite). So a held
    vertex is made `held_kg` heavy (at rest, weightless: it moves under the crease's forces by
    F t^2 / 2M, 0.01 mm over the press), and a released one gets its own mass back. No
    self-collision (the legs are held apart during the press, the free leg opens away from the
    held one);
    Rayleigh damping 0.01 s (as the cantilever's) settles the free leg's swing. The plastic set
    lives in mjData.plastic."""
    ref = ref or Referee()
    ref = Referee(**{**ref.__dict__, "plastic": plastic, "selfcollide": "none", "damping": max(ref.damping, 0.01),
                     "flex_radius": min(ref.flex_radius, 0.001)})
    nx, ny = round(size_m / spacing_m) + 1, round(width_m / spacing_m) + 1
    towel = Towel(spec, ref, count=(nx, ny), spacing=spacing_m, pos=(0.0, 0.0, 0.3), finger_xyz=None, table=False)
    m, d = towel.m, towel.d
    m.opt.gravity[:] = 0.0  # weightless, as the standard's instrument makes the crease
    gap = spec.thickness_m if gap_m is None else gap_m
    flat = towel.rest
    x, s = folded_back(flat, gap, 0.5 * (flat[:, 0].min() + flat[:, 0].max()))
    towel.set_positions(x)
    qall = np.array([m.jnt_qposadr[m.body_jntadr[b]] + k for b in towel.bodies for k in range(3)])
    own = m.body_mass[towel.bodies].copy()

    def positions() -> np.ndarray:  # from qpos: flexvert_xpos lags a step behind after mj_step
        return towel.rest + d.qpos[qall].reshape(-1, 3)

    middle = np.abs(flat[:, 1] - flat[:, 1].mean()) < 0.25 * (flat[:, 1].max() - flat[:, 1].min())
    tip = middle & (s > s.max() - 1e-6)
    crease = middle & (np.abs(s) < 0.25 * spacing_m)  # the fold line's vertices
    along = np.array([-1.0, 0.0, 0.0])  # the lower leg runs from the crease towards -x

    def angle() -> float:
        y = positions()
        chord = y[tip].mean(axis=0) - y[crease].mean(axis=0)
        return math.degrees(math.acos(float(np.clip(chord @ along / np.linalg.norm(chord), -1.0, 1.0))))

    legs = np.abs(s) > 1.5 * spacing_m
    lower = s < -1.5 * spacing_m
    angles: list[float] = []
    drift, pressed, set_after_hold = 0.0, 0.0, 0.0
    t0 = time.process_time()
    for held, seconds in ((legs, hold_s), (lower, recover_s)):
        m.body_mass[towel.bodies] = np.where(held, held_kg, own)
        state = d.qpos.copy(), d.plastic.copy()
        mujoco.mj_setConst(m, d)  # the masses take effect (it overwrites d's state: put back)
        d.qpos[:], d.plastic[:] = state
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        steps, every = round(seconds / m.opt.timestep), max(1, round(every_s / m.opt.timestep))
        for k in range(steps):
            step_stable(m, d)
            if held is lower and (k + 1) % every == 0:
                angles.append(angle())
        drift = max(drift, float(np.linalg.norm(positions()[held] - x[held], axis=1).max()))
        if held is legs:
            pressed = angle()
            set_after_hold = float(np.abs(d.plastic).max()) if m.nplastic else 0.0
    towel.cpu_s += time.process_time() - t0
    towel.sim_s += hold_s + recover_s
    m.body_mass[towel.bodies] = own
    return dict(angle_deg=angle(), angles_deg=angles, pressed_deg=pressed, grid=(nx, ny), spacing_m=spacing_m,
                gap_m=gap, held_drift_m=drift, plastic_max=float(np.abs(d.plastic).max()) if m.nplastic else 0.0,
                plastic_after_hold=set_after_hold, finite=bool(np.isfinite(positions()).all()),
                cpu_per_sim_s=towel.cpu_per_sim_s)


# ----------------------------------------------------------------------------- a fold pressed by a palm


def pressed_fold(spec: ClothSpec = TOWEL, ref: Referee | None = None, *, plastic: bool = True, flap_m: float = 0.085,
                 length_m: float | None = None, width_m: float = 0.1, spacing_m: float | None = None,
                 gap_m: float | None = None, press_s: float = 1.0, settle_s: float = 3.0,
                 held_kg: float = 1e4) -> dict:
    """backends/warp_cloth/crease.py pressed_fold on the MuJoCo towel, on the table with gravity:
    a strip of the towel (length_m along x, by default the towel's 0.35 m; width_m along y) whose
    last flap_m along x (to the nearest grid line) is folded back over it `gap_m` above the layer
    under it (by default the towel's thickness, 2 flex radii: the layers touch), the fold line's
    vertices half-way up; the flap (every vertex farther than 1.5 cells beyond the fold line) held
    where it lies for press_s (a palm), released, and left settle_s. Returns how far the flap's
    tip moved from where the palm left it (the largest over the tip's vertices) and the largest
    plastic set.

    The palm holds as crease_recovery's hold does: a held vertex is made `held_kg` heavy, and
    gravity-compensated (body_gravcomp 1) so that its weight does not press it into the layer under
    it; released, it gets its own mass and weight back. The grid is by default the Warp towel's
    (0.35 m / 39 cells, 8.97 mm, along both axes; the 1.5 mm flex radius is far under the
    h / (2 sqrt 2) self-collision needs). Self-collision on (the flap rests on the layer under
    it, cloth on cloth 0.8); Rayleigh damping 0.01 s (as the cantilever's and the crease's)."""
    ref = ref or Referee()
    ref = Referee(**{**ref.__dict__, "plastic": plastic, "selfcollide": "auto", "damping": max(ref.damping, 0.01)})
    length = spec.size_m if length_m is None else length_m
    h = spec.size_m / 39 if spacing_m is None else spacing_m
    nx, ny = round(length / h) + 1, round(width_m / h) + 1
    towel = Towel(spec, ref, count=(nx, ny), spacing=h, pos=(0.0, 0.0, ref.flex_radius), finger_xyz=None)
    m, d = towel.m, towel.d
    gap = spec.thickness_m if gap_m is None else gap_m
    flat = towel.rest
    x, s = folded_back(flat, gap, flat[:, 0].max() - flap_m)
    towel.set_positions(x)
    qall = np.array([m.jnt_qposadr[m.body_jntadr[b]] + k for b in towel.bodies for k in range(3)])
    own = m.body_mass[towel.bodies].copy()
    own_comp = m.body_gravcomp[towel.bodies].copy()

    def positions() -> np.ndarray:  # from qpos: flexvert_xpos lags a step behind after mj_step
        return towel.rest + d.qpos[qall].reshape(-1, 3)

    flap = s > 1.5 * h
    tip = s > s.max() - 1e-6
    none = np.zeros(len(s), bool)
    drift, left, set_after_press = 0.0, x.copy(), 0.0
    t0 = time.process_time()
    for held, seconds in ((flap, press_s), (none, settle_s)):
        m.body_mass[towel.bodies] = np.where(held, held_kg, own)
        m.body_gravcomp[towel.bodies] = np.where(held, 1.0, own_comp)
        state = d.qpos.copy(), d.qvel.copy(), d.plastic.copy()
        mujoco.mj_setConst(m, d)  # the masses take effect (it overwrites d's state: put back)
        d.qpos[:], d.qvel[:], d.plastic[:] = state
        if held is flap:
            d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        for _ in range(round(seconds / m.opt.timestep)):
            step_stable(m, d)
        if held is flap:
            left = positions()
            drift = float(np.linalg.norm(left[flap] - x[flap], axis=1).max())
            set_after_press = float(np.abs(d.plastic).max()) if m.nplastic else 0.0
    towel.cpu_s += time.process_time() - t0
    towel.sim_s += press_s + settle_s
    m.body_mass[towel.bodies] = own
    m.body_gravcomp[towel.bodies] = own_comp
    y = positions()
    moved = y - left
    return dict(tip_moved_m=float(np.linalg.norm(moved[tip], axis=1).max()),
                tip_shift_m=tuple(float(v) for v in moved[tip].mean(axis=0)),
                lower_shift_m=tuple(float(v) for v in moved[s < -1.5 * h].mean(axis=0)),
                tip_from_laid_m=float(np.linalg.norm(y[tip] - x[tip], axis=1).max()),
                tip_lift_m=float((y[tip, 2] - left[tip, 2]).max()), flap_m=float(s.max()),
                grid=(nx, ny), spacing_m=h, gap_m=gap, held_drift_m=drift,
                plastic_after_press=set_after_press,
                plastic_max=float(np.abs(d.plastic).max()) if m.nplastic else 0.0,
                finite=bool(np.isfinite(y).all()), cpu_per_sim_s=towel.cpu_per_sim_s)
