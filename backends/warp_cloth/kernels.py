"""The Warp kernels of one cloth substep but its own forces (those are constraints.py's): the
pinch and the grip, prediction, the layers' search, contact with the table, the ball and the
layers under it, friction and velocities, the tethers, and the top-down raster of the coverage
(backends/warp_cloth/cloth.py launches them).

Warp reads these functions' annotations (`wp.array(dtype=...)`) to compile them: they are
Warp's types, not Python's.
"""

from __future__ import annotations

import warp as wp

# ----------------------------------------------------------------------------- kernels
# One substep: [layer search every few substeps] -> pinch candidates -> predict ->
# iterations x (12 constraint colours, then tethers + ball/layer/table contact) ->
# friction + velocity -> pinch tethers (only when a grip starts or ends).
# Everything that changes per step lives in small arrays, so a whole step can be captured
# once as a Warp graph and replayed without Python launch overhead (CPU and CUDA).


SUPPORTS = 4  # lower-layer vertices remembered per vertex by the layering search
TETHER_SLACK = 1.03  # long-range attachments leave the first 3 % of stretch to XPBD
LOAD_UNIT = 12  # one vertex weight in `covered` (divisible by 1..4 supports: exact int shares)
_MAX_LOAD = 8 * LOAD_UNIT  # at most 8 layers' weight counted on a vertex
ANCHOR_TAUT = 1.3  # edge stretch beyond which the finger's squeeze no longer holds a lower layer


@wp.func
def _pinch_radius(gap: float, r: float, pinch_gap: float, pinch_min_r: float):
    # radius of the disc where ball surface and table are closer than pinch_gap
    h = r - (pinch_gap - gap)
    return wp.max(wp.sqrt(wp.max(r * r - h * h, 0.0)), pinch_min_r)


@wp.kernel
def pinch_candidates(x: wp.array(dtype=wp.vec3), pinched: wp.array(dtype=int), grabbed: wp.array(dtype=int),
                      ball_c: wp.array(dtype=wp.vec3), ball_r: wp.array(dtype=float), ball_on: wp.array(dtype=int),
                      pin_count: wp.array(dtype=int), cand_top: wp.array(dtype=float), covered: wp.array(dtype=int),
                      k: int, table_z: float, pinch_gap: float, pinch_min_r: float):
    # highest cloth under the ball at first touch: only that layer gets gripped
    i = wp.tid()
    if ball_on[0] == 0 or pin_count[0] != 0 or grabbed[i] != 0 or covered[i] != 0:
        return  # a covered vertex is not the top layer, however flat the ball squeezed the stack
    c = ball_c[k]
    r = ball_r[0]
    gap = c[2] - r - table_z
    if gap > pinch_gap:
        return
    p = x[i]
    dx = p[0] - c[0]
    dy = p[1] - c[1]
    if dx * dx + dy * dy <= wp.pow(_pinch_radius(gap, r, pinch_gap, pinch_min_r), 2.0) and p[2] < c[2] - 0.5 * r:
        wp.atomic_max(cand_top, 0, p[2] - table_z)


@wp.kernel
def grip_state(pin_count: wp.array(dtype=int), cand_top: wp.array(dtype=float), resist: wp.array(dtype=int),
                grip_mu: wp.array(dtype=float), grip_top: wp.array(dtype=float), force: wp.array(dtype=float),
                slipped: wp.array(dtype=int),
                ball_c: wp.array(dtype=wp.vec3), ball_r: wp.array(dtype=float), ball_on: wp.array(dtype=int),
                k: int, table_z: float, pinch_gap: float, mu_ball: float, mu_table: float, mu_self: float,
                layer_h: float, stack_moves: int):
    # one thread: does the finger still hold its patch?  (see ClothParams.finger_force)
    if ball_on[0] == 0 or ball_c[k][2] - ball_r[0] - table_z > pinch_gap:
        slipped[0] = 0  # lifted: the next touch grips afresh
        return
    if pin_count[0] == 0:
        # a grip may start now: the patch's underside rubs on the table, or, where the top
        # layer slides over the lower ones (cloth on cloth weaker than cloth on table), on a lower layer
        grip_mu[0] = mu_table
        grip_top[0] = cand_top[0]  # height of the layer the grip takes
        if cand_top[0] > layer_h and stack_moves == 0:
            grip_mu[0] = mu_self
        return
    pull = wp.sqrt(float(resist[0]) * float(resist[0]) + float(resist[1]) * float(resist[1])) * 1.0e-6
    if pull > (mu_ball - grip_mu[0]) * force[0]:
        slipped[0] = 1


@wp.kernel
def predict(x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), x_prev: wp.array(dtype=wp.vec3),
             inv_m: wp.array(dtype=float), w: wp.array(dtype=float), pinched: wp.array(dtype=int),
             grabbed: wp.array(dtype=int), grab_target: wp.array(dtype=wp.vec3),
             depth_table: wp.array(dtype=float), depth_ball: wp.array(dtype=float),
             depth_self: wp.array(dtype=float),
             ball_c: wp.array(dtype=wp.vec3), ball_v: wp.array(dtype=wp.vec3),
             ball_r: wp.array(dtype=float), ball_on: wp.array(dtype=int), sub_dt: wp.array(dtype=float),
             pin_count: wp.array(dtype=int), cand_top: wp.array(dtype=float), slipped: wp.array(dtype=int),
             anchored: wp.array(dtype=int), grip_top: wp.array(dtype=float), pin_tether_to: wp.array(dtype=int),
             pin_tether_len: wp.array(dtype=float), covered: wp.array(dtype=int), taut: wp.array(dtype=int),
             k: int, remaining: int, gravity: float, damping: float, max_speed: float,
             table_z: float, r_c: float, pinch_gap: float, pinch_min_r: float, pinch_release: float,
             layer_gap: float, stack_moves: int):
    i = wp.tid()
    dt = sub_dt[0]
    p = x[i]
    x_prev[i] = p
    depth_table[i] = 0.0
    depth_ball[i] = 0.0
    depth_self[i] = 0.0
    if grabbed[i] != 0:
        # kinematic handle: reach the step's target linearly over the remaining substeps
        x[i] = p + (grab_target[i] - p) / float(remaining)
        w[i] = 0.0
        pinched[i] = 0
        anchored[i] = 0
        return
    pin = int(0)
    anchor = int(0)
    if ball_on[0] != 0:
        c = ball_c[k]
        r = ball_r[0]
        gap = c[2] - r - table_z  # ball bottom above the table
        if gap <= pinch_gap and slipped[0] == 0:
            r_pin = _pinch_radius(gap, r, pinch_gap, pinch_min_r)
            dx = p[0] - c[0]
            dy = p[1] - c[1]
            rho = wp.sqrt(dx * dx + dy * dy)
            if pinched[i] != 0:
                if rho <= r_pin * pinch_release:
                    pin = 1
            elif pin_count[0] == 0 and rho <= r_pin and p[2] < c[2] - 0.5 * r:
                # grip only at first touch (a sliding finger must not sweep the cloth ahead
                # into a pile under it); the whole stack where the table is the weakest
                # interface under the finger (Coulomb), else only the top layer of a fold
                if stack_moves != 0 or (p[2] - table_z >= cand_top[0] - 0.5 * layer_gap and covered[i] == 0):
                    pin = 1
            if pin == 0 and pin_count[0] != 0 and pin_tether_to[i] >= 0 and stack_moves == 0:
                # the layers under the gripped one are squeezed onto the table by the finger's
                # force: held by mu_table*F below, dragged by only mu_self*F from the layer
                # sliding over them, they stay put (instead of being ploughed by a ball that in
                # truth rides on top of them).  Only cloth far from the grip along the sheet
                # (another layer, not the gripped layer's own skirt), so no edge is fought over.
                far = TETHER_SLACK * pinch_release * (r + r_pin)
                reach = r
                if anchored[i] != 0:
                    reach = r * pinch_release
                hz = p[2] - table_z
                lower = hz < grip_top[0] + 0.5 * layer_gap and (covered[i] != 0 or hz < grip_top[0] - 0.5 * layer_gap)
                if rho <= reach and pin_tether_len[i] > far and lower:
                    # ... and only while no edge of it is pulled taut (see taut_edges): then it
                    # belongs to a layer being dragged, and the sheet's tension beats the squeeze
                    anchor = 1
                    if taut[i] != 0:
                        anchor = 0
    pinched[i] = pin
    anchored[i] = anchor
    if anchor != 0:
        x[i] = wp.vec3(p[0], p[1], wp.max(p[2], table_z + r_c))
        w[i] = 0.0
        return
    if pin != 0:
        # squeezed: stick to the ball horizontally (the arm drives it, the cloth cannot resist)
        bv = ball_v[0]
        x[i] = wp.vec3(p[0] + bv[0] * dt, p[1] + bv[1] * dt, wp.max(p[2], table_z + r_c))
        w[i] = 0.0
        wp.atomic_add(pin_count, 1, 1)
        return
    vel = v[i] * wp.exp(-damping * dt) + wp.vec3(0.0, 0.0, gravity * dt)
    s = wp.length(vel)
    if s > max_speed:
        vel = vel * (max_speed / s)
    x[i] = p + vel * dt
    w[i] = inv_m[i]


@wp.kernel
def taut_edges(x: wp.array(dtype=wp.vec3), taut: wp.array(dtype=int), n_side: int, limit: float):
    # 1 where a stretch edge of the vertex is longer than `limit` (read-only on x: no races)
    i = wp.tid()
    p = x[i]
    row = i / n_side
    col = i - row * n_side
    t = int(0)
    if col > 0 and wp.length(x[i - 1] - p) > limit:
        t = 1
    if col < n_side - 1 and wp.length(x[i + 1] - p) > limit:
        t = 1
    if row > 0 and wp.length(x[i - n_side] - p) > limit:
        t = 1
    if row < n_side - 1 and wp.length(x[i + n_side] - p) > limit:
        t = 1
    taut[i] = t


@wp.kernel
def pinch_tethers(pinched: wp.array(dtype=int), pin_count: wp.array(dtype=int), rest: wp.array(dtype=wp.vec3),
                   tether_to: wp.array(dtype=int), tether_len: wp.array(dtype=float), n: int, slack: float):
    # tie every vertex to the nearest gripped one (in the flat cloth) when a grip starts, untie
    # when it ends; O(n^2) but only on those two substeps of a press
    i = wp.tid()
    if pin_count[1] == 0:
        if pin_count[0] != 0:
            tether_to[i] = -1
        return
    if pin_count[0] != 0:
        return
    best = float(1.0e9)
    best_j = int(-1)
    for j in range(n):
        if pinched[j] != 0:
            d = wp.length(rest[i] - rest[j])
            if d < best:
                best = d
                best_j = j
    tether_to[i] = best_j
    tether_len[i] = best * slack


@wp.kernel
def roll_pinch_count(pin_count: wp.array(dtype=int), cand_top: wp.array(dtype=float), resist: wp.array(dtype=int)):
    pin_count[0] = pin_count[1]
    pin_count[1] = 0
    resist[0] = resist[2]
    resist[1] = resist[3]
    resist[2] = 0
    resist[3] = 0
    cand_top[0] = -1.0e9


@wp.kernel
def find_supports(grid: wp.uint64, x: wp.array(dtype=wp.vec3), supports: wp.array(dtype=int, ndim=2),
                   covered: wp.array(dtype=int), load_prev: wp.array(dtype=int), n_side: int, radius: float,
                   reach: float, layer_gap: float):
    # for each vertex, the nearest few vertices of *other* parts of the cloth just below it
    i = wp.tid()
    p = x[i]
    for s in range(SUPPORTS):
        supports[i, s] = -1
    ri = i / n_side
    ci = i - ri * n_side
    best_d = wp.vec4(1.0e9, 1.0e9, 1.0e9, 1.0e9)
    best_j = wp.vec4i(-1, -1, -1, -1)
    q = wp.hash_grid_query(grid, p, reach)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        rj = j / n_side
        cj = j - rj * n_side
        if wp.max(wp.abs(ri - rj), wp.abs(ci - cj)) <= 2:
            continue  # own neighbourhood: bending handles it
        o = x[j]
        dz = p[2] - o[2]
        if dz <= 0.0 or dz > 2.0 * layer_gap:
            continue  # only cloth below, close enough to carry this vertex
        dh = wp.sqrt((p[0] - o[0]) * (p[0] - o[0]) + (p[1] - o[1]) * (p[1] - o[1]))
        if dh > radius:
            continue
        # insertion into the 4 nearest (ties broken by index: deterministic on any device)
        for s in range(SUPPORTS):
            if dh < best_d[s] or (dh == best_d[s] and j < best_j[s]):
                for t in range(SUPPORTS - 1, s, -1):
                    best_d[t] = best_d[t - 1]
                    best_j[t] = best_j[t - 1]
                best_d[s] = dh
                best_j[s] = j
                break
    ns = int(0)
    for s in range(SUPPORTS):
        supports[i, s] = best_j[s]
        if best_j[s] >= 0:
            ns += 1
    # the weight of this vertex and of what lay on it at the last search rests on its supports
    # (in 1/12 vertex weights, ints: order-free sums); a stack's load reaches its bottom over
    # a few searches (every self_collision_every substeps)
    for s in range(ns):
        wp.atomic_add(covered, best_j[s], (LOAD_UNIT + wp.min(load_prev[i], _MAX_LOAD)) / ns)


@wp.func
def _tether(p: wp.vec3, x: wp.array(dtype=wp.vec3), a: int, length: float):
    if a < 0:
        return p
    d = p - x[a]
    dist = wp.length(d)
    if dist <= length:
        return p
    return x[a] + d * (length / dist)


@wp.kernel
def collide(x: wp.array(dtype=wp.vec3), w: wp.array(dtype=float),
             depth_table: wp.array(dtype=float), depth_ball: wp.array(dtype=float), depth_self: wp.array(dtype=float),
             ball_c: wp.array(dtype=wp.vec3), ball_r: wp.array(dtype=float), ball_on: wp.array(dtype=int),
             supports: wp.array(dtype=int, ndim=2), tether_to: wp.array(dtype=int),
             tether_len: wp.array(dtype=float), pin_tether_to: wp.array(dtype=int),
             pin_tether_len: wp.array(dtype=float), texture: wp.array(dtype=float), k: int, table_z: float, r_c: float,
             layer_gap: float, support_radius: float):
    i = wp.tid()
    if w[i] == 0.0:
        return
    p = x[i]
    # long-range attachments (Kim et al. 2012): never farther from a held or gripped vertex
    # than along the cloth.  One XPBD sweep per substep cannot carry a hanging cloth's weight,
    # or the friction of a dragged band, through 40 edges: without these it stretched 15-500 %
    # and sprang back when let go.
    p = _tether(p, x, tether_to[i], tether_len[i])
    p = _tether(p, x, pin_tether_to[i], pin_tether_len[i])
    if ball_on[0] != 0:
        c = ball_c[k]
        d = p - c
        if p[2] > c[2]:
            # above the ball's centre the finger is its rod: cloth is pushed aside, never onto
            # the top of the ball (from there a lifting finger carried a deep pile away with it)
            d = wp.vec3(d[0], d[1], 0.0)
        dist = wp.length(d)
        s = ball_r[0] + r_c
        if dist < s:
            n = wp.vec3(1.0, 0.0, 0.0)
            if dist > 1.0e-9:
                n = d / dist
            p = p + n * (s - dist)
            depth_ball[i] = depth_ball[i] + (s - dist)
    if layer_gap > 0.0:
        # one-sided: the upper layer rests on the lower one, which the table carries
        for t in range(SUPPORTS):
            j = supports[i, t]
            if j >= 0:
                o = x[j]
                dh2 = (p[0] - o[0]) * (p[0] - o[0]) + (p[1] - o[1]) * (p[1] - o[1])
                # only layers lying on the table: in a hanging cloth the sides of a fold are
                # vertical and pushing "up" would make it climb
                low = o[2] - table_z <= r_c + 3.0 * layer_gap
                if low and dh2 < support_radius * support_radius and p[2] < o[2] + layer_gap:
                    # at most 0.25 mm a substep, so a layer that landed inside another one is
                    # lifted out at <= 0.3 m/s instead of being shot out
                    lift = wp.min(o[2] + layer_gap - p[2], 0.00025)
                    depth_self[i] = depth_self[i] + lift
                    p = wp.vec3(p[0], p[1], p[2] + lift)
    lo = table_z + r_c + texture[i]
    if p[2] < lo:
        # the table last: the ball may push cloth down, never through the table
        depth_table[i] = depth_table[i] + (lo - p[2])
        p = wp.vec3(p[0], p[1], lo)
    x[i] = p


@wp.func
def _table_friction(p: wp.vec3, p0: wp.vec3, lim: float):
    sx = p[0] - p0[0]
    sy = p[1] - p0[1]
    lt = wp.sqrt(sx * sx + sy * sy)
    if lim <= 0.0 or lt <= 0.0:
        return p
    f = wp.min(1.0, lim / lt)
    return wp.vec3(p[0] - sx * f, p[1] - sy * f, p[2])


@wp.func
def _ball_friction(p: wp.vec3, p0: wp.vec3, c: wp.vec3, ball_move: wp.vec3, lim: float):
    n = p - c
    ln = wp.length(n)
    if lim <= 0.0 or ln <= 1.0e-9:
        return p
    n = n / ln
    rel = (p - p0) - ball_move  # slip relative to the moving ball surface
    rel_t = rel - n * wp.dot(rel, n)
    lt = wp.length(rel_t)
    if lt <= 0.0:
        return p
    return p - rel_t * wp.min(1.0, lim / lt)


@wp.kernel
def friction_velocity(x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), x_prev: wp.array(dtype=wp.vec3),
                       w: wp.array(dtype=float), depth_table: wp.array(dtype=float),
                       depth_ball: wp.array(dtype=float), depth_self: wp.array(dtype=float),
                       covered: wp.array(dtype=int), ball_c: wp.array(dtype=wp.vec3),
                       ball_v: wp.array(dtype=wp.vec3), ball_r: wp.array(dtype=float),
                       sub_dt: wp.array(dtype=float), slipped: wp.array(dtype=int), pin_count: wp.array(dtype=int),
                       resist: wp.array(dtype=int), tether_to: wp.array(dtype=int),
                       tether_len: wp.array(dtype=float), pin_tether_to: wp.array(dtype=int),
                       pin_tether_len: wp.array(dtype=float), texture: wp.array(dtype=float), k: int,
                       mu_table: float, mu_ball: float, mu_self: float, max_speed: float, g: float,
                       table_z: float, r_c: float):
    i = wp.tid()
    dt = sub_dt[0]
    p = x[i]
    p0 = x_prev[i]
    if w[i] > 0.0:
        # position-based Coulomb friction (Macklin et al. 2014): the tangential slip of this
        # substep is cancelled up to mu x the normal correction, which for cloth resting on
        # the table is g*dt^2, i.e. exactly mu*m*g of friction force.  Cloth squeezed between
        # ball and table gets both; the stronger one is applied last so that it wins.
        lim_ball = mu_ball * depth_ball[i]
        if covered[i] != 0:
            lim_ball = mu_self * depth_ball[i]  # the ball acts through the layer on top
        # cloth on cloth acts against the world: the lower layer barely moves.  A covered vertex
        # presses on what is under it with the weight of the layers above it too: its normal
        # displacement grows by that weight x dt^2 (the finger's push is already in the depth)
        extra = float(wp.min(covered[i], _MAX_LOAD)) / float(LOAD_UNIT) * g * dt * dt
        # Away from the finger, what presses cloth onto the table is gravity: its own weight and
        # the layers' on it. A larger normal correction there is the constraints fighting the
        # table (a bent chord pressing a fold's lower layer down), not a load: counted as one,
        # it locked vertices in place and held edges stretched 2.7x.
        normal = depth_table[i]
        if depth_ball[i] == 0.0:
            normal = wp.min(normal, g * dt * dt)
        lim_tab = float(0.0)
        if depth_table[i] > 0.0:
            lim_tab = mu_table * (normal + extra)
        if depth_self[i] > 0.0:
            lim_tab = lim_tab + mu_self * (depth_self[i] + extra)
        if lim_ball >= lim_tab and slipped[0] == 0:  # a slipping finger loses to the table
            p = _table_friction(p, p0, lim_tab)
            p = _ball_friction(p, p0, ball_c[k], ball_v[0] * dt, lim_ball)
        else:
            p = _ball_friction(p, p0, ball_c[k], ball_v[0] * dt, lim_ball)
            p = _table_friction(p, p0, lim_tab)
        if pin_count[1] != 0 and depth_ball[i] == 0.0:
            # quasi-static: the friction the dragged cloth meets is the pull the grip must supply
            # (micro-newtons in ints: exact, order-free sums on any device)
            f = (p - x[i]) / (w[i] * dt * dt)
            wp.atomic_add(resist, 2, int(f[0] * 1.0e6))
            wp.atomic_add(resist, 3, int(f[1] * 1.0e6))
        # the sheet is (nearly) inextensible: friction may slow a vertex, never hold it farther
        # from a held or gripped vertex than along the cloth.  Without this, a vertex jammed under
        # the ball (friction from its mm-deep squeeze) let the gripped patch stretch its edges
        # up to the ball's width (2.56x rest); the grip pays for the drag through `resist`.
        q = _tether(_tether(p, x, tether_to[i], tether_len[i]), x, pin_tether_to[i], pin_tether_len[i])
        if q[0] != p[0] or q[1] != p[1] or q[2] != p[2]:
            p = wp.vec3(q[0], q[1], wp.max(q[2], table_z + r_c + texture[i]))
        x[i] = p
    vel = (p - p0) / dt
    if w[i] > 0.0:
        s = wp.length(vel)
        if s > max_speed:
            vel = vel * (max_speed / s)
    v[i] = vel


@wp.kernel
def rasterize(x: wp.array(dtype=wp.vec3), faces: wp.array(dtype=int, ndim=2), mask: wp.array(dtype=int, ndim=2),
               ox: float, oy: float, cell: float, nx: int, ny: int):
    # top-down coverage: mark every cell whose centre lies in a triangle (either winding)
    f = wp.tid()
    a = x[faces[f, 0]]
    b = x[faces[f, 1]]
    c = x[faces[f, 2]]
    area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    if wp.abs(area2) < 1.0e-14:
        return
    i0 = wp.max(int(wp.floor((wp.min(a[0], wp.min(b[0], c[0])) - ox) / cell)), 0)
    i1 = wp.min(int(wp.floor((wp.max(a[0], wp.max(b[0], c[0])) - ox) / cell)), nx - 1)
    j0 = wp.max(int(wp.floor((wp.min(a[1], wp.min(b[1], c[1])) - oy) / cell)), 0)
    j1 = wp.min(int(wp.floor((wp.max(a[1], wp.max(b[1], c[1])) - oy) / cell)), ny - 1)
    sgn = wp.sign(area2)
    for jj in range(j0, j1 + 1):
        py = oy + (float(jj) + 0.5) * cell
        for ii in range(i0, i1 + 1):
            px = ox + (float(ii) + 0.5) * cell
            e0 = ((b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0])) * sgn
            e1 = ((c[0] - b[0]) * (py - b[1]) - (c[1] - b[1]) * (px - b[0])) * sgn
            e2 = ((a[0] - c[0]) * (py - c[1]) - (a[1] - c[1]) * (px - c[0])) * sgn
            if e0 >= 0.0 and e1 >= 0.0 and e2 >= 0.0:
                mask[jj, ii] = 1
