"""The physical description of the cloth on the table, in physical units, shared by every
simulated workcell (`conf/cloth/*.yaml`, `cloth=towel`). Each engine derives its own
parameters from it and writes the mapping down where it computes it
(`backends/warp_cloth/params.py ClothParams.from_spec`, `backends/pybullet/cloth.py
BulletClothParams.from_spec`).

Coulomb's law for a pressed stack (`pressed_stack_motion`) is here too: which interface under
a finger gives way is a property of the coefficients, not of an engine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Protocol

import numpy as np

GRAVITY = 9.81  # m/s^2

# What real woven and terry fabrics span (the sources are in conf/cloth/towel.yaml); a value
# outside is not a cloth this testbed means to simulate, and is refused at start-up.
LIMITS: dict[str, tuple[float, float]] = {
    "size_m": (0.1, 0.6),  # the workcell's reach around the observe pose bounds it too
    "areal_density_kg_m2": (0.05, 1.0),
    "thickness_m": (0.0002, 0.01),
    "friction_table": (0.1, 1.5),
    "friction_cloth": (0.2, 1.5),
    "friction_finger": (0.2, 2.0),
    "friction_skin": (0.2, 1.5),
    "bending_length_m": (0.005, 0.10),
    "bending_hysteresis_per_m": (0.0, 300.0),
    "bending_yield_curvature_per_m": (0.0, 5000.0),
    "stretch_stiffness_n_per_m": (300.0, 1.0e6),
    "shear_stiffness_n_per_m": (5.0, 5000.0),
}


@dataclass(frozen=True)
class ClothSpec:
    """A square cloth, in physical units. The defaults are the towel of conf/cloth/towel.yaml
    (tests check that they agree)."""

    name: str = "towel"
    size_m: float = 0.35  # side of the square
    areal_density_kg_m2: float = 0.40  # mass per area
    thickness_m: float = 0.003
    friction_table: float = 0.26  # static Coulomb coefficient, cloth on the table
    friction_cloth: float = 0.8  # cloth on cloth (a fold's layers)
    friction_finger: float = 1.1  # cloth on the silicone fingertip
    friction_skin: float = 0.6  # cloth on a person's palm (the operator's hands, step 3)
    bending_length_m: float = 0.03  # cantilever bending length c (Peirce; ASTM D1388)
    bending_hysteresis_per_m: float = 80.0  # 2HB / B of the KES-FB2 bending test (yarn friction)
    # curvature beyond which a bend sets plastically (crease recovery, AATCC 66 / ISO 2313); 0: never
    bending_yield_curvature_per_m: float = 85.0
    stretch_stiffness_n_per_m: float = 4900.0  # tension per width per unit strain
    shear_stiffness_n_per_m: float = 85.0  # in-plane shear force per width per radian

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "name":
                if not isinstance(self.name, str) or not self.name:
                    raise ValueError("cloth.name must be a non-empty string")
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"cloth.{f.name} must be a finite number, got {value!r}")
            lo, hi = LIMITS[f.name]
            if not lo <= value <= hi:
                raise ValueError(f"cloth.{f.name} = {value} is outside what real cloth is ({lo} to {hi}); "
                                 f"see conf/cloth/towel.yaml for measured values")

    @property
    def mass_kg(self) -> float:
        return self.areal_density_kg_m2 * self.size_m ** 2

    @property
    def weight_n(self) -> float:
        return self.mass_kg * GRAVITY

    @property
    def flexural_rigidity_nm(self) -> float:
        """Bending rigidity per width (N m), from the cantilever's bending length c:
        G = w c^3 with w the weight per area (Peirce 1930)."""
        return self.areal_density_kg_m2 * GRAVITY * self.bending_length_m ** 3


def bending_spring_stiffness(spec: ClothSpec, spacing_m: float, reference_angle_rad: float = math.pi / 2) -> float:
    """Stiffness (N/m) of a distance spring between vertices two apart (the skip-one bending
    spring of XPBD and Bullet alike) that stores the same energy as the cloth bent by
    `reference_angle_rad` at the middle vertex.

    A hinge of angle t over two edges of length h shortens the chord 2h by d = h t^2 / 4, so
    the spring holds k d^2 / 2 = k h^2 t^4 / 32; the cloth, curvature t / h over a length h
    and a width h, holds G t^2 / 2. Equal at t_ref: k = 16 G / (h^2 t_ref^2). A distance spring
    has no stiffness at small angles (d ~ t^2), so the match can hold at one angle only: a
    right angle between neighbouring cells is the fold and ridge the finger meets.
    """
    return 16.0 * spec.flexural_rigidity_nm / (spacing_m ** 2 * reference_angle_rad ** 2)


def bending_yield_slack(spec: ClothSpec, spacing_m: float, reference_angle_rad: float = math.pi / 2) -> float:
    """How far (m) a skip-one bending spring's chord may move from its rest length before the
    cloth's bending hysteresis lets the rest length follow (elastic-plastic: a spring in series
    with a Coulomb slider, the yarns' friction in bending; Lahey and Heppler 2004).

    KES-FB2 gives the moment's hysteresis half-width HB per width: a hinge of width h yields at
    M_y = HB h. The spring's moment at angle t is k d (dd/dt) = k d h t / 2, so at t_ref it
    yields when d = s with k s h t_ref / 2 = HB h: s = 2 HB / (k t_ref) = HB h^2 t_ref / (8 B)
    with k from bending_spring_stiffness. 0 when the cloth has no hysteresis.
    """
    half_width_over_b = spec.bending_hysteresis_per_m / 2.0  # HB / B
    return half_width_over_b * spacing_m ** 2 * reference_angle_rad / 8.0


def hinge_bending_stiffness(spec: ClothSpec, spacing_m: float) -> float:
    """Stiffness (N/m) of a hinge constraint on three consecutive vertices of a grid line,
    C = (x_a - 2 x_j + x_b) . n (the line's second difference along the cloth's normal),
    that stores the cloth's bending energy at every angle a cantilever meets.

    Two edges of length h turned by t at the middle vertex give C = 2 h sin(t / 2) ~ h t, so
    the hinge holds k h^2 t^2 / 2; the cloth, curvature t / h over a length h and a width h,
    holds G t^2 / 2: k = G / h^2. Unlike a skip-one distance spring (chord ~ h t^2 / 4, energy
    ~ t^4), it is as stiff at the few degrees a hinge turns in a drape or a ripple as at a fold.
    """
    return spec.flexural_rigidity_nm / spacing_m ** 2


def hinge_yield_bend(spec: ClothSpec, spacing_m: float) -> float:
    """How far (m) a hinge's bend C = (x_a - 2 x_j + x_b) . n may move from its rest bend before
    the rest bend follows (perfect plasticity of the bending rest state, as ARCSim's
    `yield_curv`): C ~ h t and the curvature is t / h, so a yield curvature k_y is C_y = k_y h^2,
    the same curvature at every grid spacing. 0 where the cloth never sets."""
    return spec.bending_yield_curvature_per_m * spacing_m ** 2


def hinge_friction_force(spec: ClothSpec) -> float:
    """The Coulomb friction (N) on a hinge constraint's bend: the bending hysteresis, friction
    between the yarns in parallel with their elasticity (Dahl's model of KES-FB2's loop,
    M = B k +- HB; Lahey and Heppler 2004), so a bend changes only once the moment on it beats
    the friction, and a cloth left alone keeps bends of curvature up to HB / B.

    KES-FB2 gives the moment's hysteresis half-width HB per width: a hinge of width h holds
    HB h, and its bend moves h per radian, so the force on it is HB h / h = HB, whatever h.
    0 when the cloth has no hysteresis.
    """
    return spec.bending_hysteresis_per_m / 2.0 * spec.flexural_rigidity_nm


def cantilever_chord_angle(length_m: float, bending_length_m: float) -> float:
    """Peirce's cantilever test as the heavy elastica says it ends: a strip clamped
    horizontally with `length_m` free, bending length c = (G / w)^(1/3), droops until
    G theta'' = -w (L - s) cos(theta); returns the angle (deg) of the chord from the clamp to
    the tip below the horizontal (41.5 deg at L = 2c: how the test defines c)."""
    from scipy.integrate import solve_bvp

    c3, n = bending_length_m ** 3, 200
    s = np.linspace(0.0, length_m, n)
    guess = np.vstack([np.linspace(0.0, 0.3, n), np.full(n, 0.3 / length_m)])
    found = solve_bvp(lambda s, y: np.vstack([y[1], -(length_m - s) * np.cos(y[0]) / c3]),
                      lambda a, b: np.array([a[0], b[1]]), s, guess, tol=1e-8, max_nodes=100_000)
    if not found.success:
        raise ValueError(f"the elastica of a {length_m} m cantilever did not solve: {found.message}")
    theta = found.sol(s)[0]
    return math.degrees(math.atan2(float(np.trapezoid(np.sin(theta), s)), float(np.trapezoid(np.cos(theta), s))))


def peirce_bending_length(length_m: float, chord_angle_deg: float) -> float:
    """The bending length (m) Peirce's formula reads off a cantilever of `length_m` whose
    chord drooped `chord_angle_deg`: c = L (cos(theta / 2) / (8 tan(theta)))^(1/3). A chord at
    90 deg or beyond (a flap that hangs) reads the formula's limit there, 0; one that never
    drooped, infinity."""
    if chord_angle_deg >= 90.0:
        return 0.0
    if chord_angle_deg <= 0.0:
        return math.inf
    t = math.radians(chord_angle_deg)
    return length_m * (math.cos(t / 2) / (8 * math.tan(t))) ** (1 / 3)


@dataclass(frozen=True)
class StackMotion:
    """What a finger pressing with `force` on a stack of `layers` cloth layers and dragging
    does, by Coulomb's law on each interface (the cloth's weight is small against the press:
    every interface carries about the press force)."""

    finger_slips: bool  # the fingertip slides over the top layer: nothing is dragged
    moving_layers: int  # layers from the top that move with the finger (0 when it slips)
    headroom_n: float  # friction the grip can still spend on pulling the cloth it drags


class StackFrictions(Protocol):
    """The coefficients pressed_stack_motion reads (a ClothSpec has them)."""

    @property
    def friction_table(self) -> float: ...
    @property
    def friction_cloth(self) -> float: ...
    @property
    def friction_finger(self) -> float: ...


def ruck_opening_height(spec: ClothSpec, length_beyond_m: float) -> float:
    """The crest height (m) above which a drag away from a ruck opens it rather than sliding the
    cloth beyond: the pull T makes a moment T h at the crest, which the bending hysteresis holds
    up to HB = (2HB/B) / 2 x B, and T is at most the table's friction on the cloth beyond the
    ruck, mu q L_b, so h* = HB / (mu q L_b)."""
    hb = spec.bending_hysteresis_per_m / 2.0 * spec.flexural_rigidity_nm
    return hb / (spec.friction_table * spec.areal_density_kg_m2 * GRAVITY * length_beyond_m)


def pressed_stack_motion(spec: StackFrictions, layers: int, force_n: float) -> StackMotion:
    """Coulomb friction on a pressed stack: the interface with the lowest coefficient gives
    way first (finger-top layer, a cloth-cloth interface, or the bottom layer on the table).
    Every layer above it moves with the finger; below it nothing moves. The grip holds while
    the pull of the cloth it drags stays below (mu_finger - mu_slip) x force."""
    if layers < 1:
        raise ValueError(f"a pressed stack has at least one layer, got {layers}")
    mu_f, mu_c, mu_t = spec.friction_finger, spec.friction_cloth, spec.friction_table
    # the weakest interface under the finger: between layers (only with two or more) or on the table
    mu_under = min(mu_c, mu_t) if layers > 1 else mu_t
    if mu_f <= mu_under:
        return StackMotion(finger_slips=True, moving_layers=0, headroom_n=0.0)
    moving = layers if mu_t <= mu_c else 1  # the table gives way under the whole stack, or the top layer slides
    return StackMotion(finger_slips=False, moving_layers=moving, headroom_n=(mu_f - mu_under) * force_n)
