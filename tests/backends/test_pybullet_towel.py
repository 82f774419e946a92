"""Bullet's towel (backends/pybullet/cloth.py, from conf/cloth/towel.yaml) against what Coulomb
friction with the towel's coefficients predicts. Each test states the prediction first, then
measures it on a bare BulletCloth (no arm, no renderer; the finger is the pinch rule, as in the
workcell) and prints its figures (pytest -s shows them).

The towel: 0.35 m, 0.40 kg/m2, so 0.049 kg and a weight of 0.48 N; friction on the table 0.26,
cloth on cloth 0.8, on the fingertip 1.1; the finger presses with 4 N.
"""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest
import yaml
from conftest import REPO

pytest.importorskip("pybullet")

from backends.pybullet.cloth import BulletCloth  # noqa: E402
from backends.pybullet.cloth_params import STATIC_GAIN_BY_DENSITY, BulletClothParams  # noqa: E402
from backends.pybullet.workcell import BulletOperatorSteps  # noqa: E402
from flatten.cloth import ClothSpec, pressed_stack_motion  # noqa: E402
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


def test_a_drag_away_from_a_ruck_opens_it_and_the_cloth_beyond_stays():
    """Coulomb: the cloth between the ruck and the pushed edge is light (~6 cm of towel,
    ~0.08 N to slide); the finger carries it (grip headroom 3.4 N). Pulling it away from the
    ruck lifts the ruck's cloth off the cloth beyond, which the table holds (0.26 of the weight
    of most of the towel, ~0.1 N, 0.3 N before it breaks away in Bullet) against the ruck's
    small pull: the ruck opens, R gets back most of what the push took, and the cloth lying on
    the table beyond the ruck stays put (its nodes move < 1 cm). The drag is 3/4 of the slack
    the ruck holds (measured along the middle row; in Bullet the last of it lies in the ruck's
    feet and a ripple by the holding palm): a longer one goes on to slide the whole towel, as
    Coulomb says."""
    cloth = towel()
    ruck_x = push_ruck(cloth)
    r_push = r_of(cloth)
    x1 = cloth.positions()
    # lying on the table past the ruck (the ruck is skewed: a node 3 cm past its highest column
    # can still be in it, 17 mm up, and it moves as the ruck opens)
    beyond = (x1[:, 0] > ruck_x + 0.03) & (x1[:, 2] - cloth.table_z < 1.5 * cloth.params.thickness)
    n = cloth.grid_shape[0]
    row = x1.reshape(n, n, 3)[n // 2, :, 0]
    slack = cloth.params.size_m - float(row.max() - row.min())  # what the ruck holds along the push
    drag = 0.75 * slack
    press_drag(cloth, (0.5 * (x1[:, 0].min() + ruck_x), CENTRE[1]), (-1.0, 0.0), drag)
    r_drag = r_of(cloth)
    moved = np.linalg.norm((cloth.positions() - x1)[beyond, :2], axis=1)
    back = (r_drag - r_push) / (1.0 - r_push)
    print(f"\n5 cm push: ruck at x {ruck_x:.3f} m, slack {slack * 1000:.1f} mm, R {r_push:.3f}; a {drag * 1000:.1f} mm drag "
          f"away from it: R {r_drag:.3f} "
          f"({back:.0%} of the loss back); the cloth beyond the ruck ({beyond.sum()} nodes) moved "
          f"{moved.mean() * 1000:.1f} mm on average, {moved.max() * 1000:.1f} mm at most")
    assert r_push < 0.99 and slack > 0.005  # the push left a ruck
    assert back > 0.5
    assert moved.max() < 0.01
    assert cloth.health() is None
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


@pytest.mark.xfail(strict=True, reason="Bullet lets a wrinkled towel's nodes through the table while it slides "
                   "(5.0 mm deep during the drag on the cell's table, 12.9 mm on the old smaller one, back on the "
                   "table after it; its conjugate-gradient step holds "
                   "only static contacts): see backends/pybullet/cloth_params.py from_spec. At dt = 1/480 s this "
                   "drag stays on the table, but a whole heavy trial at 1/480 s still sank (experiments/paper-study)")
def test_a_drag_on_a_heavily_wrinkled_towel_stays_healthy():
    """The operator's heaviest gestures (operator=heavy, trial 0's seed: a squeeze and pushes
    of 7-12 cm) leave rucks and folds; a press near the middle dragged 8 cm outward pulls them
    (at most the whole towel's 0.125 N, within the grip's 3.4 N): the cloth stays whole, no node
    goes through the table, no edge stretches past 2x."""
    cloth = towel()
    raw = yaml.safe_load((REPO / "conf" / "operator" / "heavy.yaml").read_text())
    style = CrumpleStyle(**{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()})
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
    top = int(np.argmax(np.where(np.hypot(*(x[:, :2] - centroid).T) < 0.03, x[:, 2], -np.inf)))
    press_drag(cloth, x[top, :2], (1.0, 0.0), 0.08)
    print(f"\nheavy wrinkles: R {r_wrinkled:.3f}; an 8 cm drag from near the middle: R {r_of(cloth):.3f}, worst stretch "
          f"{worst['stretch']:.2f}x, deepest node {worst['sink'] * 1000:.1f} mm below the table, health {cloth.health()}")
    assert r_wrinkled < 0.95
    assert cloth.health() is None
    assert worst["stretch"] < 2.0
    assert worst["sink"] < 0.005
    cloth.close()


@pytest.mark.xfail(strict=True, reason="Bullet's cloth blows up where it hangs over its table box's edge (nodes "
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
    assert past.sum() >= 25 and drop > 0.02  # it hangs (deeper than the sink check's 10 mm)
    assert slid < 0.01
    cloth.close()
