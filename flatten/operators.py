"""The operator's wrinkling styles (procedure step 3 in simulation).

Two families, drawn from the trial's seed, executed by each backend with its own means (Warp
handles, Bullet anchors), so `operator=` means the same thing on every simulator:

- `gestures` (the paper's "manually make some wrinkles on the cloth": gentle, moderate,
  heavy): what a person does on a table. A flat palm presses a patch of cloth and slides it
  along the table: a push towards the middle (a ruck), two palms squeezing towards each other
  (ridges), a patch dragged sideways, a patch twisted, and a tuck: a push whose hand then lays
  the ruck's ridge over and presses the layers with its heel (what leaves creases). `none`
  makes no gesture (the flat cloth, for checks and demos).
- `folds` (beyond the paper, out of its table): flaps laid over the cloth and pick-lift-drop
  moves that fold it onto itself (tight wads and overlapping layers).

A person who sees a towel still nearly flat goes on: with `until_coverage`, the operator adds
gestures of the same style until the towel, at rest, covers less than that share of its flat
area (`more_moves` at most).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, fields

import numpy as np

FAMILIES = ("gestures", "folds")
GESTURES = ("push", "squeeze", "drag", "twist", "tuck")


@dataclass(frozen=True)
class CrumpleStyle:
    """An operator's style, of one family (see the module docstring).

    gestures family: gestures (inclusive range of how many palm gestures), kinds (which ones
        to draw from, uniformly), slide_m (how far a palm slides; a squeeze's two palms each
        slide half), twist_deg (a twist's turn), flip_chance (chance of one corner or edge flip
        at the end), flap_m (how far the flipped flap reaches over the cloth), edge_band (a push
        or squeeze starts within this share of the half-size from an edge).
    folds family: picks (range of pick-lift-drop moves), lift_m, carry_m (ranges of the lift
        height and the sideways carry), pick_radius (where the cloth is grabbed, as a share of
        its half-size from the centre), carry_spread_deg (the carry heads for the middle, give or
        take this much).
    settle_s: simulated seconds to let the cloth come to rest after each move.
    until_coverage: with it, more moves of the style until the towel at rest covers less than
        this share of its flat area, seen from above (None: the drawn moves only);
        more_moves: at most this many more.
    """

    name: str
    family: str = "gestures"
    # gestures
    gestures: tuple[int, int] = (0, 0)
    kinds: tuple[str, ...] = GESTURES
    slide_m: tuple[float, float] = (0.03, 0.06)
    twist_deg: tuple[float, float] = (20.0, 45.0)
    flip_chance: float = 0.0
    flap_m: tuple[float, float] = (0.05, 0.10)
    edge_band: float = 0.4
    # folds
    picks: tuple[int, int] = (1, 1)
    lift_m: tuple[float, float] = (0.05, 0.10)
    carry_m: tuple[float, float] = (0.03, 0.08)
    pick_radius: float = 1.0
    carry_spread_deg: float = 45.0
    settle_s: float = 0.6
    until_coverage: float | None = None
    more_moves: int = 0

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise ValueError(f"operator.family must be one of {', '.join(FAMILIES)}, got {self.family!r}")
        for key in ("gestures", "picks"):
            lo, hi = getattr(self, key)
            if not 0 <= lo <= hi:
                raise ValueError(f"operator.{key} must be 0 <= min <= max, got {(lo, hi)}")
        if self.family == "folds" and self.picks[0] < 1:
            raise ValueError(f"operator.picks must be 1 <= min <= max, got {self.picks}")
        for key in ("lift_m", "carry_m", "slide_m", "twist_deg", "flap_m"):
            lo, hi = getattr(self, key)
            if not 0 <= lo <= hi:
                raise ValueError(f"operator.{key} must be 0 <= min <= max, got {(lo, hi)}")
        unknown = sorted(set(self.kinds) - set(GESTURES))
        if unknown or not self.kinds:
            raise ValueError(f"operator.kinds must be a non-empty list of {', '.join(GESTURES)}, got {list(self.kinds)}")
        if not 0 <= self.flip_chance <= 1:
            raise ValueError(f"operator.flip_chance must be in [0, 1], got {self.flip_chance}")
        if not 0 < self.edge_band <= 1:
            raise ValueError(f"operator.edge_band must be in (0, 1], got {self.edge_band}")
        if not 0 < self.pick_radius <= 1:
            raise ValueError(f"operator.pick_radius must be in (0, 1], got {self.pick_radius}")
        if not 0 <= self.carry_spread_deg <= 180:
            raise ValueError(f"operator.carry_spread_deg must be in [0, 180], got {self.carry_spread_deg}")
        if self.settle_s < 0:
            raise ValueError(f"operator.settle_s must be >= 0, got {self.settle_s}")
        if self.until_coverage is not None and not 0 < self.until_coverage <= 1:
            raise ValueError(f"operator.until_coverage must be in (0, 1] (or null), got {self.until_coverage}")
        if self.more_moves < 0:
            raise ValueError(f"operator.more_moves must be >= 0, got {self.more_moves}")


@dataclass(frozen=True)
class CrumpleMotion:
    """How the simulated operator moves a grasped patch of cloth (step 3)."""

    grasp_radius_m: float = 0.012  # vertices within this radius of the grasp point are held
    lift_s: float = 0.5
    carry_s: float = 0.6
    lower_s: float = 0.4
    drop_height_m: float = 0.02  # released this high above the table
    palm_radius_m: float = 0.035  # a palm's patch: cloth within this radius of its centre is held
    palm_speed: float = 0.10  # m/s: a hand sliding a patch along the table (and turning it)
    # A palm holds its patch by Coulomb friction: cloth.friction_skin x this force; pulled harder
    # by the cloth (taut between the hands), it slides over the cloth and lets it go. A hand
    # resting on a table presses with its own weight (~4 N) and a little more; not measured.
    palm_force_n: float = 10.0
    # A tuck: the hand lays the ruck's ridge over (`laid_ridge`) in topple_s, then its heel
    # presses the layers heel_press_s at each of three points. A palm pressing ~5 mm into the
    # cloth touches a patch ~6 cm across, the cap of a ball of heel_radius_m at that depth
    # (2 sqrt(2 r 5 mm)): a choice, not a measurement.
    heel_radius_m: float = 0.08
    topple_s: float = 1.0
    heel_press_s: float = 0.3
    dt: float | None = None  # s per step of the moved patch; None: the backend's (SAPIEN
    # 1/60 s; PyBullet's cloth always steps at backend.cloth.dt)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (value is None and f.name == "dt") and not value > 0:
                raise ValueError(f"backend.crumple.{f.name} must be positive, got {value}")


@dataclass(frozen=True)
class PickLiftDrop:
    """grasp: where to grab, in cloth coordinates (s, t) in [0, 1]^2 of the flat grid
    (s along its columns, t along its rows, which lie along the base x and y axes when
    flat); lift_m: how high; carry_xy: sideways move (m, base frame)."""

    grasp: tuple[float, float]
    lift_m: float
    carry_xy: tuple[float, float]


@dataclass(frozen=True)
class Palm:
    """A hand flat on the cloth: it holds the patch at `grasp` (cloth coordinates, as
    PickLiftDrop's) on the table and moves it by `shift_xy` (m, base frame) while turning it by
    `turn_rad` about the patch's centre."""

    grasp: tuple[float, float]
    shift_xy: tuple[float, float] = (0.0, 0.0)
    turn_rad: float = 0.0


@dataclass(frozen=True)
class PalmGesture:
    """One gesture of one or two palms at once (push, squeeze, drag, twist)."""

    kind: str
    palms: tuple[Palm, ...]


def _unit(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


def _edge_point(style: CrumpleStyle, rng: np.random.Generator, side: int) -> tuple[np.ndarray, float]:
    """A grasp within the edge band of `side` (0: s = 0, 1: s = 1, 2: t = 0, 3: t = 1) and the
    inward direction's angle, give or take 15 deg."""
    depth = 0.5 * style.edge_band * rng.uniform(0.25, 1.0)  # from the edge, in cloth coordinates
    along = rng.uniform(0.2, 0.8)
    st = {0: (depth, along), 1: (1 - depth, along), 2: (along, depth), 3: (along, 1 - depth)}[side]
    inward = {0: 0.0, 1: math.pi, 2: math.pi / 2, 3: -math.pi / 2}[side]
    return np.array(st), inward + math.radians(rng.uniform(-15, 15))


def _held(st: np.ndarray) -> Palm:
    return Palm(tuple(st.tolist()))


def plan_gesture(style: CrumpleStyle, rng: np.random.Generator, cloth_size_m: float = 0.35,
                 palm_radius_m: float = 0.035) -> PalmGesture:
    """One gesture. A towel on a table weighs ~0.5 N and slides under ~0.1 N of friction, so
    a single palm pushing, dragging or turning it mostly moves it whole: as a person does, the
    other palm holds the cloth down (a squeeze uses both hands to push). A held palm never lies
    behind a moving one: two palms pulled apart would stretch the cloth between them (a real
    palm slips there; a held patch here does not)."""
    kind = str(style.kinds[int(rng.integers(len(style.kinds)))])
    d = float(rng.uniform(*style.slide_m))
    if kind in ("push", "tuck"):
        side = int(rng.integers(4))
        st, a = _edge_point(style, rng, side)
        hold, _ = _edge_point(style, rng, side ^ 1)
        palms = (Palm(tuple(st.tolist()), tuple((d * _unit(a)).tolist())), _held(hold))
    elif kind == "squeeze":
        side = int(rng.integers(4))
        st1, a1 = _edge_point(style, rng, side)
        st2, a2 = _edge_point(style, rng, side ^ 1)  # the opposite side
        palms = (Palm(tuple(st1.tolist()), tuple((0.5 * d * _unit(a1)).tolist())),
                 Palm(tuple(st2.tolist()), tuple((0.5 * d * _unit(a2)).tolist())))
    elif kind == "drag":
        st = 0.5 + 0.3 * rng.uniform(-1, 1, size=2)
        inward = math.atan2(0.5 - st[1], 0.5 - st[0])
        a = inward + rng.choice([-1.0, 1.0]) * math.radians(90 + rng.uniform(-20, 20))
        # the other palm holds the cloth ahead of the drag, within 45 deg of its direction and
        # far enough that the two patches never meet (clipped onto the cloth, the drag shortened)
        ahead = np.clip(st + (d + 3 * palm_radius_m) / cloth_size_m * _unit(a + math.radians(rng.uniform(-45, 45))),
                        0.05, 0.95)
        d = min(d, max(0.0, float(np.linalg.norm(ahead - st)) * cloth_size_m - 3 * palm_radius_m))
        palms = (Palm(tuple(st.tolist()), tuple((d * _unit(a)).tolist())), _held(ahead))
    else:  # twist, about a point off the middle; the other palm holds the mirrored point
        st = 0.5 + rng.uniform(0.2, 0.3) * _unit(rng.uniform(0, 2 * math.pi))
        turn = math.radians(rng.uniform(*style.twist_deg)) * rng.choice([-1.0, 1.0])
        palms = (Palm(tuple(st.tolist()), turn_rad=float(turn)), _held(1.0 - st))
    return PalmGesture(kind, palms)


def plan_flip(style: CrumpleStyle, rng: np.random.Generator) -> PickLiftDrop:
    """A corner or an edge picked up and laid over the cloth towards the middle."""
    if rng.uniform() < 0.5:
        st = np.array([float(rng.integers(2)), float(rng.integers(2))])  # a corner
    else:
        st, _ = _edge_point(style, rng, int(rng.integers(4)))
        st = np.where(np.abs(st - 0.5) == np.abs(st - 0.5).max(), np.round(st), st)  # onto the edge itself
    inward = math.atan2(0.5 - st[1], 0.5 - st[0])
    reach = rng.uniform(*style.flap_m)
    return PickLiftDrop(grasp=(float(st[0]), float(st[1])), lift_m=float(rng.uniform(0.03, 0.06)),
                        carry_xy=tuple((reach * _unit(inward + math.radians(rng.uniform(-20, 20)))).tolist()))


def plan_wrinkles(style: CrumpleStyle, rng: np.random.Generator, cloth_size_m: float = 0.35,
                  palm_radius_m: float = 0.035) -> list[PalmGesture | PickLiftDrop]:
    """The moves of one wrinkling, drawn with `rng`: palm gestures (then maybe a flip), or
    the folds family's pick-lift-drop moves."""
    if style.family == "folds":
        return list(plan_crumple(style, rng))
    moves: list[PalmGesture | PickLiftDrop] = [
        plan_gesture(style, rng, cloth_size_m, palm_radius_m)
        for _ in range(int(rng.integers(style.gestures[0], style.gestures[1] + 1)))]
    if rng.uniform() < style.flip_chance:
        moves.append(plan_flip(style, rng))
    return moves


def plan_crumple(style: CrumpleStyle, rng: np.random.Generator) -> list[PickLiftDrop]:
    """The pick-lift-drop moves of one crumpling of the folds family, drawn with `rng`."""
    return [plan_pick(style, rng) for _ in range(int(rng.integers(style.picks[0], style.picks[1] + 1)))]


def plan_pick(style: CrumpleStyle, rng: np.random.Generator) -> PickLiftDrop:
    """One pick-lift-drop of the folds family: grabbed within `pick_radius`, carried towards
    the middle, give or take `carry_spread_deg`."""
    s, t = 0.5 + 0.5 * style.pick_radius * rng.uniform(-1, 1, size=2)
    inward = math.atan2(0.5 - t, 0.5 - s)
    angle = inward + math.radians(rng.uniform(-style.carry_spread_deg, style.carry_spread_deg))
    carry = rng.uniform(*style.carry_m)
    return PickLiftDrop(grasp=(float(s), float(t)), lift_m=float(rng.uniform(*style.lift_m)),
                        carry_xy=(float(carry * math.cos(angle)), float(carry * math.sin(angle))))


def plan_more(style: CrumpleStyle, rng: np.random.Generator, cloth_size_m: float = 0.35,
              palm_radius_m: float = 0.035) -> PalmGesture | PickLiftDrop:
    """One more move of the style, for an operator who sees the towel still too flat."""
    if style.family == "folds":
        return plan_pick(style, rng)
    return plan_gesture(style, rng, cloth_size_m, palm_radius_m)


def grasped_vertices(positions: np.ndarray, grid_n: int, move: PickLiftDrop | Palm, radius_m: float,
                     spacing_m: float | None = None) -> np.ndarray:
    """Indices of the cloth vertices a hand grabbing at `move.grasp` holds: those within
    `radius_m` (horizontally) of the grid vertex nearest the grasp, at least that one.
    `positions` are the (n*n, 3) vertices of an n x n grid, row by row. With `spacing_m` (the
    grid's rest spacing) only the cloth around the grasp along the sheet (within 1.5 radius in
    the flat cloth) is held: a hand on a fold holds the layer it touches, not a distant part of
    the sheet that lies under it (held rigidly together, the two would tear the cloth between)."""
    s, t = move.grasp
    row, col = round(t * (grid_n - 1)), round(s * (grid_n - 1))
    target = row * grid_n + col
    near = np.linalg.norm(positions[:, :2] - positions[target, :2], axis=1) <= radius_m
    if spacing_m is not None:
        rows, cols = np.divmod(np.arange(grid_n * grid_n), grid_n)
        near &= np.hypot(rows - row, cols - col) * spacing_m <= 1.5 * radius_m
    return np.flatnonzero(near) if near.any() else np.array([target])


def pick_lift_drop_path(start: np.ndarray, move: PickLiftDrop, drop_z: float, motion: CrumpleMotion,
                        dt: float) -> Iterator[tuple[np.ndarray, np.ndarray, bool]]:
    """The grasped point(s) along lift, carry, lower: yields, every `dt`, (where the hand
    holds them, their velocity, whether a leg ended here). `start` is (3,) or (k, 3);
    the lowered position has z = `drop_z`. Each leg is a smoothstep (no jerk at its ends)."""
    start = np.asarray(start, float)
    lift = np.array([0.0, 0.0, move.lift_m])
    carry = np.array([move.carry_xy[0], move.carry_xy[1], 0.0])
    lowered = start + carry
    lowered[..., 2] = drop_z
    path = [(start + lift, motion.lift_s), (start + lift + carry, motion.carry_s), (lowered, motion.lower_s)]
    position = start
    for goal, duration in path:
        steps = max(1, math.ceil(duration / dt))
        prev = position
        for k in range(1, steps + 1):
            a = k / steps
            here = position + a * a * (3 - 2 * a) * (goal - position)
            yield here, (here - prev) / dt, k == steps
            prev = here
        position = goal


def palm_path(starts: list[np.ndarray], palms: tuple[Palm, ...], motion: CrumpleMotion,
              dt: float) -> Iterator[list[np.ndarray]]:
    """Where each palm holds its patch, every `dt`: the patch `starts[i]` ((k, 3), held on
    the table) shifted by a smoothstep share of `palms[i].shift_xy` and turned by the same share
    of its turn about its centre. The hands move together at `motion.palm_speed` (a turn counts
    its arc at the patch's rim)."""
    reach = max(max(math.hypot(*p.shift_xy), abs(p.turn_rad) * motion.palm_radius_m) for p in palms)
    steps = max(1, math.ceil(reach / motion.palm_speed / dt))
    centres = [x[:, :2].mean(axis=0) for x in starts]
    for k in range(1, steps + 1):
        a = k / steps
        a = a * a * (3 - 2 * a)
        out = []
        for x, c, palm in zip(starts, centres, palms):
            ang = a * palm.turn_rad
            rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
            here = x.copy()
            here[:, :2] = (x[:, :2] - c) @ rot.T + c + a * np.asarray(palm.shift_xy)
            out.append(here)
        yield out


def _unit_xy(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, float)
    return v / max(float(np.linalg.norm(v)), 1e-9)


def _between_palms(positions: np.ndarray, pushed_to: np.ndarray, held_at: np.ndarray) -> np.ndarray:
    """Which vertices lie between the two palms' centres (xy), seen along the line between them."""
    along = held_at - pushed_to
    share = (positions[:, :2] - pushed_to) @ along / max(float(along @ along), 1e-18)
    return (share > 0.0) & (share < 1.0)


def ruck_crests(positions: np.ndarray, pushed_to: np.ndarray, held_at: np.ndarray, cloth_centre: np.ndarray,
                cloth_size_m: float, band_m: float = 0.03) -> list[np.ndarray]:
    """Where a push raised its ruck, at three stations across it (a third of the cloth's size
    apart, about its centre): at each, the highest cloth vertex (3,) between the pushing palm's
    patch centre `pushed_to` and the holding palm's `held_at` (xy) within `band_m` of the
    station's line along the push (a person looks where the cloth rose in front of the hand)."""
    u = _unit_xy(held_at - pushed_to)
    v = np.array([-u[1], u[0]])
    rel = positions[:, :2] - pushed_to
    between = _between_palms(positions, pushed_to, held_at)
    middle = float((np.asarray(cloth_centre) - pushed_to) @ v)
    crests = []
    for offset in (-cloth_size_m / 3.0, 0.0, cloth_size_m / 3.0):
        near = between & (np.abs(rel @ v - middle - offset) <= band_m)
        if near.any():
            ids = np.flatnonzero(near)
            crests.append(positions[ids[np.argmax(positions[ids, 2])]].copy())
    return crests


def laid_ridge(positions: np.ndarray, pushed_to: np.ndarray, held_at: np.ndarray, push_xy: np.ndarray,
               table_z: float, thickness_m: float, band_m: float = 0.015) -> tuple[np.ndarray, np.ndarray]:
    """A tuck's ruck laid over: the cloth vertices of the ruck between the palms (their
    indices), and where the hand lays each one ((k, 3)). Each cross-section of the ruck (within
    `band_m` along it) has its own height H. A vertex h above the table is turned over the ruck's
    front foot in the push direction, as far forward as it stood above H / 2, down onto the tuck's
    layers (four thicknesses above the table), and goes the share (h - 0.1 H) / 0.9 H of that way:
    its crest all of it, its feet none. (Held in full from a height up, or only its crest, the
    ruck's edges across the held line stretched past 2.5x: the free cloth under the laid layers
    cannot follow.) Where the ruck stands lower than twice the layers' height, the cloth stays."""
    u = _unit_xy(push_xy)
    v = np.array([-u[1], u[0]])
    height = positions[:, 2] - table_z
    between = np.flatnonzero(_between_palms(positions, pushed_to, held_at))
    across = positions[between, :2] @ v
    near = np.abs(across[:, None] - across[None, :]) <= band_m
    local = np.where(near, height[between][None, :], -np.inf).max(axis=1)  # each one's cross-section's H
    share = np.clip((height[between] - 0.1 * local) / (0.9 * np.maximum(local, 1e-9)), 0.0, 1.0)
    layers = 4.0 * thickness_m
    keep = (share > 0.0) & (local > 2.0 * layers)
    ids, share, local = between[keep], share[keep], local[keep]
    laid = positions[ids].copy()
    laid[:, :2] += np.maximum(height[ids] - 0.5 * local, 0.0)[:, None] * u
    laid[:, 2] = np.minimum(positions[ids, 2], table_z + layers)  # (nothing is lifted)
    return ids, positions[ids] + share[:, None] * (laid - positions[ids])


def heel_path(crests: list[np.ndarray], push_xy: np.ndarray, table_z: float, thickness_m: float,
              motion: CrumpleMotion, dt: float) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """A tuck's hand heel (a ball of `motion.heel_radius_m`), every `dt`: its centre and
    velocity. At the middle of each laid crest's fold (the crest, half its height on in the push
    direction `push_xy`) it comes down from 5 cm above to press the tuck's layers (its underside
    2.5 thicknesses above the table: into the terry's pile), holds `heel_press_s`, lifts."""
    r = motion.heel_radius_m
    u = _unit_xy(push_xy)
    for crest in crests:
        point = crest[:2] + 0.5 * float(crest[2] - table_z) * u
        down = np.array([point[0], point[1], table_z + 2.5 * thickness_m + r])
        up = down + [0.0, 0.0, 0.05]
        for start, goal, duration in ((up, down, 0.25), (down, down, motion.heel_press_s), (down, up, 0.2)):
            steps = max(1, math.ceil(duration / dt))
            velocity = (goal - start) / (steps * dt)
            for k in range(steps):
                yield start + velocity * (k * dt), velocity
