"""The MJCF of a MuJoCo 4.0 flex towel on a table, built from the physical ClothSpec."""

from __future__ import annotations

import math
from dataclasses import dataclass

from flatten.cloth import ClothSpec

BALL_RADIUS = 0.0125  # m, backends/panda/robot_model.py BALL_RADIUS (not imported: that pulls in the robot)


@dataclass(frozen=True)
class Referee:
    """Engine settings (not the cloth's): grid, step and contact softness."""

    n: int = 15  # nodes a side
    dt: float = 0.002  # s
    flex_radius: float = 0.0015  # m, half the towel's 3 mm thickness: the collision skin
    # Contact softness, from contact_probe.txt in experiments/paper-study/towel/referee/. MuJoCo
    # scales a contact's stiffness by the effective mass it acts on (a towel node: 0.2 g), so the
    # defaults (solref 0.02 s, solimp 0.9-0.95) let a 4 N ball sink through the cloth to the table.
    # A 4 ms time constant (the 2 dt floor) and an impedance of 0.99-0.999 hold it on top.
    solref: str = "0.004 1"  # contact time constant (>= 2 dt) and damping ratio
    solimp: str = "0.99 0.999 0.001"  # impedance: how hard a contact is at rest
    condim: int = 3
    # Soft friction creeps at a speed ~ R f / b; with pyramidal cones the pressed ball slid 31 %
    # of an 8 cm drag that Coulomb says it holds. Elliptic cones with impratio 100 (friction
    # 100x harder than the normal) cut it to 1 %.
    cone: str = "elliptic"
    impratio: float = 100.0
    poisson: float = 0.0  # isotropic shell: shear = E t / 2, not the towel's (see shell_constants)
    damping: float = 0.0  # Rayleigh damping of the elasticity (s)
    tolerance: float = 1e-8
    iterations: int = 100
    # Bending plasticity (MuJoCo 4.0's `elasticity yield`, a return mapping of each hinge's angle)
    # from the spec's yield curvature, where the spec has one; off by default: the checks here
    # are of the elastic towel.
    plastic: bool = False
    selfcollide: str = "auto"


TOWEL = ClothSpec()  # conf/cloth/towel.yaml
DEFAULT = Referee()


def shell_constants(spec: ClothSpec, poisson: float) -> tuple[float, float]:
    """(young, thickness) of MuJoCo's isotropic shell with the towel's stretch stiffness E t and its
    flexural rigidity D = E t^3 / (12 (1 - nu^2)) = w c^3 (MuJoCo 4.0 normalises its discrete-shell
    bending so that a cylinder of curvature k stores D k^2 / 2 per area; doc/XMLreference.rst,
    flex/elasticity). Two unknowns, two equations: t^2 = 12 (1 - nu^2) D / (E t)."""
    et = spec.stretch_stiffness_n_per_m
    t = math.sqrt(12.0 * (1.0 - poisson ** 2) * spec.flexural_rigidity_nm / et)
    return et / t, t


def towel_xml(spec: ClothSpec = TOWEL, ref: Referee = DEFAULT, *, count: tuple[int, int] | None = None,
              spacing: float | None = None, pos: tuple[float, float, float] | None = None, pins: tuple[int, ...] = (),
              finger_xyz: tuple[float, float, float] | None = (0.0, 0.0, 0.05), finger_mass: float = 0.05,
              kp: float = 2000.0, press_n: float = 4.0, table: bool = True) -> str:
    """MJCF of a flex grid of the cloth (by default the whole towel, spec.size_m square, centred on
    the origin, lying on the table z = 0) and, unless finger_xyz is None, the fingertip ball at
    finger_xyz on x, y, z slides. The ball is a body driven by position servos, not a mocap body
    (whose contacts carried 0.02 N in an earlier probe): x and y follow their targets; z's force is
    clipped to press_n downwards, so with its target below the table the ball presses with press_n.
    It is gravity-compensated, so press_n is all it presses with.

    Friction: MuJoCo takes the coefficients of the geom of higher `priority`, the element-wise
    maximum at equal priority (doc/modeling.rst, Contact parameters). The table and the ball have
    priority 1 and the cloth 0, so cloth-table contacts get friction_table, cloth-ball contacts
    friction_finger, and cloth-cloth (self) contacts the cloth's own friction_cloth. solref and
    solimp follow the same priority (equal here anyway)."""
    young, thick = shell_constants(spec, ref.poisson)
    # MuJoCo bounds a hinge's outer-fiber strain (t / 2) |dk| by its yield strain: k_y t / 2
    k_y = getattr(spec, "bending_yield_curvature_per_m", 0.0) if ref.plastic else 0.0
    yield_strain = k_y * thick / 2
    nx, ny = count if count is not None else (ref.n, ref.n)
    h = spacing if spacing is not None else spec.size_m / (ref.n - 1)
    x0, y0, z0 = pos if pos is not None else (0.0, 0.0, ref.flex_radius)
    contact = f'condim="{ref.condim}" solref="{ref.solref}" solimp="{ref.solimp}"'
    table_geom = (f'<geom name="table" type="plane" size="2 2 0.01" priority="1" '
                  f'friction="{spec.friction_table} 0.005 0.0001" {contact}/>') if table else ""
    pin = f'<pin id="{" ".join(str(i) for i in pins)}"/>' if pins else ""
    finger, actuators = "", ""
    if finger_xyz is not None:
        fx, fy, fz = finger_xyz
        kv = 6.0 * math.sqrt(kp * finger_mass)  # overdamped servo: the ball does not bounce on the cloth
        finger = f"""
    <body name="finger" pos="{fx} {fy} {fz}" gravcomp="1">
      <joint name="fx" type="slide" axis="1 0 0"/>
      <joint name="fy" type="slide" axis="0 1 0"/>
      <joint name="fz" type="slide" axis="0 0 1"/>
      <geom name="ball" type="sphere" size="{BALL_RADIUS}" mass="{finger_mass}" priority="1"
            friction="{spec.friction_finger} 0.005 0.0001" {contact}/>
    </body>"""
        actuators = f"""
  <actuator>
    <position name="ax" joint="fx" kp="{kp}" kv="{kv}"/>
    <position name="ay" joint="fy" kp="{kp}" kv="{kv}"/>
    <position name="az" joint="fz" kp="{kp}" kv="{kv}" forcelimited="true" forcerange="{-press_n} 50"/>
  </actuator>"""
    # flexcomp gives every point the same mass; Towel re-lumps it by area (edges and corners).
    mass = spec.areal_density_kg_m2 * (nx - 1) * (ny - 1) * h * h
    return f"""
<mujoco model="referee towel">
  <option timestep="{ref.dt}" integrator="discrete" solver="Newton" tolerance="{ref.tolerance}"
          iterations="{ref.iterations}" cone="{ref.cone}" impratio="{ref.impratio}"/>
  <worldbody>
    {table_geom}{finger}
    <flexcomp name="towel" type="grid" dim="2" count="{nx} {ny} 1" spacing="{h} {h} {h}" pos="{x0} {y0} {z0}"
              radius="{ref.flex_radius}" mass="{mass}">
      {pin}
      <elasticity young="{young}" poisson="{ref.poisson}" thickness="{thick}" damping="{ref.damping}" elastic2d="both"
                  yield="0 {yield_strain}"/>
      <contact friction="{spec.friction_cloth} 0.005 0.0001" {contact} selfcollide="{ref.selfcollide}"/>
    </flexcomp>
  </worldbody>{actuators}
</mujoco>
"""
