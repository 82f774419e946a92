"""Physical checks of the Warp cloth of the SAPIEN workcell (CPU, no renderer needed)."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

wp = pytest.importorskip("warp")

from backends.sapien.cloth import ClothParams, Finger, WarpCloth, bench_cloth  # noqa: E402

DT = 1.0 / 60.0  # the workcell's control step
R = 0.012  # fingertip ball radius
D = 0.08  # drag distance


def press_drag(cloth: WarpCloth, start_xy, direction, distance, *, radius=R, speed=0.05, press_gap=0.0005,
               hover=0.03, settle=1.0, on_step=None):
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
            cloth.step(DT, Finger(c.copy(), radius, vel))
            c = c + vel * DT
            if on_step is not None:
                on_step(cloth, c)

    go(np.array([c[0], c[1], low]), speed)
    for _ in range(6):  # rest pressed, as the arm does before dragging
        cloth.step(DT, Finger(c.copy(), radius, np.zeros(3)))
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
    with pytest.raises(ValueError, match=r"ClothParams.table_friction must be finite"):
        ClothParams(table_friction=float("nan"))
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


# --------------------------------------------------------------------------- finger


@pytest.mark.parametrize("start, direction", [((0.0, 0.1), (0.0, -1.0)), ((0.05, 0.1), (0.0, -1.0)),
                                              ((0.1, 0.0), (-1.0, 0.0))])
def test_drag_moves_the_cloth_under_the_finger_not_the_whole_cloth(cloth, start, direction):
    # press near the middle of an edge, drag toward the centre: the gripped patch follows
    # the finger, the cloth ahead buckles into a wrinkle, the far part stays (the pull, ~0.4 N,
    # stays within the grip's 0.6 N; outward, see the next test).
    x0 = cloth.positions()
    start = np.array(start)
    under = np.hypot(x0[:, 0] - start[0], x0[:, 1] - start[1]) < R
    assert under.sum() >= 2
    press_drag(cloth, start, direction, D)
    x = cloth.positions()
    moved = np.linalg.norm((x - x0)[under, :2].mean(axis=0))
    centroid = np.linalg.norm((x - x0)[:, :2].mean(axis=0))
    print(f"\ndrag {D} m: patch under the finger moved {moved / D:.2f} d, centroid {centroid / D:.2f} d")
    assert moved >= 0.8 * D
    assert centroid <= 0.4 * D
    assert cloth.coverage_area() < 0.95 * cloth.flat_area()  # a wrinkle formed ahead
    assert cloth.health() is None


@pytest.mark.parametrize("start, direction", [((0.0, 0.115), (0.0, 1.0)), ((0.115, 0.03), (1.0, 0.0))])
def test_outward_drag_on_a_flat_cloth_slips_instead_of_sliding_it(start, direction):
    # Pressed 6 cm inside an edge and dragged 8 cm outward.  The cloth stretches <= 3 %, so
    # any vertex behind the finger must stay within 1.03x its rest distance of it: moving the
    # patch under the finger by 0.8 d moves the centroid by >= 0.45 d, whatever holds the rest
    # (0.33 d would need 10 % give).  So "patch >= 0.8 d, centroid <= 0.4 d" is out of reach;
    # what decides is the grip: dragging the whole cloth takes mu_table*m*g = 0.88 N, more than
    # the finger's headroom (1.05 - 0.9) x 4 N = 0.6 N, so the finger slips and the cloth stays.
    params = ClothParams()
    cloth = WarpCloth(params)
    cloth.reset_flat()
    x0 = cloth.positions()
    press_drag(cloth, start, direction, D)
    d = np.array(direction, float)
    centroid = float((cloth.positions() - x0)[:, :2].mean(axis=0) @ d)
    print(f"\nflat outward drag {D} m: centroid {centroid / D:.2f} d")
    assert abs(centroid) <= 0.1 * D
    assert cloth.coverage_area() >= 0.98 * cloth.flat_area()
    assert cloth.health() is None
    # with a grip strong enough for the whole cloth's friction, the same drag slides it whole
    strong = WarpCloth(dataclasses.replace(params, finger_force=20.0))
    strong.reset_flat()
    press_drag(strong, start, direction, D)
    assert float((strong.positions() - x0)[:, :2].mean(axis=0) @ d) >= 0.7 * D


def test_grip_slips_once_the_dragged_cloth_pulls_harder_than_the_finger_holds():
    cloth = WarpCloth(ClothParams())
    cloth.reset_flat()
    log = []
    press_drag(cloth, (0.0, 0.115), (0.0, 1.0), D, on_step=lambda c, centre: log.append(c.grip()))
    pulls = [f for f, _ in log]
    assert any(s for _, s in log)  # it slipped ...
    assert max(pulls) <= (1.05 - 0.9) * 4.0 + 0.1  # ... once the pull reached the headroom
    assert cloth.pinched().sum() == 0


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
    for _ in range(30):  # pressed hard enough to drag the whole flat cloth (see the grip tests)
        cloth.step(DT, Finger(c, R, [0.05, 0.0, 0.0], force=20.0))
        c = c + [0.05 * DT, 0, 0]
    moved = cloth.positions()[held] - x0[held]
    assert np.allclose(moved[:, 0], 0.05 * 30 * DT, atol=1e-4)  # stuck to the ball
    cloth.step(DT, Finger(c + [0, 0, 0.02], R, [0.0, 0.0, 0.1]))
    assert cloth.pinched().sum() == 0  # lifted: released


def test_unfold_a_folded_corner_raises_coverage(cloth):
    fold_corner(cloth)
    folded = cloth.coverage_area()
    assert folded < 0.95 * cloth.flat_area()  # the fold is real
    tip = cloth.positions()[0]  # the corner now lies on top of the cloth
    # press on the folded-over part just inside the tip, drag it back out along the diagonal
    press_drag(cloth, tip[:2] - 0.01 / np.sqrt(2), (-1.0, -1.0), 0.1)
    after = cloth.coverage_area()
    print(f"\ncoverage flat {cloth.flat_area():.4f}, folded {folded:.4f}, after one drag {after:.4f} m^2")
    assert after > folded + 0.25 * (cloth.flat_area() - folded)
    assert cloth.health() is None


def test_the_finger_holds_the_layer_under_the_fold_while_it_drags_the_top_one(cloth):
    fold_corner(cloth)
    x0 = cloth.positions()
    start = x0[0, :2] - 0.01 / np.sqrt(2)
    below = (np.hypot(x0[:, 0] - start[0], x0[:, 1] - start[1]) < R) & (x0[:, 2] < 0.003)
    assert below.sum() >= 2
    # the flap rests on the lower layer, which carries its weight to the table
    assert cloth.layer_load()[below].mean() >= 0.5
    held = []
    press_drag(cloth, start, (-1.0, -1.0), 0.1, on_step=lambda c, _: held.append(int(c.anchored().sum())))
    assert max(held) >= 2  # squeezed onto the table under the finger ...
    moved = np.linalg.norm((cloth.positions() - x0)[below, :2], axis=1)
    assert moved.max() <= 0.01  # ... it stays while the flap slides off it
    assert cloth.health() is None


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
    assert cloth.positions()[:, 2].max() < 0.05  # it fell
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
    x = cloth.positions()
    x[3, 2] = -0.05
    cloth.set_positions(x)
    assert "below" in cloth.health()
    cloth.reset_flat()
    x = cloth.positions()
    x[3] += [0.0, 0.0, 0.1]  # a single vertex 0.1 m up: its edges are ~11x rest length
    cloth.set_positions(x)
    assert "stretched" in cloth.health()


def test_absurd_params_are_caught():
    # a stiff fall at the speed limit into a soft, damping-free cloth: whatever it does,
    # health() has to say so or the state has to stay sane
    p = ClothParams(stretch_compliance=10.0, shear_compliance=10.0, bend_compliance=10.0, damping=0.0,
                    max_speed=100.0)
    c = WarpCloth(p)
    c.reset_flat()
    c.set_positions(c.positions(), velocities=np.tile([0.0, 0.0, -50.0], (c.n_vertices, 1)))
    for _ in range(30):
        c.step(DT)
    x = c.positions()
    assert c.health() is not None or (np.isfinite(x).all() and x[:, 2].min() > -0.01)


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


def test_bench_prints_speed():
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    r = bench_cloth(seconds=1.0)
    print(f"\ncloth 40x40 on {r['device']}: {r['wall_per_sim_second']:.3f} s wall per simulated second "
          f"({r['sim_seconds_per_wall_second']:.1f} simulated s per wall s)")
    assert r["health"] is None
    assert r["wall_per_sim_second"] > 0
