"""Bullet's towel (backends/pybullet/cloth.py, from conf/cloth/towel.yaml) against what Coulomb
friction with the towel's coefficients predicts. Each test states the prediction first, then
measures it on a bare BulletCloth (no arm, no renderer; the finger is the pinch rule, as in the
workcell) and prints its figures (pytest -s shows them).

The towel: 0.35 m, 0.40 kg/m2, so 0.049 kg and a weight of 0.48 N; friction on the table 0.26,
cloth on cloth 0.8, on the fingertip 1.1; the finger presses with 4 N.
"""

from __future__ import annotations

import dataclasses
import math
import zlib

import numpy as np
import pytest

pytest.importorskip("pybullet")

from backends.pybullet.cloth import BulletCloth  # noqa: E402
from backends.pybullet.cloth_params import (  # noqa: E402
    BULLET_SINK_LIMIT,
    FOLD_BENDING_SCALE,
    MAX_STABLE_ELASTIC,
    STATIC_GAIN_BY_DENSITY,
    BulletClothParams,
)
from backends.pybullet.workcell import BulletOperatorSteps  # noqa: E402
from backends.sim.cloth_health import HealthLimits, cloth_fault, sink_limit  # noqa: E402
from flatten.cloth import (  # noqa: E402
    ClothSpec,
    cantilever_chord_angle,
    peirce_bending_length,
    pressed_stack_motion,
    ruck_opening_height,
)
from flatten.operators import (  # noqa: E402
    CrumpleMotion,
    CrumpleStyle,
    Palm,
    PalmGesture,
    PickLiftDrop,
    plan_wrinkles,
)

SPEC = ClothSpec()
WEIGHT = SPEC.weight_n  # 0.48 N
TABLE_PULL = SPEC.friction_table * WEIGHT  # 0.125 N: the whole towel sliding on the table
PRESS = 4.0  # N, the arm's press force (backends/sim/arm_config.py PressDragConfig)
GRIP_HEADROOM = pressed_stack_motion(SPEC, layers=1, force_n=PRESS).headroom_n  # (1.1 - 0.26) x 4 = 3.4 N
CENTRE = np.array([0.5, 0.0])


def towel(**solver) -> BulletCloth:
    return BulletCloth(BulletClothParams.from_spec(SPEC, **solver), center_xy=CENTRE)


def r_of(cloth: BulletCloth) -> float:
    return cloth.coverage_area() / cloth.flat_area()


def press_drag(cloth: BulletCloth, start_xy, direction, distance: float, speed: float = 0.05,
               settle_s: float = 0.6) -> np.ndarray:
    """The finger as the arm uses it: the ball comes down at `start_xy` until its bottom is
    1 mm above the table (the pinch rule holds the top layer under it), drags `distance`
    along `direction` at `speed`, lifts and the cloth settles. Returns the pinched nodes."""
    r, dt = cloth.ball_radius, cloth.params.dt
    d = np.array([direction[0], direction[1], 0.0], float)
    d /= np.linalg.norm(d)
    ball = np.array([start_xy[0], start_xy[1], cloth.table_z + r + 0.001])
    cloth.step(ball, np.zeros(3))
    assert cloth.pinched, "the finger pinched nothing"
    held = cloth.pinched_nodes.copy()
    velocity = d * speed
    for _ in range(round(distance / speed / dt)):
        cloth.step(ball, velocity)
        ball = ball + velocity * dt
    cloth.step(ball + [0.0, 0.0, 0.02], np.zeros(3))  # lifted: the pinch lets go
    assert not cloth.pinched
    cloth.settle(settle_s)
    return held


def stacked_nodes(cloth: BulletCloth) -> np.ndarray:
    """Nodes that lie on other cloth: more than 1.5 thicknesses above the table with a node
    that is not a grid neighbour (3 apart or more) below them within one spacing."""
    x, n, h = cloth.positions(), cloth.grid_shape[0], cloth.params.spacing
    rows, cols = np.divmod(np.arange(n * n), n)
    up = np.flatnonzero(x[:, 2] - cloth.table_z > 1.5 * cloth.params.thickness)
    if up.size == 0:
        return up
    near = np.hypot(x[up, None, 0] - x[None, :, 0], x[up, None, 1] - x[None, :, 1]) < h
    below = x[None, :, 2] < x[up, None, 2] - cloth.params.thickness
    apart = np.maximum(abs(rows[up, None] - rows[None, :]), abs(cols[up, None] - cols[None, :])) >= 3
    return up[(near & below & apart).any(axis=1)]


def flip_corner(cloth: BulletCloth) -> None:
    """The operator flips the corner at the lowest x, y 14 cm towards the middle (a gesture
    family's flip: lift 4 cm, carry along the diagonal, lay down, settle)."""
    # the operator's hands on the cloth alone (no arm: the gesture is the cloth's)
    steps = BulletOperatorSteps(cloth, None, CrumpleStyle(name="flip"), CrumpleMotion(), cloth.health,  # type: ignore[arg-type]
                                cloth.table_z)
    steps.pick_lift_drop(PickLiftDrop((0.0, 0.0), 0.04, (0.1, 0.1)))


def flipped_towel() -> BulletCloth:
    """A towel with self-collision on (Bullet's layers touch only then) and its corner flipped."""
    cloth = towel(use_self_collision=True)
    flip_corner(cloth)
    assert cloth.health() is None
    return cloth


def test_the_towel_slides_with_its_table_friction_and_breaks_away_at_bullets_static_gain():
    """Coulomb on a tilted table: a cloth slides once tan(tilt) exceeds its static friction
    and then accelerates at g (sin - mu_k cos). Bullet's sliding friction is frictionCoeff x
    the table's lateralFriction, set to the towel's 0.26; its contact breaks away only at
    about 2.8 x that (STATIC_GAIN_BY_DENSITY): held at tan 0.5, sliding at tan 0.9 with a
    measured mu_k of 0.26."""
    cloth = towel()
    gain = dict(STATIC_GAIN_BY_DENSITY)[SPEC.areal_density_kg_m2]
    slid = {}
    for tan in (0.5, 0.9):
        cloth.reset_flat()
        x0 = cloth.positions()[:, 0].mean()
        a = math.atan(tan)
        cloth.client.setGravity(9.81 * math.sin(a), 0.0, -9.81 * math.cos(a))
        xs = []
        for _ in range(round(0.3 / cloth.params.dt)):  # 0.3 s: the towel stays on the table
            cloth.step(force=True)
            xs.append(cloth.positions()[:, 0].mean())
        t = np.arange(1, len(xs) + 1) * cloth.params.dt
        half = len(xs) // 2
        acc = 2.0 * np.polyfit(t[half:], xs[half:], 2)[0]
        slid[tan] = (xs[-1] - x0, (math.sin(a) - acc / 9.81) / math.cos(a))
    print(f"\ntilted table: at tan 0.5 the towel moved {slid[0.5][0] * 1000:.1f} mm in 0.3 s; at tan 0.9 "
          f"{slid[0.9][0] * 1000:.0f} mm, sliding with mu {slid[0.9][1]:.3f} (towel {SPEC.friction_table}, "
          f"Bullet's break-away ~{gain * SPEC.friction_table:.2f})")
    assert abs(slid[0.5][0]) < 0.003  # below the break-away: held
    assert slid[0.9][0] > 0.05
    assert slid[0.9][1] == pytest.approx(SPEC.friction_table, abs=0.03)
    cloth.close()


def test_a_flat_towel_dragged_outward_moves_whole_and_stays_flat():
    """Coulomb: sliding the whole towel takes 0.26 x 0.48 N = 0.125 N (Bullet breaks it away
    at ~0.34 N); the fingertip grips with (1.1 - 0.26) x 4 N = 3.4 N to spare, so the finger
    holds and a flat towel pinched near its edge and dragged 8 cm outward moves whole with it
    (mean node displacement near 8 cm) and stays flat (coverage / flat area >= 0.98)."""
    assert GRIP_HEADROOM > 0.34  # the grip holds (Bullet's pinch never slips: its anchors hold)
    cloth = towel()
    x0 = cloth.positions()
    drag = 0.08
    held = press_drag(cloth, CENTRE + [0.12, 0.0], (1.0, 0.0), drag)
    moved = cloth.positions() - x0
    mean, patch = float(moved[:, 0].mean()), float(moved[held, 0].mean())
    spread = float(moved[:, 0].min()), float(moved[:, 0].max())
    r = r_of(cloth)
    print(f"\nflat towel, {drag * 100:.0f} cm outward: pinched patch {patch * 1000:.1f} mm, mean node {mean * 1000:.1f} mm "
          f"(nodes {spread[0] * 1000:.1f} to {spread[1] * 1000:.1f} mm), R {r:.3f}; Coulomb: pull {TABLE_PULL:.3f} N, "
          f"grip headroom {GRIP_HEADROOM:.2f} N")
    assert mean == pytest.approx(drag, rel=0.1)
    assert spread[0] > 0.8 * drag  # the far edge came along: the towel moved whole
    assert r >= 0.98
    assert cloth.health() is None
    cloth.close()


def push_ruck(cloth: BulletCloth, push_m: float = 0.05) -> float:
    """A palm pushes the patch 3 cm inside the -x edge `push_m` towards the middle while the
    other palm holds the cloth near the +x edge (a person rucking a towel), both lift; returns
    the ruck's x (the column with the highest node)."""
    cloth.slide_palms(PalmGesture("push", (Palm((0.08, 0.5), (push_m, 0.0)), Palm((0.85, 0.5)))),
                      CrumpleMotion(), settle_s=0.6)
    n = cloth.grid_shape[0]
    x = cloth.positions()
    col = int(np.argmax(x[:, 2].reshape(n, n).max(axis=0)))
    return float(x[:, 0].reshape(n, n)[:, col].mean())


def crest_height(x: np.ndarray, table_z: float, thickness: float) -> float:
    """The ruck's height: the highest node above where a node lying flat sits."""
    return float(x[:, 2].max() - table_z - thickness / 2)


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="Bullet's cloth has no bending hysteresis (and its bending springs are FOLD_BENDING_SCALE "
                   "1/64 of the towel's): nothing holds the crest, so the ruck opens whole before the cloth beyond "
                   "slides, where the towel's HB keeps it")
def test_a_drag_away_from_a_ruck_slides_the_towel_once_the_crest_holds_more_than_the_table():
    """Coulomb, with the towel's numbers, as for SAPIEN's towel (tests/backends/test_cloth_physics.py,
    the test of this name). The finger grips with (1.1 - 0.26) x 4 N = 3.4 N to spare: it
    carries the cloth under it whatever the cloth pulls back. The cloth beyond the ruck, L_b of
    the towel's length, slides once the pull across the ruck reaches its friction, 0.26 q L_b per
    unit width (q = 3.92 N/m^2; the whole towel's 0.125 N at most). The pull T opens the ruck by
    bending its crest, height h, with the moment T h; the bending hysteresis holds a bend up to
    HB = 40 1/m x B = 4.2e-3 N m/m (2HB/B = 80 1/m). So the ruck opens while its crest stands
    higher than h* = HB / (0.26 q L_b) (~17 mm); below h* the pull reaches the cloth beyond
    first and the towel slides with the finger, the ruck kept. Predicted: the ruck keeps at
    least half of min(h0, h*) after a 5 cm drag, and the cloth beyond moves by the drag less
    what the ruck gave back (within 20 %)."""
    cloth = towel()
    thickness = cloth.params.thickness
    ruck_x = push_ruck(cloth)
    x1 = cloth.positions()
    h0 = crest_height(x1, cloth.table_z, thickness)
    n = cloth.grid_shape[0]

    def slack_of(x: np.ndarray) -> float:  # what the ruck holds along the push (the middle row)
        row = x.reshape(n, n, 3)[n // 2, :, 0]
        return cloth.params.size_m - float(row.max() - row.min())

    slack = slack_of(x1)
    beyond = x1[:, 0] > ruck_x + 0.03
    length_beyond = float(x1[beyond, 0].max() - x1[beyond, 0].min())
    h_star = ruck_opening_height(SPEC, length_beyond)
    drag = 0.05
    press_drag(cloth, (0.5 * (x1[:, 0].min() + ruck_x), CENTRE[1]), (-1.0, 0.0), drag)
    x2 = cloth.positions()
    h1 = crest_height(x2, cloth.table_z, thickness)
    slack_after = slack_of(x2)
    moved = float(np.linalg.norm((x2 - x1)[beyond, :2], axis=1).mean())
    opened = slack - slack_after
    print(f"\n5 cm push: ruck at x {ruck_x:.3f} m, crest {h0 * 1000:.1f} mm, slack {slack * 1000:.1f} mm; "
          f"h* {h_star * 1000:.1f} mm (L_b {length_beyond * 100:.1f} cm); a {drag * 100:.0f} cm drag: crest "
          f"{h1 * 1000:.1f} mm, slack {slack_after * 1000:.1f} mm, the cloth beyond moved {moved * 1000:.1f} mm "
          f"(the drag less what the ruck gave back: {(drag - opened) * 1000:.1f} mm)")
    # what Bullet meets fails the test outright (pytest.fail is no AssertionError: the xfail does not hide it)
    if not (h0 > thickness and slack > 0.002):
        pytest.fail("the push left no ruck")
    if cloth.health() is not None:
        pytest.fail(cloth.health())
    if moved != pytest.approx(drag - opened, rel=0.2):
        pytest.fail("the finger did not carry the cloth it pinched")
    assert h1 >= 0.5 * min(h0, h_star)  # Bullet's limit: the crest, held by no hysteresis, opens whole
    cloth.close()


def test_a_press_on_a_flipped_corner_moves_both_layers():
    """Coulomb on the pressed stack: the flap grips the layer under it with 0.8 x 4 N, the
    table holds that layer with 0.26 x 4 N, so the table gives way: both layers move with the
    finger and a press dragged outward on the flap cannot unfold it; coverage rises by less than
    a quarter of what the flip took. (Bullet: the layers touch only with self-collision, which
    is on here; the workcell runs without it, see backends/pybullet/cloth.py.)"""
    assert pressed_stack_motion(SPEC, layers=2, force_n=PRESS).moving_layers == 2
    cloth = flipped_towel()
    full, folded = cloth.flat_area(), cloth.coverage_area()
    x0 = cloth.positions()
    tip = x0[0]  # the corner lies on the cloth
    start = tip[:2] - 0.01 / np.sqrt(2)
    below = (np.hypot(x0[:, 0] - start[0], x0[:, 1] - start[1]) < cloth.ball_radius) & (x0[:, 2] < tip[2] - 0.002)
    assert below.sum() >= 2
    press_drag(cloth, start, (-1.0, -1.0), 0.08)
    moved_below = float(np.linalg.norm((cloth.positions() - x0)[below, :2], axis=1).mean())
    after = cloth.coverage_area()
    print(f"\nflipped corner: R {folded / full:.3f} folded, {after / full:.3f} after an 8 cm drag on the flap; "
          f"the layer under the finger ({below.sum()} nodes) moved {moved_below * 1000:.0f} mm of 80")
    assert after < folded + 0.25 * (full - folded)
    assert moved_below > 0.06
    assert cloth.health() is None
    cloth.close()


def test_an_outward_drag_near_an_edge_lays_no_cloth_over_cloth():
    """Coulomb: a drag away from the towel puts the cloth behind the finger in tension (it
    follows, sliding on the table at 0.125 N); nothing pushes cloth onto cloth, so no new layer
    forms: the count of nodes lying on other cloth stays where it was (0 on a flat towel)."""
    cloth = towel()
    before = stacked_nodes(cloth).size
    x = cloth.positions()
    press_drag(cloth, (x[:, 0].max() - 0.03, CENTRE[1]), (1.0, 0.0), 0.08)
    after = stacked_nodes(cloth)
    print(f"\nflat towel, 8 cm outward drag 3 cm inside the edge: nodes on other cloth {before} -> {after.size}, "
          f"R {r_of(cloth):.3f}")
    assert after.size <= before
    assert cloth.health() is None
    cloth.close()


def overlaps(cloth: BulletCloth) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i, j) of nodes at most half a spacing apart seen from above that are not grid
    neighbours (3 apart or more), i nearer the corner at the lowest x, y along the sheet (on a
    flipped corner: i on the flap, j on the layer it was laid over)."""
    x, n, h = cloth.positions(), cloth.grid_shape[0], cloth.params.spacing
    rows, cols = np.divmod(np.arange(n * n), n)
    d = np.hypot(x[:, None, 0] - x[None, :, 0], x[:, None, 1] - x[None, :, 1])
    apart = np.maximum(abs(rows[:, None] - rows[None, :]), abs(cols[:, None] - cols[None, :])) >= 3
    nearer = (rows + cols)[:, None] < (rows + cols)[None, :]
    i, j = np.nonzero((d < 0.5 * h) & apart & nearer)
    return i, j


def test_layers_never_pass_through_each_other():
    """Self-collision: a flipped corner pressed and dragged 4 cm along the diagonal keeps its
    two layers in order: wherever the flap lies over the layer it was laid on, it stays at least
    half a thickness above it (Bullet keeps layers 1-2 collision margins apart)."""
    cloth = flipped_towel()
    x0 = cloth.positions()
    before = overlaps(cloth)
    press_drag(cloth, x0[0, :2] + 0.02, (1.0, 1.0), 0.04)
    x = cloth.positions()
    i, j = overlaps(cloth)
    dz = x[i, 2] - x[j, 2]
    print(f"\nflap over the layer under it: {before[0].size} node pairs folded, {i.size} after a 4 cm press and drag, "
          f"the flap {dz.min() * 1000:.2f} mm above it at the closest (thickness {cloth.params.thickness * 1000:.1f} mm)")
    assert before[0].size >= 5 and i.size >= 5
    assert dz.min() > 0.5 * cloth.params.thickness
    assert cloth.health() is None
    cloth.close()


def test_bullets_sink_limit_is_bullets_own_and_the_depth_it_reaches_is_reported():
    """The towel's sink limit is one thickness (backends/sim/cloth_health.py sink_limit: 3 mm).
    Bullet's drags put nodes deeper (5.0 mm on heavy wrinkles: the strict xfail below), so its
    health check fails a trial only past BULLET_SINK_LIMIT, Bullet's, and the cloth reports the
    depth a node reached since the last capture. A node set 8 mm under the table top is 5 mm
    under it after one step: healthy by Bullet's limit, sinking by the towel's, and reported
    once (then none, until a step sinks one again)."""
    assert BULLET_SINK_LIMIT > sink_limit(SPEC.thickness_m)
    cloth = towel()
    assert cloth.params.sink_tolerance == BULLET_SINK_LIMIT
    assert cloth.take_deepest_sink_mm() == 0.0  # laid flat: nothing went through
    x = cloth.positions()
    x[len(x) // 2 + 3, 2] = cloth.table_z - 0.008
    cloth.set_positions(x)
    cloth.step(force=True)
    y = cloth.positions()
    depth = cloth.table_z - y[:, 2].min()
    towel_limits = HealthLimits(cloth.params.blowup_distance, sink_limit(SPEC.thickness_m), cloth.params.max_stretch_ratio)
    print(f"\na node 8 mm under the table top is {depth * 1000:.1f} mm under it after a step; Bullet's limit "
          f"{BULLET_SINK_LIMIT * 1000:.0f} mm, the towel's {sink_limit(SPEC.thickness_m) * 1000:.0f} mm")
    assert sink_limit(SPEC.thickness_m) < depth < BULLET_SINK_LIMIT
    assert cloth.health() is None
    assert cloth_fault(y, cloth.center_xy, cloth.table_z, (cloth._edge_i, cloth._edge_j), cloth._rest_len,
                       towel_limits, (cloth.table_x, cloth.table_y)).startswith("cloth sank through the table")
    assert cloth.take_deepest_sink_mm() == pytest.approx(depth * 1000)
    assert cloth.take_deepest_sink_mm() == 0.0
    cloth.close()


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="Bullet's limit: it lets a wrinkled towel's nodes through the table while it slides "
                   "(5.0 mm deep during the drag on the cell's table, 1.7 thicknesses; 12.9 mm on the old smaller one, "
                   "back on the table after it; its conjugate-gradient step holds "
                   "only static contacts): see backends/pybullet/cloth_params.py from_spec, BULLET_SINK_LIMIT. At "
                   "dt = 1/480 s this drag stays on the table, but a whole heavy trial at 1/480 s still sank "
                   "(experiments/paper-study)")
def test_a_drag_on_a_heavily_wrinkled_towel_stays_healthy():
    """The operator's heaviest gestures (operator=heavy, trial 0's seed: a squeeze and pushes
    of 7-12 cm) leave rucks and folds; a press near the middle dragged 8 cm outward pulls them
    (at most the whole towel's 0.125 N, within the grip's 3.4 N): the cloth stays whole, no node
    goes through the table deeper than the towel's thickness (the sink limit of a towel,
    backends/sim/cloth_health.py), no edge stretches past 2x."""
    cloth = towel()
    # the heavy style that found this limit (pushes, squeezes, drags, twists and flips; today's
    # heavy tucks instead of flipping, and its trial 0 stays on the table)
    style = CrumpleStyle("heavy", gestures=(3, 4), slide_m=(0.07, 0.12), twist_deg=(30.0, 50.0), flip_chance=0.5,
                         flap_m=(0.06, 0.11), settle_s=0.6, kinds=("push", "squeeze", "drag", "twist"))
    # the wrinkling stream of trial 0 (flatten/config.py seeds, flatten/procedure.py spawns)
    trial_rng = np.random.default_rng(zlib.crc32(f"{style.name}:0".encode()))
    rng = np.random.default_rng(np.random.SeedSequence(int(trial_rng.integers(2**63))).spawn(2)[0])
    steps = BulletOperatorSteps(cloth, None, style, CrumpleMotion(), cloth.health, cloth.table_z)
    for move in plan_wrinkles(style, rng):
        if isinstance(move, PalmGesture):
            cloth.slide_palms(move, CrumpleMotion(), style.settle_s)
        else:
            steps.pick_lift_drop(move)
        assert cloth.health() is None
    r_wrinkled = r_of(cloth)
    x = cloth.positions()
    centroid = x[:, :2].mean(axis=0)
    worst = {"stretch": 0.0, "sink": 0.0}
    step = cloth._step_world

    def watched() -> None:
        step()
        y = cloth.positions()
        worst["stretch"] = max(worst["stretch"], float((np.linalg.norm(y[cloth._edge_i] - y[cloth._edge_j], axis=1)
                                                        / cloth._rest_len).max()))
        worst["sink"] = max(worst["sink"], float(cloth.table_z - y[:, 2].min()))

    cloth._step_world = watched
    cloth.take_deepest_sink_mm()  # the drag's depth, from none
    top = int(np.argmax(np.where(np.hypot(*(x[:, :2] - centroid).T) < 0.03, x[:, 2], -np.inf)))
    press_drag(cloth, x[top, :2], (1.0, 0.0), 0.08)
    print(f"\nheavy wrinkles: R {r_wrinkled:.3f}; an 8 cm drag from near the middle: R {r_of(cloth):.3f}, worst stretch "
          f"{worst['stretch']:.2f}x, deepest node {worst['sink'] * 1000:.1f} mm below the table, health {cloth.health()}")
    # what Bullet meets fails the test outright (pytest.fail is no AssertionError: the xfail does not hide it)
    if cloth.take_deepest_sink_mm() != pytest.approx(worst["sink"] * 1000):
        pytest.fail("the cloth's reported depth is not its deepest node's")
    if not r_wrinkled < 0.95:
        pytest.fail("the heavy gestures left the towel nearly flat")
    if cloth.health() is not None:
        pytest.fail(cloth.health())
    if not worst["stretch"] < 2.0:
        pytest.fail(f"an edge stretched {worst['stretch']:.2f}x")
    assert worst["sink"] < sink_limit(SPEC.thickness_m)  # Bullet's limit: its sliding contacts let nodes through
    cloth.close()


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="Bullet's cloth blows up where it hangs over its table box's edge (nodes "
                   "1e5 m away within 1 s); in the PyBullet study all 7 sim_unstable trials had the towel at the table's edge")
def test_a_towel_laid_over_the_table_edge_hangs_down_and_stays_healthy():
    """Bullet's table is a box with edges. A towel laid with 5 cm past the edge nearest the robot
    has 5 / 35 = 14 % of its weight hanging, pulling with 0.14 W; the table holds the rest with
    0.26 x 0.86 W = 0.22 W, so by Coulomb it stays: the flap hangs down over the edge, the part on
    the table stays where it lies, and nothing is sunk through the table (the health check
    counts a node as sunk only where there is table under it)."""
    edge = 0.15  # the edge of a table beside the robot (the cell's is larger: backends/sim_scene.py)
    cloth = BulletCloth(BulletClothParams.from_spec(SPEC), center_xy=(edge + SPEC.size_m / 2 - 0.05, 0.0),
                        table_x=(edge, 0.95), table_y=(-0.5, 0.5))
    before = cloth.positions()
    cloth.settle(1.0)
    x = cloth.positions()
    past = x[:, 0] < edge
    on = ~past & (before[:, 0] > edge + 0.05)
    drop = cloth.table_z - x[past, 2].min() if past.any() else 0.0
    slid = float(np.abs(x[on, :2] - before[on, :2]).max())
    print(f"\nover the edge: {past.sum()} nodes past it, the lowest {drop * 1000:.1f} mm below the top; "
          f"the rest moved {slid * 1000:.1f} mm; health {cloth.health()}")
    assert cloth.health() is None
    assert past.sum() >= 25 and drop > 0.02  # it hangs (deeper than Bullet's sink limit, BULLET_SINK_LIMIT)
    assert slid < 0.01
    cloth.close()


def hang_bullet_flap(params: BulletClothParams, flap_m: float, max_s: float = 10.0) -> tuple[float, float, float]:
    """Peirce's cantilever as backends/warp_cloth/cantilever.py hang_flap runs it on the Warp
    cloth: the cloth lifted 0.3 m clear of the table (Bullet's cloth blows up where it hangs
    over the table's edge), all of it but the last `flap_m` along x (to the nearest node column)
    held still by anchors to the operator's hand, which is put back every step; the flap hangs
    until at rest (no node moved 1 mm/s over the last 0.1 s), `max_s` at most. Returns (free
    length from the clamp, chord angle in degrees, settling time), read off the middle third
    of the flap's tip (not the free corners)."""
    cloth = BulletCloth(params, center_xy=CENTRE)
    try:
        x = cloth.positions() + [0.0, 0.0, 0.3]
        cloth.set_positions(x)
        h = params.spacing
        tip_x = x[:, 0].max()
        held = np.flatnonzero(x[:, 0] < tip_x - round(flap_m / h) * h - 1e-6)
        hand = x[held].mean(axis=0)
        tip = (np.abs(x[:, 0] - tip_x) < 1e-6) & (np.abs(x[:, 1] - x[:, 1].mean()) < params.size_m / 6)
        window = round(0.1 / params.dt)
        before, steps, settled = cloth.positions(), 0, None
        while steps * params.dt < max_s:
            cloth.grab(held, hand)
            cloth.step(force=True)
            steps += 1
            if steps % window == 0:
                y = cloth.positions()
                if np.abs(y - before).max() < 0.001 * window * params.dt:
                    settled = steps * params.dt
                    break
                before = y
        if cloth.health() is not None:
            pytest.fail(f"the hanging flap broke Bullet's cloth: {cloth.health()}")
        if settled is None:
            pytest.fail(f"the flap did not come to rest within {max_s} s")
        y = cloth.positions()
        clamp = y[held][np.abs(x[held, 0] - x[held, 0].max()) < 1e-6]  # the held column next to the flap
        free = tip_x - x[held, 0].max()
        drop = clamp[:, 2].mean() - y[tip, 2].mean()
        return free, math.degrees(math.atan2(drop, y[tip, 0].mean() - clamp[:, 0].mean())), settled
    finally:
        cloth.close()


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="Bullet's limit: its bending springs are distance springs between nodes two apart (no "
                   "stiffness at small angles), at FOLD_BENDING_SCALE 1/64 of the towel's: a 5.8 cm flap droops "
                   "70.7 deg, measured c = 1.92 cm at FOLD_BENDING_SCALE 1/64 (64.0 deg, 2.17 cm at full bending: the "
                   "springs hold little at a flap's small angles at any scale) "
                   "against the towel's 3 cm (heavy elastica: 39.4 deg)")
def test_peirces_cantilever_reads_the_towels_bending_length_on_bullets_towel():
    """Peirce's cantilever (ASTM D1388), the measurement the towel's bending length comes from:
    by the heavy elastica a 6 cm flap of the towel (c = 3 cm) clamped horizontally droops its
    chord 41.5 deg (cantilever_chord_angle); on Bullet's grid (the towel's 1.46 cm node spacing)
    the flap is 4 cells, 5.8 cm, which droops 39.4 deg. Peirce's formula
    (peirce_bending_length) reads c back off the free length and the chord angle: within 10 %
    of 3 cm. Run on half the towel (13 x 13 nodes, the towel's spacing, areal density and
    springs, from_spec) clamped in the air over 8 node columns (hang_bullet_flap); also, for
    the figures only, at the towel's full bending (FOLD_BENDING_SCALE = 1), to show what the
    scale costs."""
    patch = BulletClothParams.from_spec(dataclasses.replace(SPEC, size_m=SPEC.size_m / 2), resolution=13)
    assert patch.spacing == pytest.approx(BulletClothParams.from_spec(SPEC).spacing)
    assert patch.spring_bending_stiffness == pytest.approx(BulletClothParams.from_spec(SPEC).spring_bending_stiffness)
    full = dataclasses.replace(patch, spring_bending_stiffness=patch.spring_bending_stiffness / FOLD_BENDING_SCALE)
    flap = 0.06
    print(f"\nPeirce's cantilever, a {flap * 100:.0f} cm flap of the towel (c {SPEC.bending_length_m * 100:.0f} cm): "
          f"the heavy elastica droops {cantilever_chord_angle(flap, SPEC.bending_length_m):.1f} deg")
    read = {}
    for name, params in (("full bending", full), (f"FOLD_BENDING_SCALE 1/{1 / FOLD_BENDING_SCALE:.0f}", patch)):
        free, angle, settled = hang_bullet_flap(params, flap)
        read[name] = c = peirce_bending_length(free, angle)
        print(f"  {name}: bending springs {params.spring_bending_stiffness:.4f} N/m; free length {free * 100:.2f} cm "
              f"droops {angle:.1f} deg (elastica {cantilever_chord_angle(free, SPEC.bending_length_m):.1f} deg), at rest "
              f"after {settled:.1f} s: c = {c * 100:.2f} cm")
    assert read[f"FOLD_BENDING_SCALE 1/{1 / FOLD_BENDING_SCALE:.0f}"] == pytest.approx(SPEC.bending_length_m, rel=0.1)


def test_bullets_stretch_limit_is_its_own():
    """The towel's stretch, 4900 N/m, would lengthen it by 0.125 N / (4900 N/m x 0.35 m) = 7e-5
    under the table's whole pull: inextensible for the task. Bullet's explicit springs carry only
    MAX_STABLE_ELASTIC (40 N/m) at 1/240 s, Bullet's limit and not the towel's: there the flat 8 cm
    drag stretches no edge by more than 1 % and stays healthy; at twice it the same drag blows
    the cloth up (so the clamp is as high as Bullet allows)."""
    base = BulletClothParams.from_spec(SPEC)
    assert base.spring_elastic_stiffness == MAX_STABLE_ELASTIC < SPEC.stretch_stiffness_n_per_m
    found = {}
    for k in (MAX_STABLE_ELASTIC, 2 * MAX_STABLE_ELASTIC):
        cloth = BulletCloth(dataclasses.replace(base, spring_elastic_stiffness=k), center_xy=CENTRE)
        press_drag(cloth, CENTRE + [0.12, 0.0], (1.0, 0.0), 0.08)
        y = cloth.positions()
        strain = float((np.linalg.norm(y[cloth._edge_i] - y[cloth._edge_j], axis=1) / cloth._rest_len).max() - 1.0)
        found[k] = (cloth.health(), strain)
        cloth.close()
    print(f"\nflat 8 cm drag on Bullet's towel: stretch springs {MAX_STABLE_ELASTIC:.0f} N/m: largest strain "
          f"{found[MAX_STABLE_ELASTIC][1] * 100:.2f} %, {found[MAX_STABLE_ELASTIC][0] or 'healthy'}; "
          f"{2 * MAX_STABLE_ELASTIC:.0f} N/m: {found[2 * MAX_STABLE_ELASTIC][0]}")
    assert found[MAX_STABLE_ELASTIC][0] is None and found[MAX_STABLE_ELASTIC][1] < 0.01
    assert found[2 * MAX_STABLE_ELASTIC][0] is not None and "blew up" in found[2 * MAX_STABLE_ELASTIC][0]
