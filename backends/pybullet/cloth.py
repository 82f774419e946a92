"""The cloth of the PyBullet workcell: Bullet's own mass-spring soft body, in a world of its own.

The cloth world (a `RESET_USE_DEFORMABLE_WORLD` client) holds only the table top, the
cloth and two collision-free "hand" bodies: the finger proxy and the operator's grip.
A rigid body pressed into a Bullet cloth makes it explode, so nothing rigid touches the
cloth except the table; the finger acts through the pinch rule instead: when the ball
bottom comes within `pinch_gap` of the table, the top layer of cloth nodes under the
ball is anchored (`createSoftBodyAnchor`) to the finger proxy, which follows the ball in
x, y and never goes lower than where it pinched (the nodes are not pushed into the table);
the anchors are removed when the ball rises above that height.

Why a world of its own: Bullet's cloth costs ~20 ms per step at 25x25 here (its implicit
spring damping is a conjugate-residual solve of ~80-130 iterations over every link; ~5 s
wall per simulated second), and only the finger and the operator's hand move a cloth that
nothing else touches. So the cloth is stepped only while something moves it: while the
operator's hand holds it, and from a disturbance (a release, a pinching finger that moved
`still_m` sideways, new anchors) until it is at rest again (rms horizontal node speed
under `rest_speed` for `rest_s`) or `settle_s` has passed. Otherwise it is frozen: the
arm's free-space motions, and a finger that presses or holds still, cost nothing on the
cloth side (a pinch by a finger that holds still moves the nodes ~0.02 mm in 0.3 s).

Conventions: metres, seconds, z up, the table top is the plane z = table_z (the robot base
frame is Bullet's world frame).
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from flatten.cloth_health import HealthLimits, cloth_fault

from ._quiet import connect, p

__all__ = ["BulletCloth", "BulletClothParams", "grid_mesh", "write_obj"]


@dataclass(frozen=True)
class BulletClothParams:
    size_m: float = 0.35  # side of the square cloth
    resolution: int = 25  # nodes per side (40 in SAPIEN; see conf/backend/pybullet.yaml for the speed trade)
    mass_kg: float = 0.1
    # Bullet mass-spring, checked stable at dt = 1/240 (stiffer settings exploded)
    spring_elastic_stiffness: float = 40.0
    spring_bending_stiffness: float = 0.2  # 2 (DESIGN.md) springs a folded flap back open
    spring_damping_stiffness: float = 0.1
    friction: float = 0.8  # cloth-table Coulomb friction (Bullet's soft-body frictionCoeff)
    collision_margin: float = 0.003
    use_face_contact: bool = True
    use_self_collision: bool = False  # costly; folds then pass through each other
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
    pinch_layer: float = 0.004  # m: ... if within this of the highest of them (the top layer)
    # health
    blowup_distance: float = 1.0  # m from the cloth's centre / above the table
    sink_tolerance: float = 0.01  # m below the table
    max_stretch_ratio: float = 3.0  # edge length / rest length

    def __post_init__(self) -> None:
        def fail(name: str, rule: str) -> None:
            raise ValueError(f"BulletClothParams.{name} must be {rule}, got {getattr(self, name)!r}")

        for f in fields(self):
            val = getattr(self, f.name)
            if f.name in ("use_face_contact", "use_self_collision"):
                if not isinstance(val, bool):
                    fail(f.name, "true or false")
                continue
            if f.name == "resolution":
                if isinstance(val, bool) or not isinstance(val, (int, np.integer)):
                    fail(f.name, "an int")
                continue
            if isinstance(val, bool) or not isinstance(val, (int, float, np.floating, np.integer)):
                fail(f.name, "a number")
            if not math.isfinite(float(val)):
                fail(f.name, "finite")
        if self.resolution < 2:
            fail("resolution", ">= 2")
        if self.resolution > 128:
            fail("resolution", "<= 128 (Bullet's cloth costs ~6 us per node and step)")
        for name in ("size_m", "mass_kg", "spring_elastic_stiffness", "collision_margin", "thickness", "dt",
                     "pinch_gap", "pinch_radius", "blowup_distance", "sink_tolerance"):
            if getattr(self, name) <= 0:
                fail(name, "> 0")
        for name in ("spring_bending_stiffness", "spring_damping_stiffness", "friction", "settle_s", "pinch_layer",
                     "rest_speed", "rest_s", "still_m"):
            if getattr(self, name) < 0:
                fail(name, ">= 0")
        if self.dt > 1.0 / 200.0:
            fail("dt", "<= 1/200 s (Bullet's mass-spring cloth exploded at 1/120 s)")
        if self.max_stretch_ratio <= 1.0:
            fail("max_stretch_ratio", "> 1")

    @property
    def spacing(self) -> float:
        return self.size_m / (self.resolution - 1)


def grid_mesh(n: int, size: float) -> tuple[np.ndarray, np.ndarray]:
    """(n*n, 3) vertices centred on the origin, rows along y, columns along x, and the
    (2 (n-1)^2, 3) triangles (counter-clockwise seen from +z)."""
    xs = np.arange(n) * (size / (n - 1)) - size / 2
    gx, gy = np.meshgrid(xs, xs)
    v = np.stack([gx.ravel(), gy.ravel(), np.zeros(n * n)], 1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return v, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int32)


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    lines = [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


class BulletCloth:
    """The cloth world. `step(ball)` advances it one `dt` with the finger ball at `ball`
    (centre, m) and velocity; `grab` / `release` are the operator's hands."""

    def __init__(self, params: BulletClothParams, center_xy=(0.5, 0.0), table_z: float = 0.0,
                 table_x=(0.15, 0.95), table_y=(-0.5, 0.5), ball_radius: float = 0.0125) -> None:
        self.params = params
        self.center_xy = (float(center_xy[0]), float(center_xy[1]))
        self.table_z = float(table_z)
        self.table_x, self.table_y = tuple(table_x), tuple(table_y)
        self.ball_radius = float(ball_radius)
        n = params.resolution
        self.grid_shape = (n, n)
        self.n_vertices = n * n
        verts, self._faces = grid_mesh(n, params.size_m)
        self._faces.setflags(write=False)
        self._tmp = tempfile.TemporaryDirectory(prefix="flatten-bullet-cloth-")
        self._obj = Path(self._tmp.name) / f"cloth_{n}x{n}.obj"
        write_obj(self._obj, verts, self._faces)
        edges = np.concatenate([self._faces[:, [0, 1]], self._faces[:, [1, 2]], self._faces[:, [2, 0]]])
        edges = np.unique(np.sort(edges, axis=1), axis=0)
        self._edge_i, self._edge_j = edges[:, 0], edges[:, 1]
        self._rest_len = np.linalg.norm(verts[self._edge_i] - verts[self._edge_j], axis=1)
        self.client = connect()
        self.time = 0.0
        self.steps = 0
        self.reset_flat()

    # ------------------------------------------------------------------ world
    def reset_flat(self) -> None:
        """Rebuild the cloth world with the cloth lying flat (and nothing held)."""
        c, prm = self.client, self.params
        c.resetSimulation(p.RESET_USE_DEFORMABLE_WORLD)
        c.setGravity(0, 0, -9.81)
        c.setTimeStep(prm.dt)
        c.setPhysicsEngineParameter(deterministicOverlappingPairs=1)
        x0, x1 = self.table_x
        y0, y1 = self.table_y
        half = [(x1 - x0) / 2, (y1 - y0) / 2, 0.05]
        self.table = c.createMultiBody(0, c.createCollisionShape(p.GEOM_BOX, halfExtents=half), -1,
                                       [(x0 + x1) / 2, (y0 + y1) / 2, self.table_z - half[2]])
        c.changeDynamics(self.table, -1, lateralFriction=1.0)
        self.body = c.loadSoftBody(
            str(self._obj), basePosition=[self.center_xy[0], self.center_xy[1], self.table_z + prm.thickness / 2],
            scale=1.0, mass=prm.mass_kg, useNeoHookean=0, useMassSpring=1, useBendingSprings=1,
            springElasticStiffness=prm.spring_elastic_stiffness, springDampingStiffness=prm.spring_damping_stiffness,
            springBendingStiffness=prm.spring_bending_stiffness, useSelfCollision=int(prm.use_self_collision),
            frictionCoeff=prm.friction, useFaceContact=int(prm.use_face_contact),
            collisionMargin=prm.collision_margin)
        if self.body < 0:
            raise RuntimeError(f"Bullet could not load the cloth mesh {self._obj}")
        n_nodes = c.getMeshData(self.body, -1, flags=p.MESH_DATA_SIMULATION_MESH)[0]
        if n_nodes != self.n_vertices:
            raise RuntimeError(f"Bullet's cloth has {n_nodes} nodes, expected {self.n_vertices}")
        # collision-free, massive "hands" that the anchors hold on to (moved by teleport + velocity)
        self.finger = c.createMultiBody(0.1, -1, -1, [0.0, 0.0, 1.0])
        self.hand = c.createMultiBody(0.1, -1, -1, [0.0, 0.0, 1.2])
        self._x = self._read()
        self._pinch: list[int] = []
        self.pinched_nodes = np.zeros(0, np.int64)
        self._pinch_z = 0.0
        self._pinch_floor = 0.0
        self._grab: list[int] = []
        self._still_xy = np.zeros(2)  # where the pinching finger last disturbed the cloth
        self._settle_steps = 0  # steps left to settle after the last disturbance
        self._rest_steps = 0  # consecutive steps at rest
        self._fault: str | None = None
        # let the sheet come to rest on the table
        for _ in range(round(0.1 / prm.dt)):
            self._step_world()
        self._settle_steps = 0
        self.time = 0.0

    def _read(self) -> np.ndarray:
        return np.asarray(self.client.getMeshData(self.body, -1, flags=p.MESH_DATA_SIMULATION_MESH)[1], float)

    def _step_world(self) -> None:
        prm = self.params
        x0 = self._x
        self.client.stepSimulation()
        self.time += prm.dt
        self.steps += 1
        self._x = self._read()
        self._fault = None
        dxy = self._x[:, :2] - x0[:, :2]
        at_rest = float(np.sqrt(np.mean(np.sum(dxy * dxy, axis=1)))) < prm.rest_speed * prm.dt
        self._rest_steps = self._rest_steps + 1 if at_rest else 0
        self._settle_steps -= 1  # (while the hand holds the cloth it is stepped anyway)
        if self._rest_steps >= max(1, round(prm.rest_s / prm.dt)):
            self._settle_steps = 0

    def _disturb(self) -> None:
        """Something moved the cloth: step it until it is at rest again (settle_s at most)."""
        self._settle_steps = max(1, math.ceil(self.params.settle_s / self.params.dt - 1e-9))
        self._rest_steps = 0

    def _place(self, body: int, position, velocity) -> None:
        self.client.resetBasePositionAndOrientation(body, [float(v) for v in position], [0, 0, 0, 1])
        self.client.resetBaseVelocity(body, [float(v) for v in velocity], [0.0, 0.0, 0.0])

    @property
    def active(self) -> bool:
        """Whether the cloth is held by the hand or still settling (else it is at rest, and frozen)."""
        return bool(self._grab or self._settle_steps > 0)

    # ------------------------------------------------------------------ the finger
    def step(self, ball: np.ndarray | None = None, ball_velocity: np.ndarray | None = None,
             force: bool = False) -> bool:
        """Advance one dt with the finger ball at `ball` (centre) moving at `ball_velocity`;
        returns whether the cloth was stepped (it is skipped while at rest, unless `force`)."""
        if ball is not None:
            self._update_pinch(np.asarray(ball, float), np.zeros(3) if ball_velocity is None
                               else np.asarray(ball_velocity, float))
        if not (force or self.active):
            return False
        self._step_world()
        return True

    def _update_pinch(self, ball: np.ndarray, velocity: np.ndarray) -> None:
        prm = self.params
        gap = ball[2] - self.ball_radius - self.table_z
        if not self._pinch:
            if gap > prm.pinch_gap:
                return
            x = self._x
            near = np.hypot(x[:, 0] - ball[0], x[:, 1] - ball[1]) <= prm.pinch_radius
            near &= x[:, 2] < ball[2]
            if not near.any():
                return
            top = x[near, 2].max()
            ids = np.flatnonzero(near & (x[:, 2] >= top - prm.pinch_layer))
            self._pinch_z = float(ball[2])
            self._pinch_floor = float(top - prm.pinch_layer)  # layers below stay free (folds)
            self._place(self.finger, ball, np.zeros(3))
            self._pinch = [self.client.createSoftBodyAnchor(self.body, int(i), self.finger, -1) for i in ids]
            self.pinched_nodes = ids
            self._still_xy = ball[:2].copy()  # anchors hold the nodes where they are: no disturbance
            return
        if ball[2] > self._pinch_z + 1e-4:
            self._release(self._pinch)
            self._pinch = []
            return
        # cloth bunched up against the finger sticks to it too (nothing rigid pushes the
        # cloth here, so without this a crease would fold over and through the ball)
        x = self._x
        near = np.hypot(x[:, 0] - ball[0], x[:, 1] - ball[1]) <= prm.pinch_radius
        near &= (x[:, 2] < ball[2] + self.ball_radius) & (x[:, 2] >= self._pinch_floor)
        near[self.pinched_nodes] = False
        if near.any():
            new = np.flatnonzero(near)
            self._pinch += [self.client.createSoftBodyAnchor(self.body, int(i), self.finger, -1) for i in new]
            self.pinched_nodes = np.concatenate([self.pinched_nodes, new])
            self._disturb()
        if np.hypot(*(ball[:2] - self._still_xy)) > prm.still_m:
            self._still_xy = ball[:2].copy()
            self._disturb()
        pos = np.array([ball[0], ball[1], self._pinch_z])
        self._place(self.finger, pos, [velocity[0], velocity[1], 0.0])

    def _release(self, anchors: list[int]) -> None:
        for a in anchors:
            self.client.removeConstraint(a)
        self._disturb()

    @property
    def pinched(self) -> bool:
        return bool(self._pinch)

    # ------------------------------------------------------------------ the operator's hand
    def grab(self, ids: np.ndarray, position: np.ndarray, velocity=(0.0, 0.0, 0.0)) -> None:
        """Hold nodes `ids` to the hand and put the hand at `position` (the nodes keep their
        offsets from where the hand was when they were first grabbed)."""
        if not self._grab:
            self._place(self.hand, position, np.zeros(3))
            self._grab = [self.client.createSoftBodyAnchor(self.body, int(i), self.hand, -1) for i in ids]
        else:
            self._place(self.hand, position, velocity)

    def release(self) -> None:
        self._release(self._grab)
        self._grab = []

    def settle(self, seconds: float) -> None:
        """Step until the cloth is at rest (`rest_speed` for `rest_s`), `seconds` at most."""
        self._settle_steps = max(0, math.ceil(seconds / self.params.dt - 1e-9))
        self._rest_steps = 0
        while self._settle_steps > 0:
            self._step_world()
        self._settle_steps = 0

    # ------------------------------------------------------------------ state
    def positions(self) -> np.ndarray:
        return self._x.copy()

    def rest_positions(self) -> np.ndarray:
        """The flat cloth of reset_flat, on the table (vertex order as positions())."""
        verts, _ = grid_mesh(self.params.resolution, self.params.size_m)
        return verts + np.array([*self.center_xy, self.table_z])

    def faces(self) -> np.ndarray:
        return self._faces

    def set_positions(self, positions: np.ndarray) -> None:
        """Overwrite the node positions (tests use it to break the cloth on purpose)."""
        x = np.asarray(positions, float).reshape(self.n_vertices, 3)
        # (3.2.7's resetMeshData takes no flags argument next to physicsClientId)
        self.client.resetMeshData(self.body, vertices=[[float(a) for a in row] for row in x])
        self._x = x.copy()
        self._fault = None

    def health(self) -> str | None:
        if self._fault is None:
            self._fault = self._check()
        return self._fault

    def _check(self) -> str | None:
        prm = self.params
        return cloth_fault(self._x, self.center_xy, self.table_z, (self._edge_i, self._edge_j), self._rest_len,
                           HealthLimits(prm.blowup_distance, prm.sink_tolerance, prm.max_stretch_ratio))

    def flat_area(self) -> float:
        return float(self.params.size_m ** 2)

    def coverage_area(self, cell: float = 0.0005) -> float:
        """Area (m^2) of the top-down projection of the cloth (triangles rasterised at `cell`)."""
        import cv2

        x = self._x
        if not np.isfinite(x).all():
            return float("nan")
        lo = x[:, :2].min(axis=0) - cell
        hi = x[:, :2].max(axis=0) + cell
        cell = max(cell, float((hi - lo).max()) / 4096)
        nx, ny = (np.ceil((hi - lo) / cell).astype(int) + 1).tolist()
        mask = np.zeros((ny, nx), np.uint8)
        pts = np.round((x[:, :2] - lo) / cell * 16).astype(np.int32)  # 4 fractional bits
        cv2.fillPoly(mask, list(pts[self._faces]), 1, lineType=cv2.LINE_8, shift=4)
        return float(mask.sum()) * cell * cell

    def close(self) -> None:
        try:
            self.client.disconnect()
        except p.error:  # already disconnected
            pass
        self._tmp.cleanup()


def bench_cloth(seconds: float = 2.0, resolution: int = 25, params: BulletClothParams | None = None) -> dict:
    """The cloth alone, pinched and dragged at 5 cm/s (every step simulated); `params`
    (default: the defaults at `resolution`)."""
    cloth = BulletCloth(params or BulletClothParams(resolution=resolution))
    r = cloth.ball_radius
    ball = np.array([0.5 - 0.1, 0.0, r + 0.001])
    vel = np.array([0.05, 0.0, 0.0])
    steps = max(1, round(seconds / cloth.params.dt))
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        cloth.step(ball, vel, force=True)
        ball = ball + vel * cloth.params.dt
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sim = steps * cloth.params.dt
    health = cloth.health()
    cloth.close()
    return {"resolution": cloth.params.resolution, "sim_seconds": round(sim, 3), "wall_seconds": round(wall, 3),
            "sim_seconds_per_wall_second": round(sim / wall, 4), "cpu_seconds_per_sim_second": round(cpu / sim, 3),
            "health": health}
