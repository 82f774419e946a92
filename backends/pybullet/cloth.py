"""The cloth of the PyBullet workcell: Bullet's own mass-spring soft body, in a world of its own.

The cloth world (a `RESET_USE_DEFORMABLE_WORLD` client) holds only the table top, the
cloth and collision-free "hand" bodies: the finger proxy, the operator's grip (pick-lift-drop)
and one palm per hand of a palm gesture (each holds its patch by anchors, which keep the
nodes' offsets in the palm's frame, so moving and turning the palm slides and turns the patch).
A rigid body pressed into a Bullet cloth makes it explode, so nothing rigid touches the
cloth except the table; the finger acts through the pinch rule instead: when the ball
bottom comes within `pinch_gap` of the table, the layers of cloth under the ball that
Coulomb's law on the pressed stack moves with the finger (flatten/cloth.py
pressed_stack_motion: the weakest interface under the finger gives way; for the towel,
cloth on cloth 0.8 > table 0.26, that is the table and every layer moves) are anchored
(`createSoftBodyAnchor`) to the finger proxy, which follows the ball in x, y and never goes
lower than where it pinched (the nodes are not pushed into the table); the anchors are
removed when the ball rises above that height. (The anchors are the press: Bullet's layers
carry only their weight on each other, so without the rule a finger on a fold would drag
the top layer over the one under it.)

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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from backends.sim.cloth_health import HealthLimits, SinkWatch, cloth_fault
from backends.sim_scene import SimSceneConfig
from flatten.cloth import ClothSpec, pressed_stack_motion
from flatten.metrics import top_down_area
from flatten.operators import CrumpleMotion, PalmGesture, grasped_vertices, palm_path
from flatten.timing import CLOTH_STEPS, NoTimer, StageTimer

from ._quiet import connect, p
from .cloth_params import BulletClothParams, bullet_friction

__all__ = ["BulletCloth", "grid_mesh", "write_obj"]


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


@dataclass(frozen=True)
class _StackFrictions:
    """The coefficients of the pressed-stack rule (flatten.cloth.StackFrictions)."""

    friction_table: float
    friction_cloth: float
    friction_finger: float


class BulletCloth:
    """The cloth world. `step(ball)` advances it one `dt` with the finger ball at `ball`
    (centre, m) and velocity; `grab` / `release` are the operator's hands. Its steps run
    inside its `timer` stage CLOTH_STEPS."""

    timer: StageTimer = NoTimer()  # the workcell's set_timer hands a bench's

    def __init__(self, params: BulletClothParams, center_xy=(0.5, 0.0), table_z: float = 0.0,
                 table_x=None, table_y=None, ball_radius: float = 0.0125) -> None:
        """table_x, table_y: the table top's extent (default: the cell's, SimSceneConfig)."""
        self.params = params
        # the coefficients of the pressed-stack rule (all of a ClothSpec it reads)
        self._friction_spec = _StackFrictions(friction_table=params.cloth_table_friction, friction_cloth=params.friction,
                                              friction_finger=params.finger_friction)
        self.center_xy = (float(center_xy[0]), float(center_xy[1]))
        self.table_z = float(table_z)
        cell = SimSceneConfig()
        (x0, x1), (y0, y1) = cell.table_x if table_x is None else table_x, cell.table_y if table_y is None else table_y
        self.table_x: tuple[float, float] = (float(x0), float(x1))
        self.table_y: tuple[float, float] = (float(y0), float(y1))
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
        k_df, table_lateral = bullet_friction(prm)  # (see from_spec)
        c.changeDynamics(self.table, -1, lateralFriction=table_lateral)
        self.body = c.loadSoftBody(
            str(self._obj), basePosition=[self.center_xy[0], self.center_xy[1], self.table_z + prm.thickness / 2],
            scale=1.0, mass=prm.mass_kg, useNeoHookean=0, useMassSpring=1, useBendingSprings=1,
            springElasticStiffness=prm.spring_elastic_stiffness, springDampingStiffness=prm.spring_damping_stiffness,
            springBendingStiffness=prm.spring_bending_stiffness, useSelfCollision=int(prm.use_self_collision),
            frictionCoeff=k_df, useFaceContact=int(prm.use_face_contact),
            collisionMargin=prm.collision_margin)
        if self.body < 0:
            raise RuntimeError(f"Bullet could not load the cloth mesh {self._obj}")
        n_nodes = c.getMeshData(self.body, -1, flags=p.MESH_DATA_SIMULATION_MESH)[0]
        if n_nodes != self.n_vertices:
            raise RuntimeError(f"Bullet's cloth has {n_nodes} nodes, expected {self.n_vertices}")
        # collision-free, massive "hands" that the anchors hold on to (moved by teleport + velocity)
        self.finger = c.createMultiBody(0.1, -1, -1, [0.0, 0.0, 1.0])
        self.hand = c.createMultiBody(0.1, -1, -1, [0.0, 0.0, 1.2])
        self.palms = [c.createMultiBody(0.1, -1, -1, [0.0, 0.0, 1.4 + 0.2 * k]) for k in range(2)]
        self._palm_anchors: list[int] = []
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
        self._sink = SinkWatch(self.table_z, (self.table_x, self.table_y))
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
        self._sink.see(self._x)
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

    def _place(self, body: int, position, velocity, yaw: float = 0.0, yaw_rate: float = 0.0) -> None:
        quat = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
        self.client.resetBasePositionAndOrientation(body, [float(v) for v in position], quat)
        self.client.resetBaseVelocity(body, [float(v) for v in velocity], [0.0, 0.0, float(yaw_rate)])

    @property
    def active(self) -> bool:
        """Whether the cloth is held by a hand or still settling (else it is at rest, and frozen)."""
        return bool(self._grab or self._palm_anchors or self._settle_steps > 0)

    # ------------------------------------------------------------------ the finger
    def step(self, ball: np.ndarray | None = None, ball_velocity: np.ndarray | None = None,
             force: bool = False) -> bool:
        """Advance one dt with the finger ball at `ball` (centre) moving at `ball_velocity`;
        returns whether the cloth was stepped (it is skipped while at rest, unless `force`)."""
        with self.timer.stage(CLOTH_STEPS):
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
            z = np.sort(x[near, 2])[::-1]
            tops = np.concatenate([[z[0]], z[1:][np.diff(z) < -prm.pinch_layer]])  # each layer's top, from above
            motion = pressed_stack_motion(self._friction_spec, layers=len(tops), force_n=1.0)
            if motion.finger_slips:
                return
            m = motion.moving_layers
            floor = tops[m] + 1e-9 if m < len(tops) else z[-1] - 1e-9  # the first layer that stays
            ids = np.flatnonzero(near & (x[:, 2] > floor))
            self._pinch_z = float(ball[2])
            self._pinch_floor = float(floor)  # layers below the moving ones stay free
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
        """Let go of everything the operator's hand and palms hold."""
        self._release(self._grab + self._palm_anchors)
        self._grab = []
        self._palm_anchors = []

    def press_palms(self, groups: list[np.ndarray], centres: np.ndarray) -> None:
        """Put palm k down at `centres[k]` (unturned) holding the nodes `groups[k]`, each at its
        offset from the palm (a node in two groups is held by the first)."""
        if self._palm_anchors:
            raise RuntimeError("the palms already hold the cloth: release() first")
        while len(self.palms) < len(groups):
            self.palms.append(self.client.createMultiBody(0.1, -1, -1, [0.0, 0.0, 1.4 + 0.2 * len(self.palms)]))
        taken = np.zeros(self.n_vertices, bool)
        for palm, ids, centre in zip(self.palms, groups, np.asarray(centres, float)):
            ids = np.asarray(ids, np.int64)
            ids = ids[~taken[ids]]
            taken[ids] = True
            self._place(palm, centre, np.zeros(3))
            self._palm_anchors += [self.client.createSoftBodyAnchor(self.body, int(i), palm, -1) for i in ids]
        self._disturb()

    def move_palms(self, centres: np.ndarray, yaws, velocities: np.ndarray | None = None, yaw_rates=None) -> None:
        """Palm k to `centres[k]`, turned by `yaws[k]` (rad about +z from where it was put down),
        moving at `velocities[k]` and turning at `yaw_rates[k]` (rad/s) over the next step."""
        k = len(centres)
        velocities = np.zeros((k, 3)) if velocities is None else np.asarray(velocities, float)
        yaw_rates = np.zeros(k) if yaw_rates is None else np.asarray(yaw_rates, float)
        for palm, centre, yaw, vel, rate in zip(self.palms, np.asarray(centres, float), yaws, velocities, yaw_rates):
            self._place(palm, centre, vel, float(yaw), float(rate))

    def slide_palms(self, gesture: PalmGesture, motion: CrumpleMotion, settle_s: float) -> None:
        """The operator's palm gesture: each palm's patch (`motion.palm_radius_m`) is anchored
        to a palm body of its own put down at the patch's centre, as the patch lay (its z is
        kept: the palm presses it onto the table); the palms move and turn along `palm_path`
        (position, yaw and their rates every step), the rest of the cloth follows by its own
        physics; then release and settle (`settle_s` at most). A tuck is its push only: a ridge
        laid over by one rigid anchor, or pressed by a rigid sphere collider, blew Bullet's
        cloth up; Bullet's towel keeps its rucks by its own means (docs/towel.md)."""
        dt = self.params.dt
        x = self.positions()
        groups = [grasped_vertices(x, self.grid_shape[0], palm, motion.palm_radius_m, self.params.spacing)
                  for palm in gesture.palms]
        starts = [x[g] for g in groups]
        centres = np.array([s.mean(axis=0) for s in starts])
        yaws = np.zeros(len(groups))
        self.press_palms(groups, centres)
        for targets in palm_path(starts, gesture.palms, motion, dt):
            here = np.array([t.mean(axis=0) for t in targets])
            turned = np.array([palm_yaw(s, t) for s, t in zip(starts, targets)])
            # from where they are, at the rates that bring them to the path's next point in one step
            self.move_palms(centres, yaws, (here - centres) / dt, (turned - yaws) / dt)
            self.step(force=True)
            centres, yaws = here, turned
        self.move_palms(centres, yaws)
        broken = self.health()
        self.release()
        if not broken:
            self.settle(settle_s)

    def settle(self, seconds: float) -> None:
        """Step until the cloth is at rest (`rest_speed` for `rest_s`), `seconds` at most."""
        with self.timer.stage(CLOTH_STEPS):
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

    def take_deepest_sink_mm(self) -> float:
        """How deep (mm) a node went below the table top, where there is table under it, in
        the steps since the last call (or the reset): the figure a trial records per capture
        beside health(), which fails it only past Bullet's BULLET_SINK_LIMIT."""
        return self._sink.take_mm()

    def _check(self) -> str | None:
        prm = self.params
        # (Bullet's table is a box with edges: cloth slid past one hangs, it is not sunk)
        return cloth_fault(self._x, self.center_xy, self.table_z, (self._edge_i, self._edge_j), self._rest_len,
                           HealthLimits(prm.blowup_distance, prm.sink_tolerance, prm.max_stretch_ratio),
                           table_xy=(self.table_x, self.table_y))

    def flat_area(self) -> float:
        return float(self.params.size_m ** 2)

    def coverage_area(self, cell: float = 0.0005) -> float:
        """Area (m^2) of the top-down projection of the cloth (triangles rasterised at `cell`)."""
        return top_down_area(self._x, self._faces, cell)

    def close(self) -> None:
        try:
            self.client.disconnect()
        except p.error:  # already disconnected
            pass
        self._tmp.cleanup()


def palm_yaw(start: np.ndarray, target: np.ndarray) -> float:
    """The turn about +z (rad) that takes the patch `start` ((k, 3)) to `target` about their
    centres (2-D Procrustes; 0 for a single node)."""
    a = start[:, :2] - start[:, :2].mean(axis=0)
    b = target[:, :2] - target[:, :2].mean(axis=0)
    return float(math.atan2(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), np.sum(a * b)))


def bench_cloth(seconds: float = 2.0, resolution: int = 25, params: BulletClothParams | None = None) -> dict:
    """The cloth alone, pinched and dragged at 5 cm/s (every step simulated); `params`
    (default: the defaults at `resolution`)."""
    cloth = BulletCloth(params or BulletClothParams.from_spec(ClothSpec(), resolution=resolution))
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
