"""The Warp cloth's parameters, derived from the physical ClothSpec (`ClothParams.from_spec`:
the mapping is written there), and the fingertip that drives it. No Warp import here."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from backends.sim.cloth_health import sink_limit
from backends.sim.validation import check_numbers
from flatten.cloth import (
    ClothSpec,
    bending_spring_stiffness,
    bending_yield_slack,
    hinge_bending_stiffness,
    hinge_friction_force,
    hinge_yield_bend,
)

__all__ = ["ClothParams", "Finger", "HINGE_SUBSTEP_DT", "PHYSICAL_FIELDS"]


# The fields that ClothParams.from_spec derives from the physical ClothSpec: they are not
# the engine's to choose (backend.solver refuses them and names the cloth.* key to set).
PHYSICAL_FIELDS = {
    "size_m": "size_m", "mass_kg": "areal_density_kg_m2", "thickness": "thickness_m",
    "cloth_table_friction": "friction_table", "finger_friction": "friction_finger", "self_friction": "friction_cloth",
    "skin_friction": "friction_skin",
    "stretch_compliance": "stretch_stiffness_n_per_m", "compression_compliance": "stretch_stiffness_n_per_m",
    "shear_compliance": "shear_stiffness_n_per_m", "bend_compliance": "bending_length_m",
    "bend_slack_m": "bending_hysteresis_per_m", "bend_friction_n": "bending_hysteresis_per_m",
    "bend_friction_compliance": "bending_length_m", "bend_yield_m": "bending_yield_curvature_per_m",
    "self_collision_distance": "thickness_m",
}
# Woven cloth buckles under compression long before it shortens: a 9 mm grid cannot show the
# sub-grid buckles, so compression is this much softer than tension (an engine convention).
COMPRESSION_SOFTENING = 10.0
# The bending models ClothParams.bending may name (see from_spec).
BENDING_MODELS = ("springs", "hinges")
# Dahl's model of the bending hysteresis (bending="hinges"): the friction acts through a spring
# this much stiffer than the hinge's elasticity, so a bend reversed turns from elastic to
# sliding within HB / (4 B) of curvature (0.1 1/cm on the towel). An engine convention (the
# loop's corners are not measured on our cloth); without the spring, a hinge held rigid by
# its friction never let a folded towel come to rest.
DAHL_STIFFNESS_RATIO = 4.0
# bending="hinges" steps the cloth at this substep unless backend.solver.substep_dt says
# otherwise. Halving it from here changes no check's outcome (the push, the flips, the crease,
# the pressed fold) and the cantilever and the pushed ruck's height by 4 %; at 1/1200 s the ruck
# is 25 % lower (experiments/paper-study/towel/plastic/convergence.md). Twice the springs' cost.
HINGE_SUBSTEP_DT = 1.0 / 2400.0
MIN_CONTACT_THICKNESS = 0.001  # m: vertex contact on a ~9 mm grid needs this margin at least


@dataclass(frozen=True)
class ClothParams:
    """The Warp cloth's parameters. The physical ones default to the towel's
    (`from_spec(ClothSpec())`, a test keeps them equal); the workcell always builds them with
    `from_spec` from `cloth=...`."""

    size_m: float = 0.35  # side of the square cloth
    resolution: int = 40  # vertices per side
    mass_kg: float = 0.40 * 0.35 ** 2  # total mass: areal density x size^2
    # XPBD compliances (inverse stiffness, m/N per edge): see from_spec for the mapping
    stretch_compliance: float = 1.0 / 4900.0
    compression_compliance: float = COMPRESSION_SOFTENING / 4900.0
    shear_compliance: float = 1.0 / 85.0
    bend_compliance: float = 1.0 / 8.530335586671235
    damping: float = 2.0  # 1/s, linear damping of vertex velocities (air + internal)
    thickness: float = 0.003  # cloth thickness = collision margin (vertices sit at thickness/2)
    cloth_table_friction: float = 0.26  # Coulomb, cloth on table
    finger_friction: float = 1.1  # Coulomb, cloth on the silicone fingertip ball
    self_friction: float = 0.8  # Coulomb, cloth on cloth
    skin_friction: float = 0.6  # Coulomb, cloth on the operator's palm (step 3's gestures)
    # Coulomb on the pressed stack (flatten/cloth.py pressed_stack_motion): the weakest interface
    # under the finger gives way. A pinched patch follows the finger while the finger's friction
    # beats the friction under the patch plus the pull of the cloth it drags:
    # mu_finger*F >= mu_under*F + pull (pull = sliding friction of the cloth the grip's tethers
    # drag). Beyond that the finger slips and keeps slipping (kinetic < static) until it lifts.
    # finger_force stands in for Finger.force when not given.
    finger_force: float = 4.0  # N, the arm's press force (PressDragConfig.press_force)
    # XPBD with one sweep per substep is only as stiff as the substeps are small: at 1/600 s
    # the friction of a dragged band stretched the cloth ~15 % and it sprang back on release.
    substep_dt: float = 1.0 / 1200.0  # s; step(dt) runs ceil(dt / substep_dt) substeps (hinges: HINGE_SUBSTEP_DT)
    iterations: int = 1  # constraint sweeps per substep (small substeps beat iterations)
    gravity: float = -9.81  # m/s^2 along z
    # Pinch: when the ball bottom comes within pinch_gap of the table, the cloth under it (the
    # disc where ball and table are < pinch_gap apart, at least pinch_min_radius) sticks to the
    # ball: its top layer, or the whole stack where the table is the weakest interface; it is
    # released when the ball lifts.
    pinch_gap: float = 0.004  # m, about the cloth thickness
    pinch_min_radius: float = 0.0075  # m, >= spacing/sqrt(2) so a press always catches a vertex
    pinch_release_factor: float = 1.3  # hysteresis on the radius while pinched
    # Layering (self-collision): a vertex resting over a non-neighbouring part of the cloth is
    # held self_collision_distance above it, so layers never pass through each other and a
    # fold has a top layer.  Neighbour search every self_collision_every substeps.
    self_collision_distance: float = 0.003
    self_collision_every: int = 12
    relief_m: float = 0.0002  # fixed random relief of the weave under each vertex (see WarpCloth)
    # How the cloth bends (from_spec): "springs", skip-one distance constraints (the study's
    # cloth; no stiffness at small angles), or "hinges", a constraint on each grid line's
    # second difference along the normal (Peirce's cantilever as the towel's bending length says).
    bending: str = "springs"
    # bending="hinges": the hysteresis's Coulomb friction on a hinge's bend (N) and the
    # compliance of the spring it acts through (Dahl); 0 N: purely elastic
    bend_friction_n: float = 0.0
    bend_friction_compliance: float = 0.0
    # bending="hinges": the stiffness of Dahl's spring over the hinge's (an engine convention:
    # a released bend gives back 2 HB / (dahl_ratio B) of curvature before the friction holds it)
    dahl_ratio: float = DAHL_STIFFNESS_RATIO
    # bending="hinges": whether the hinges carry the KES loop's friction (Dahl) at all. Off by
    # default: at the towel's 2HB/B = 80 1/m (a woven-cotton class value, not measured on this
    # towel) it held Peirce's 6 cm cantilever at c = 3.33 cm (11 % stiffer than the towel's
    # measured 3 cm) and a released 8 mm ruck up at 4.5 mm against Vella et al.; without it
    # 2.82 cm and flat (tests/backends/test_towel_plastic.py). Creases keep their set through
    # bend_yield_m instead.
    hinge_hysteresis: bool = False
    # bending="hinges": how far (m) a hinge's bend may leave its rest bend before the rest bend
    # follows (plastic set; flatten/cloth.py hinge_yield_bend); 0: the rest bend never moves
    bend_yield_m: float = 0.0
    # Bending hysteresis (yarn friction): a skip-one chord pulls elastically while within this
    # of its rest length; beyond, the rest length follows (plastic flow). 0: purely elastic.
    bend_slack_m: float = 0.000632552761447649
    max_speed: float = 4.0  # m/s clamp on vertex speed (a tumbling drop is ~1.5 m/s)
    blowup_distance: float = 1.0  # m from the cloth's reset centre / above the table
    sink_tolerance: float = 0.003  # m below the table top: one towel thickness (backends/sim/cloth_health.py sink_limit)
    max_stretch_ratio: float = 2.5  # edge length / rest length before health() complains

    def __post_init__(self) -> None:
        fail = check_numbers(
            self, ints=("resolution", "iterations", "self_collision_every"), bools=("hinge_hysteresis",),
            positive=("size_m", "mass_kg", "thickness", "substep_dt", "pinch_gap", "max_speed", "blowup_distance",
                      "sink_tolerance", "dahl_ratio"),
            non_negative=("stretch_compliance", "shear_compliance", "bend_compliance", "compression_compliance",
                          "damping", "cloth_table_friction", "finger_friction", "self_friction", "skin_friction",
                          "pinch_min_radius", "self_collision_distance", "finger_force", "bend_friction_n",
                          "bend_friction_compliance", "bend_yield_m"),
            choices={"bending": BENDING_MODELS})
        if self.bending == "hinges" and self.bend_friction_n > 0 and self.bend_friction_compliance <= 0:
            fail("bend_friction_compliance", "> 0 where the hinges have friction (Dahl's spring)")
        if self.resolution < 2:
            fail("resolution", ">= 2")
        if self.resolution > 512:
            fail("resolution", "<= 512")
        if self.iterations < 1:
            fail("iterations", ">= 1")
        if self.self_collision_every < 1:
            fail("self_collision_every", ">= 1")
        if self.substep_dt > 0.01:
            fail("substep_dt", "<= 0.01 s (contacts and stiffness need small substeps)")
        if self.pinch_release_factor < 1.0:
            fail("pinch_release_factor", ">= 1")
        if self.max_stretch_ratio <= 1.0:
            fail("max_stretch_ratio", "> 1")
        if self.thickness >= self.size_m / (self.resolution - 1):
            fail("thickness", f"< the vertex spacing {self.size_m / (self.resolution - 1):.4g} m")

    @property
    def spacing(self) -> float:
        return self.size_m / (self.resolution - 1)

    @classmethod
    def from_spec(cls, spec: ClothSpec, **solver: Any) -> ClothParams:
        """The Warp cloth of a physical ClothSpec; `solver` holds the engine's own settings
        (resolution, substeps, pinch, health limits). The mapping, for an n x n grid of
        spacing h = size / (n - 1):

        - mass = areal density x size^2, lumped on the vertices (edges half, corners a quarter);
        - the coefficients of friction are Coulomb's, unchanged (table, finger, cloth on cloth);
        - stretch: an edge of length h stands for a strip of width h, so its spring is
          E_w h / h = E_w and its compliance 1 / stretch_stiffness, whatever h;
        - shear: a cell's two diagonals under shear strain g store k h^2 g^2 / 2 together, the
          cloth G_w h^2 g^2 / 2, so each diagonal has k = G_w: compliance 1 / shear_stiffness;
        - bending="springs": skip-one distance constraints, stiffness from the bending length at a
          right angle (flatten/cloth.py bending_spring_stiffness), elastic-plastic with the slack
          of the bending hysteresis (bending_yield_slack): what keeps a real cloth's wrinkles;
        - bending="hinges": a hinge on every three consecutive vertices of a row or a column,
          stiffness G / h^2 (hinge_bending_stiffness: the cloth's energy at every angle, so a
          cantilever droops as Peirce's test says), with the hysteresis as Coulomb friction
          HB on each hinge (hinge_friction_force, only where `hinge_hysteresis`) acting through a
          spring `dahl_ratio` (default DAHL_STIFFNESS_RATIO) times the hinge's (Dahl), and a rest
          bend that follows a bend pulled beyond the yield curvature (hinge_yield_bend: plastic
          set at creases);
          The hinges step at HINGE_SUBSTEP_DT unless `solver` names substep_dt;
        - thickness: the contact margin and the layer gap, at least MIN_CONTACT_THICKNESS.
        """
        resolution = int(solver.get("resolution", cls.resolution))
        spacing = spec.size_m / max(resolution - 1, 1)
        if solver.get("bending", cls.bending) == "hinges":
            hinge_k = hinge_bending_stiffness(spec, spacing)
            friction = hinge_friction_force(spec) if solver.get("hinge_hysteresis", cls.hinge_hysteresis) else 0.0
            ratio = float(solver.get("dahl_ratio", cls.dahl_ratio))  # (> 0: __post_init__ says so by name)
            bending: dict[str, Any] = dict(
                bend_compliance=1.0 / hinge_k, bend_slack_m=0.0, bend_friction_n=friction,
                bend_friction_compliance=1.0 / (ratio * hinge_k) if ratio > 0 else 0.0,
                bend_yield_m=hinge_yield_bend(spec, spacing))
            if "substep_dt" not in solver:
                bending["substep_dt"] = HINGE_SUBSTEP_DT
        else:
            bending = dict(bend_compliance=1.0 / bending_spring_stiffness(spec, spacing),
                           bend_slack_m=bending_yield_slack(spec, spacing))
        thickness = max(spec.thickness_m, MIN_CONTACT_THICKNESS)
        # the health check's sink limit follows the cloth's own (contact) thickness
        health: dict[str, Any] = {"sink_tolerance": sink_limit(thickness)} | solver
        return cls(
            size_m=spec.size_m, mass_kg=spec.mass_kg, thickness=thickness, self_collision_distance=thickness,
            cloth_table_friction=spec.friction_table, finger_friction=spec.friction_finger,
            self_friction=spec.friction_cloth, skin_friction=spec.friction_skin,
            stretch_compliance=1.0 / spec.stretch_stiffness_n_per_m,
            compression_compliance=COMPRESSION_SOFTENING / spec.stretch_stiffness_n_per_m,
            shear_compliance=1.0 / spec.shear_stiffness_n_per_m,
            **bending,
            **health,
        )


@dataclass
class Finger:
    """The fingertip ball, driven by the arm: `center` at the start of the step, moving
    with constant `velocity` during it.  The cloth never pushes it back."""

    center: np.ndarray  # (3,) m
    radius: float  # m
    velocity: np.ndarray = None  # type: ignore[assignment]  # (3,) m/s, zero when None (an array after __post_init__)
    force: float | None = None  # N pressing the cloth onto the table; None: ClothParams.finger_force

    def __post_init__(self) -> None:
        self.center = np.asarray(self.center, dtype=np.float64).reshape(3)
        self.velocity = (np.zeros(3) if self.velocity is None
                         else np.asarray(self.velocity, dtype=np.float64).reshape(3))
        if not (np.all(np.isfinite(self.center)) and np.all(np.isfinite(self.velocity))):
            raise ValueError(f"Finger center/velocity must be finite, got {self.center}, {self.velocity}")
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"Finger.radius must be > 0, got {self.radius!r}")
        if self.force is not None and not (math.isfinite(self.force) and self.force >= 0):
            raise ValueError(f"Finger.force must be >= 0 N, got {self.force!r}")
