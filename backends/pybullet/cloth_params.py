"""Bullet's cloth settings (`BulletClothParams`), derived from the physical ClothSpec by
`from_spec` (the mapping, with what was measured of Bullet, is written there). No PyBullet
import here, so a config is checked without starting Bullet."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from backends.sim.validation import check_numbers
from flatten.cloth import ClothSpec, bending_spring_stiffness

__all__ = ["BulletClothParams", "PHYSICAL_FIELDS", "bullet_friction"]


# The fields BulletClothParams.from_spec derives from the physical ClothSpec, and the
# cloth.* key that sets each (backend.solver refuses them).
PHYSICAL_FIELDS = {
    "size_m": "size_m", "mass_kg": "areal_density_kg_m2", "thickness": "thickness_m",
    "collision_margin": "thickness_m", "friction": "friction_cloth", "cloth_table_friction": "friction_table",
    "finger_friction": "friction_finger",
    "spring_bending_stiffness": "bending_length_m", "spring_elastic_stiffness": "stretch_stiffness_n_per_m",
}
# Bullet's explicit mass-spring cloth exploded above this elastic stiffness at dt = 1/240 s
# (DESIGN.md): a woven towel (~5000 N/m) is far stiffer, so the stretch is clamped here.
MAX_STABLE_ELASTIC = 40.0
MIN_CONTACT_MARGIN = 0.002  # m: Bullet's node-face contact needs a margin of this order
# Bullet's bending springs are distance springs between nodes two apart: no stiffness at small
# angles, energy ~ angle^4 at large ones. Matched to the towel's rigidity at a right angle
# (flatten/cloth.py bending_spring_stiffness: 3.2 N/m at 25 x 25) they spring a flipped corner
# open within 0.1 s, and every palm gesture and fold of the operator is gone before the first
# capture (R 1.003); at 1/16 (0.2 N/m) and 1/32 (0.1 N/m) a flipped corner still opens (within
# 1.5 s); at 1/64 (0.05 N/m) it stays flipped (a 30 mm loop) and a pushed ruck keeps about a
# third of its coverage loss. Measured on the towel at 25 x 25, see from_spec. On a 15 x 15
# grid (2.5 cm nodes) the scale holds where the grid resolves the flap: a corner carried 21 cm
# stays at 1/64 and opens at 1/16; a corner carried 14 cm leaves a flap three nodes long on a
# loop 4 cm high that falls either way whatever the bending (it opens at 1/16 to 1/1024 and at
# 1/16384 and 1/65536, stays at 1/4096 and at 0): docs/towel.md, "PyBullet's towel".
FOLD_BENDING_SCALE = 1.0 / 64.0
# Bullet's cloth-table contact breaks away at this many times the friction it slides with, by
# areal density (kg/m2): measured with gravity tilted under a flat 25 x 25 cloth of 0.35 m (1 s
# at each tilt, bisected) at a sliding coefficient of 0.09; 2.70 at 0.26 for 0.40 kg/m2.
# tests/backends/test_pybullet_towel.py measures it again for the towel.
STATIC_GAIN_BY_DENSITY = ((0.15, 3.20), (0.40, 2.82), (1.00, 2.45))
# Bullet's engine limit on a node's depth below the table top before the cloth counts as sunk.
# The towel's own is one thickness (backends/sim/cloth_health.py sink_limit: 3 mm); Bullet's
# sliding contacts let a node through by more while a drag pulls wrinkles (5.0 mm on heavy
# wrinkles, tests/backends/test_pybullet_towel.py), back on the table after it. So a trial
# fails only past this, and the cloth reports the depth it reached (BulletCloth.take_deepest_sink_mm).
BULLET_SINK_LIMIT = 0.01  # m


def bullet_friction(params: BulletClothParams) -> tuple[float, float]:
    """Bullet's (frictionCoeff of the cloth, lateralFriction of the table) that make the cloth
    slide on itself with `params.friction` and on the table with `params.cloth_table_friction`
    (see from_spec)."""
    k_df = math.sqrt(params.friction)
    return k_df, params.cloth_table_friction / k_df


@dataclass(frozen=True)
class BulletClothParams:
    """Bullet's cloth. The physical fields default to the towel's (`from_spec(ClothSpec())`,
    a test keeps them equal); the workcell always builds them with `from_spec`."""

    size_m: float = 0.35  # side of the square cloth
    resolution: int = 25  # nodes per side (40 in SAPIEN; see conf/backend/pybullet.yaml for the speed trade)
    mass_kg: float = 0.40 * 0.35 ** 2  # areal density x size^2
    spring_elastic_stiffness: float = MAX_STABLE_ELASTIC
    spring_bending_stiffness: float = 3.230422944064847 / 64.0
    spring_damping_stiffness: float = 0.1
    friction: float = 0.8  # cloth on cloth, Coulomb (Bullet's frictionCoeff is its square root)
    cloth_table_friction: float = 0.26  # cloth on table, what it slides with (Bullet breaks away at ~2.8x; see from_spec)
    collision_margin: float = 0.003
    use_face_contact: bool = True
    # Bullet's self-collision (CollideFF_DD) blows the towel up in heavy and folds_heavy wrinklings
    # (margin 1.5-5 mm, dt 1/480 s, repulsion 0.05-50, 10-200 solver iterations, damping 0.3:
    # all sank through the table or blew up), so layers pass through each other unless it is on
    use_self_collision: bool = False
    thickness: float = 0.003  # for the visual's and the tests' top surface
    dt: float = 1.0 / 240.0  # cloth time step (1/120 exploded)
    settle_s: float = 0.3  # s the cloth keeps being stepped, at most, after a disturbance
    rest_speed: float = 0.005  # m/s: rms horizontal node speed under which the cloth is at rest
    # (its floor is 1-4 mm/s: nodes creep where layers overlap; vertically every node bobs by
    # g dt^2 a step on the table, so only x, y count) ...
    rest_s: float = 0.025  # ... for this long: then it is frozen before settle_s is up
    still_m: float = 1e-4  # m: a pinching finger that moved less than this sideways since the
    # cloth was last disturbed leaves it frozen (pressing, holding, lifting off)
    # pinch rule (see the module docstring)
    pinch_gap: float = 0.002  # m: ball bottom this close to the table pinches
    pinch_radius: float = 0.02  # m: nodes this close (x, y) to the ball centre are held ...
    pinch_layer: float = 0.004  # m: nodes further apart in height than this are different layers
    finger_friction: float = 1.1  # cloth on the fingertip (static Coulomb; decides the pressed stack)
    # health
    blowup_distance: float = 1.0  # m from the cloth's centre / above the table
    sink_tolerance: float = BULLET_SINK_LIMIT  # m below the table: Bullet's, not the towel's (see there)
    max_stretch_ratio: float = 3.0  # edge length / rest length

    def __post_init__(self) -> None:
        fail = check_numbers(
            self, ints=("resolution",), bools=("use_face_contact", "use_self_collision"),
            positive=("size_m", "mass_kg", "spring_elastic_stiffness", "collision_margin", "thickness", "dt",
                      "pinch_gap", "pinch_radius", "blowup_distance", "sink_tolerance"),
            non_negative=("spring_bending_stiffness", "spring_damping_stiffness", "friction", "cloth_table_friction",
                          "finger_friction", "settle_s", "pinch_layer", "rest_speed", "rest_s", "still_m"))
        if self.resolution < 2:
            fail("resolution", ">= 2")
        if self.resolution > 128:
            fail("resolution", "<= 128 (Bullet's cloth costs ~6 us per node and step)")
        if self.dt > 1.0 / 200.0:
            fail("dt", "<= 1/200 s (Bullet's mass-spring cloth exploded at 1/120 s)")
        if self.max_stretch_ratio <= 1.0:
            fail("max_stretch_ratio", "> 1")

    @property
    def spacing(self) -> float:
        return self.size_m / (self.resolution - 1)

    @classmethod
    def from_spec(cls, spec: ClothSpec, **solver: Any) -> BulletClothParams:
        """Bullet's cloth of a physical ClothSpec; `solver` holds the engine's own settings.
        The mapping, for an n x n grid of spacing h = size / (n - 1):

        - mass = areal density x size^2 (Bullet spreads it over the nodes);
        - friction (bullet3 at 6c888f4, the commit the 3.2.7 wheel was built from, 2025-01-29;
          `bullet_friction` computes it): a cloth-table contact is a face contact
          (btSoftBodyInternals.h CollideSDF_RDF; PyBullet turns on SDF_RD | SDF_RDF | SDF_MDF |
          VF_DD, not the node contacts of SDF_RDN) with the coefficient kDF x getFriction(), the
          soft body's frictionCoeff times the table's lateralFriction; a self-contact
          (CollideFF_DD, the self-collision of a deformable world) uses kDF x kDF, the soft
          body's coefficient squared, not kDF alone. So frictionCoeff = sqrt(cloth on cloth) and
          the table's lateral friction = cloth on table / sqrt(cloth on cloth). Measured with
          gravity tilted under the flat towel: the cloth slides with exactly the product (its
          acceleration gives 0.260 and 0.090 for products of 0.26 and 0.09, whichever way the
          product is split), but it starts to slide only at ~2.8 x the product
          (STATIC_GAIN_BY_DENSITY: btDeformableRigidContactConstraint sticks a contact on the
          dv it accumulated, penetration recovery included). A cloth matched to break away at
          0.26 slides at 0.09, and its sliding contacts let nodes through the table (the
          solver's conjugate-gradient step only holds static contacts): of six heavy and
          folds_heavy wrinklings 3 sank or blew up, of four with the sliding match 1. So the
          coefficients are matched where the cloth slides: the towel slides at 0.26 (0.125 N
          for the whole towel) and breaks away at ~0.7;
        - bending: bending springs join nodes two apart, as XPBD's skip-one constraints, with
          FOLD_BENDING_SCALE (1/64) of the stiffness of flatten/cloth.py bending_spring_stiffness:
          at the full match Bullet's distance springs spring every fold and flip open (see
          FOLD_BENDING_SCALE), so the operator's wrinkles would be gone before the first capture;
        - stretch: a spring per edge would be E_w = stretch_stiffness (see the Warp cloth), but
          Bullet's explicit springs explode above MAX_STABLE_ELASTIC at dt = 1/240 s: the stiffer
          of the two that Bullet can run (a towel here stretches ~100x more under load than a real one);
        - thickness: the collision margin, at least MIN_CONTACT_MARGIN.
        """
        resolution = int(solver.get("resolution", cls.resolution))
        spacing = spec.size_m / max(resolution - 1, 1)
        margin = max(spec.thickness_m, MIN_CONTACT_MARGIN)
        return cls(
            size_m=spec.size_m, mass_kg=spec.mass_kg, thickness=margin, collision_margin=margin,
            friction=spec.friction_cloth, cloth_table_friction=spec.friction_table, finger_friction=spec.friction_finger,
            spring_bending_stiffness=FOLD_BENDING_SCALE * bending_spring_stiffness(spec, spacing),
            spring_elastic_stiffness=min(spec.stretch_stiffness_n_per_m, MAX_STABLE_ELASTIC),
            **solver,
        )
