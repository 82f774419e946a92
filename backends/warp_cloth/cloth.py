"""WarpCloth: the cloth's state on a Warp device, one `step(dt, finger)` as substeps of the
kernels in `kernels.py` and `constraints.py` (captured as a graph and replayed), the operator's
hands, health. Each step runs inside the cloth's `timer` stage CLOTH_STEPS."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from backends.sim.cloth_health import HealthLimits, SinkWatch, cloth_fault
from flatten.timing import CLOTH_STEPS, NoTimer, StageTimer

from . import constraints as constraints_module
from . import kernels as kernels_module
from .constraints import bend_plastic, hinge_axes, hold_hinge, slide_anchor, solve_distance, solve_hinge
from .device import resolve_device
from .grid import grid_constraints, grid_edges, grid_faces, lumped_masses, rest_grid
from .kernels import (
    ANCHOR_TAUT,
    LOAD_UNIT,
    SUPPORTS,
    TETHER_SLACK,
    collide,
    find_supports,
    friction_velocity,
    grip_state,
    pinch_candidates,
    pinch_tethers,
    predict,
    rasterize,
    roll_pinch_count,
    taut_edges,
)
from .params import ClothParams, Finger

__all__ = ["WarpCloth"]


class WarpCloth:
    timer: StageTimer = NoTimer()  # the workcell's set_timer hands a bench's

    def __init__(self, params: ClothParams | None = None, center_xy=(0.0, 0.0), table_z: float = 0.0,
                 device: str = "cpu"):
        params = ClothParams() if params is None else params
        if not isinstance(params, ClothParams):
            raise TypeError(f"params must be a ClothParams, got {type(params).__name__}")
        center_xy = np.asarray(center_xy, dtype=np.float64).reshape(2)
        if not (np.all(np.isfinite(center_xy)) and math.isfinite(table_z)):
            raise ValueError(f"center_xy and table_z must be finite, got {center_xy}, {table_z}")
        self.params = params
        self.center_xy = center_xy
        self.table_z = float(table_z)
        self._sink = SinkWatch(self.table_z)
        self.device = resolve_device(device)
        n = params.resolution
        self.grid_shape = (n, n)
        self.n_vertices = n * n
        self._rest, texture = rest_grid(params, center_xy, self.table_z)
        self._faces = grid_faces(n)
        mass = lumped_masses(params)
        constraints = self._order_constraints()
        self._edge_i, self._edge_j = grid_edges(n)
        self._max_substeps = 0
        with wp.ScopedDevice(self.device):
            self._allocate_vertices(mass)
            self._allocate_constraints(*constraints)
            self._allocate_finger()
            self._allocate_layers(texture)
        self._grabbed_any = False
        self._ball_c: wp.array | None = None  # (max substeps,) trajectory of the ball centre, grown on demand
        self._graphs: dict[int, wp.Graph] = {}
        self._fault: str | None = None
        self.sim_time = 0.0

    # ------------------------------------------------------------------ construction
    def _order_constraints(self) -> tuple[np.ndarray, ...]:
        """The grid's constraints (ci, cj, cm, rest, compliance, compression compliance) and
        the sweeps that solve them: the distance ones in `_sweeps`, the hinges in
        `_hinge_sweeps` (the bending constraints come last: see grid_constraints)."""
        n = self.params.resolution
        ci, cj, cm, rest, comp, comp_c, self._colours = grid_constraints(n, self.params.spacing, self.params)
        self._bend_count = 2 * n * (n - 2) if n >= 3 else 0
        self._bend_offset = len(ci) - self._bend_count
        self._hinges = self.params.bending == "hinges" and self._bend_count > 0
        # On the CPU a launch runs its threads one after another, so the colours in order in
        # one launch are the same Gauss-Seidel sweep as one launch a colour, bit for bit, with
        # a twelfth of the launches (measured no faster at 40 x 40: the kernels' work dominates).
        distance_end = self._bend_offset if self._hinges else len(ci)
        if self.device == "cpu":
            self._sweeps = [(0, distance_end)]
            self._hinge_sweeps = [(self._bend_offset, self._bend_count)] if self._hinges else []
        else:
            self._sweeps = [c for c in self._colours if c[0] < distance_end]
            self._hinge_sweeps = [c for c in self._colours if c[0] >= distance_end]
        return ci, cj, cm, rest, comp, comp_c

    def _allocate_vertices(self, mass: np.ndarray) -> None:
        """Each vertex's state on the device: position (at rest), velocity, inverse mass, the
        solver's weights, pinch and grab flags, the depths of its contacts."""
        n_v = self.n_vertices
        self._x: wp.array = wp.array(self._rest, dtype=wp.vec3)
        self._v = wp.zeros(n_v, dtype=wp.vec3)
        self._x_prev = wp.zeros(n_v, dtype=wp.vec3)
        self._inv_m: wp.array = wp.array((1.0 / mass).astype(np.float32), dtype=float)
        self._w = wp.zeros(n_v, dtype=float)
        self._pinched = wp.zeros(n_v, dtype=int)
        self._grabbed = wp.zeros(n_v, dtype=int)
        self._grab_target = wp.zeros(n_v, dtype=wp.vec3)
        self._depth_table = wp.zeros(n_v, dtype=float)
        self._depth_ball = wp.zeros(n_v, dtype=float)
        self._depth_self = wp.zeros(n_v, dtype=float)

    def _allocate_constraints(self, ci: np.ndarray, cj: np.ndarray, cm: np.ndarray, rest: np.ndarray,
                              comp: np.ndarray, comp_c: np.ndarray) -> None:
        """The constraints on the device with their multipliers, the hinges' anchors and normals,
        and the triangles."""
        self._ci: wp.array = wp.array(ci, dtype=int)
        self._cj: wp.array = wp.array(cj, dtype=int)
        self._cm: wp.array = wp.array(cm, dtype=int)
        self._crest: wp.array = wp.array(rest, dtype=float)
        self._crest_flat: wp.array = wp.array(rest, dtype=float)
        self._ccomp: wp.array = wp.array(comp, dtype=float)
        self._ccomp_c: wp.array = wp.array(comp_c, dtype=float)
        self._lam = wp.zeros(len(ci), dtype=float)
        self._lam_hold = wp.zeros(len(ci), dtype=float)
        self._bend_anchor = wp.zeros(len(ci), dtype=float)  # each hinge's hysteresis anchor (slide_anchor)
        self._axis = wp.zeros(2 * self.n_vertices, dtype=wp.vec3)  # the hinges' axes (hinge_axes)
        if self._hinges:
            # each hinge at rest in its bend over the weave's relief: straight ones would lift
            # the relief's low vertices off the table, and the table's friction with them
            self._measure_bends(self._crest_flat)
            wp.copy(self._crest, self._crest_flat)
        self._faces_wp: wp.array = wp.array(self._faces, dtype=int)

    def _allocate_finger(self) -> None:
        """The finger's inputs of a step (filled per step, so that a captured graph stays valid)
        and the state of its pinch and grip."""
        p = self.params
        self._ball_v = wp.zeros(1, dtype=wp.vec3)
        self._ball_r = wp.ones(1, dtype=float)
        self._ball_on = wp.zeros(1, dtype=int)
        self._sub_dt = wp.full(1, p.substep_dt, dtype=float)
        self._pin_count = wp.zeros(2, dtype=int)  # [previous substep, this substep]
        self._cand_top = wp.full(1, -1.0e9, dtype=float)
        self._resist = wp.zeros(4, dtype=int)  # uN x, y of friction on the dragged cloth [previous, this substep]
        self._grip_mu = wp.zeros(1, dtype=float)  # friction under the gripped patch
        self._grip_top = wp.zeros(1, dtype=float)  # height above the table of the gripped layer
        self._anchored = wp.zeros(self.n_vertices, dtype=int)  # 1: a lower layer held on the table by the finger
        self._finger_force = wp.full(1, p.finger_force, dtype=float)
        self._slipped = wp.zeros(1, dtype=int)  # 1: the finger slipped off its patch until it lifts

    def _allocate_layers(self, texture: np.ndarray) -> None:
        """The layers' search (supports, loads, the hash grid), the tethers, and the rest state
        and relief the contacts read."""
        p, n_v, h = self.params, self.n_vertices, self.params.spacing
        self._supports = wp.full((n_v, SUPPORTS), -1, dtype=int)
        self._covered = wp.zeros(n_v, dtype=int)  # weight of the layers on this vertex, LOAD_UNIT each
        self._load_prev = wp.zeros(n_v, dtype=int)
        self._taut = wp.zeros(n_v, dtype=int)  # 1: an edge of this vertex is pulled taut
        self._tether_to = wp.full(n_v, -1, dtype=int)
        self._tether_len = wp.zeros(n_v, dtype=float)
        self._pin_tether_to = wp.full(n_v, -1, dtype=int)
        self._pin_tether_len = wp.zeros(n_v, dtype=float)
        self._rest_wp: wp.array = wp.array(self._rest, dtype=wp.vec3)
        self._texture: wp.array = wp.array(texture, dtype=float)
        # a lower layer must be found under every upper vertex, wherever it sits in a cell
        self._support_radius = 0.75 * h
        self._support_reach = math.hypot(self._support_radius, 2.0 * p.self_collision_distance)
        self._hash = wp.HashGrid(64, 64, 16) if p.self_collision_distance > 0 else None

    # ------------------------------------------------------------------ state
    def _anchor_bends(self) -> None:
        """Anchor every hinge's hysteresis at the bend it has now: the yarns' friction holds
        the shape the cloth is given."""
        if self._hinges:
            self._measure_bends(self._bend_anchor)

    def _measure_bends(self, out: wp.array) -> None:
        """Every hinge's bend now, into `out` (at the hinges' offsets)."""
        wp.launch(hinge_axes, self.n_vertices, inputs=[self._x, self._axis, self.params.resolution],
                  device=self.device)
        wp.launch(slide_anchor, self._bend_count, inputs=[self._x, self._axis, self._ci, self._cj, self._cm,
                                                          out, 0.0, self.params.spacing, self._bend_offset],
                  device=self.device)

    def reset_flat(self) -> None:
        """Flat, at rest, on the table, nothing grabbed or pinched."""
        self._x.assign(self._rest)
        wp.copy(self._crest, self._crest_flat)
        self._anchor_bends()
        self._grabbed_any = False
        for arr in (self._v, self._pinched, self._grabbed, self._pin_count, self._resist, self._slipped,
                    self._anchored, self._load_prev, self._taut):
            arr.zero_()
        self._tether_to.fill_(-1)
        self._pin_tether_to.fill_(-1)
        self._cand_top.fill_(-1.0e9)
        self._supports.fill_(-1)
        self._covered.zero_()
        self._fault = None
        self.sim_time = 0.0

    def set_positions(self, positions: np.ndarray, velocities: np.ndarray | None = None) -> None:
        """Overwrite the state (restoring a saved crumple, or tests).  Not validated: health() judges it."""
        pos = np.asarray(positions, dtype=np.float32).reshape(self.n_vertices, 3)
        self._x.assign(pos)
        self._anchor_bends()
        if velocities is None:
            self._v.zero_()
        else:
            self._v.assign(np.asarray(velocities, dtype=np.float32).reshape(self.n_vertices, 3))
        self._pinched.zero_()
        self._anchored.zero_()
        self._load_prev.zero_()
        self._taut.zero_()
        self._pin_count.zero_()
        self._resist.zero_()
        self._slipped.zero_()
        self._pin_tether_to.fill_(-1)
        self._supports.fill_(-1)  # found again on the next substep
        self._covered.zero_()
        self._fault = self._check()

    def positions(self) -> np.ndarray:
        return self._x.numpy().astype(np.float64)

    def velocities(self) -> np.ndarray:
        return self._v.numpy().astype(np.float64)

    def resting(self, below_z: float, speed: float) -> bool:
        """Whether the cloth is at rest under a finger that stays away: every vertex below
        `below_z` and slower than `speed` (m/s), nothing grabbed. Stepping it would change
        nothing but the clock."""
        if self._grabbed_any:
            return False
        if float(self._x.numpy()[:, 2].max()) >= below_z:
            return False
        v = self._v.numpy()
        return float((v * v).sum(axis=1).max()) < speed * speed

    def rest_positions(self) -> np.ndarray:
        """The flat cloth of reset_flat (vertex order as positions())."""
        return self._rest.astype(np.float64)

    def faces(self) -> np.ndarray:
        return self._faces

    def pinched(self) -> np.ndarray:
        """Boolean (n,) mask of the vertices stuck to the ball in the last substep."""
        return self._pinched.numpy() != 0

    def anchored(self) -> np.ndarray:
        """Boolean (n,) mask of the lower-layer vertices the pressing finger holds on the table."""
        return self._anchored.numpy() != 0

    def layer_load(self) -> np.ndarray:
        """(n,) weight of the cloth resting on each vertex, in vertex weights (last layer search)."""
        return self._covered.numpy().astype(np.float64) / LOAD_UNIT

    def grip(self) -> tuple[float, bool]:
        """(N of sliding friction the grip dragged in the last substep, whether the finger has
        slipped off its patch since it touched down)."""
        r = self._resist.numpy()
        return float(np.hypot(r[0], r[1])) * 1e-6, bool(self._slipped.numpy()[0])

    def finger_pull(self) -> float:
        """N: the horizontal force with which the finger drags the patch it grips (last substep),
        by Coulomb on the pressed stack: the friction under the patch (the weakest interface's
        coefficient x the press force) plus the pull of the cloth the patch drags (`grip()`,
        the part that crosses the patch's edge); 0 while no grip holds or once it slipped."""
        pull, slipped = self.grip()
        if slipped or not self.pinched().any():
            return 0.0
        return float(self._grip_mu.numpy()[0] * self._finger_force.numpy()[0]) + pull

    def vertex_normals(self) -> np.ndarray:
        x = self.positions()
        f = self._faces
        fn = np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]])  # area-weighted
        vn = np.zeros_like(x)
        for k in range(3):
            np.add.at(vn, f[:, k], fn)
        norm = np.linalg.norm(vn, axis=1, keepdims=True)
        return np.divide(vn, norm, out=np.tile([0.0, 0.0, 1.0], (len(x), 1)), where=norm > 1e-20)

    # ------------------------------------------------------------------ handles
    def grab(self, vertex_ids, targets) -> None:
        """Make `vertex_ids` kinematic; during the next step(s) they move linearly to `targets`
        (k, 3).  Call again every step with new targets to move them; release() drops them."""
        ids = np.asarray(vertex_ids, dtype=np.int64).reshape(-1)
        tgt = np.asarray(targets, dtype=np.float64).reshape(-1, 3)
        if len(ids) != len(tgt):
            raise ValueError(f"grab: {len(ids)} vertex ids but {len(tgt)} targets")
        if len(ids) and (ids.min() < 0 or ids.max() >= self.n_vertices):
            raise ValueError(f"grab: vertex ids must be in [0, {self.n_vertices}), got {ids.min()}..{ids.max()}")
        if not np.all(np.isfinite(tgt)):
            raise ValueError("grab: targets must be finite")
        flag = np.zeros(self.n_vertices, dtype=np.int32)
        flag[ids] = 1
        target = self._x.numpy().copy()
        target[ids] = tgt
        if not np.array_equal(flag, self._grabbed.numpy()):
            self._set_tethers(np.unique(ids))
        self._grabbed.assign(flag)
        self._grabbed_any = bool(len(ids))
        self._grab_target.assign(target.astype(np.float32))

    def _set_tethers(self, ids: np.ndarray) -> None:
        # each vertex hangs from its nearest held vertex, measured along the flat cloth
        to = np.full(self.n_vertices, -1, dtype=np.int32)
        length = np.zeros(self.n_vertices, dtype=np.float32)
        if len(ids):
            d = np.linalg.norm(self._rest[:, None, :2] - self._rest[None, ids, :2], axis=2)
            near = np.argmin(d, axis=1)
            to = ids[near].astype(np.int32)
            length = (d[np.arange(self.n_vertices), near] * TETHER_SLACK).astype(np.float32)
            to[ids] = -1
        self._tether_to.assign(to)
        self._tether_len.assign(length)

    def release(self) -> None:
        self._grabbed_any = False
        self._grabbed.zero_()
        self._tether_to.fill_(-1)

    # ------------------------------------------------------------------ simulation
    def step(self, dt: float, finger: Finger | None = None) -> None:
        """Advance by dt seconds.  Once health() has a reason the state is frozen (stepping
        garbage would only hide where it went wrong) until reset_flat()/set_positions()."""
        with self.timer.stage(CLOTH_STEPS):
            self._step(dt, finger)
            self._sink.see(self.positions())

    def take_deepest_sink_mm(self) -> float:
        """How deep (mm) a vertex went below the table top at the ends of the steps since the
        last call: the figure a trial records per capture beside health()."""
        return self._sink.take_mm()

    def _step(self, dt: float, finger: Finger | None) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"step: dt must be a positive finite number, got {dt!r}")
        if dt > 1.0:
            raise ValueError(f"step: dt must be <= 1 s per call (got {dt}); call step repeatedly")
        if self._fault is not None:
            return
        p = self.params
        n_sub = max(1, math.ceil(dt / p.substep_dt - 1e-9))
        h = dt / n_sub
        self._ensure_capacity(n_sub)
        # per-step inputs live in arrays so that the captured graph stays valid
        self._sub_dt.fill_(h)
        if finger is None:
            self._ball_on.fill_(0)
        else:
            traj = finger.center[None, :] + finger.velocity[None, :] * (h * np.arange(1, n_sub + 1))[:, None]
            assert self._ball_c is not None  # allocated by _ensure_capacity above
            self._ball_c[:n_sub].assign(traj.astype(np.float32))
            self._ball_v.assign(finger.velocity.astype(np.float32)[None, :])
            self._ball_r.fill_(float(finger.radius))
            self._finger_force.fill_(float(p.finger_force if finger.force is None else finger.force))
            self._ball_on.fill_(1)
        with wp.ScopedDevice(self.device):
            graph = self._graphs.get(n_sub)
            if graph is None:
                graph = self._capture(n_sub)
            if graph is None:
                self._record_step(n_sub)
            else:
                wp.capture_launch(graph)
        self.sim_time += dt
        self._fault = self._check()

    def _ensure_capacity(self, n_sub: int) -> None:
        if n_sub > self._max_substeps:
            # the trajectory array is baked into the graphs: reallocate means recapture
            cap = max(n_sub, 2 * self._max_substeps, 16)
            self._ball_c = wp.zeros(cap, dtype=wp.vec3, device=self.device)
            self._max_substeps = cap
            self._graphs.clear()

    def _capture(self, n_sub: int) -> wp.Graph | None:
        # Warp (>= 1.15) replays graphs in C++ on the CPU too: ~15 launches per substep cost
        # 6-16 us each from Python, far more than the 40x40 cloth's own work.
        if len(self._graphs) >= 8:  # callers alternating many dt values: keep memory bounded
            self._graphs.clear()
        try:
            for module in (kernels_module, constraints_module):
                wp.load_module(module=module, device=self.device)
            with wp.ScopedCapture(device=self.device) as cap:
                self._record_step(n_sub)
        except Exception:  # no graph support: plain launches are correct, only slower
            return None
        self._graphs[n_sub] = cap.graph
        return cap.graph

    def _record_step(self, n_sub: int) -> None:
        p = self.params
        n = self.n_vertices
        r_c = p.thickness / 2
        gap = p.self_collision_distance
        # Coulomb on a pressed stack (flatten/cloth.py pressed_stack_motion): cloth gripping
        # cloth harder than the table grips cloth moves the layers under the finger together
        stack_moves = int(p.self_friction >= p.cloth_table_friction)
        for k in range(n_sub):
            if self._hash is not None and k % p.self_collision_every == 0:
                self._hash.build(self._x, self._support_reach)
                wp.copy(self._load_prev, self._covered)
                self._covered.zero_()
                wp.launch(find_supports, n, inputs=[self._hash.id, self._x, self._supports, self._covered,
                                                     self._load_prev, p.resolution, self._support_radius,
                                                     self._support_reach, gap])
            wp.launch(pinch_candidates, n, inputs=[
                self._x, self._pinched, self._grabbed, self._ball_c, self._ball_r, self._ball_on,
                self._pin_count, self._cand_top, self._covered, k, self.table_z, p.pinch_gap, p.pinch_min_radius])
            wp.launch(grip_state, 1, inputs=[
                self._pin_count, self._cand_top, self._resist, self._grip_mu, self._grip_top, self._finger_force,
                self._slipped,
                self._ball_c, self._ball_r, self._ball_on, k, self.table_z, p.pinch_gap, p.finger_friction,
                p.cloth_table_friction, p.self_friction, r_c + 0.5 * gap, stack_moves])
            wp.launch(predict, n, inputs=[
                self._x, self._v, self._x_prev, self._inv_m, self._w, self._pinched, self._grabbed,
                self._grab_target, self._depth_table, self._depth_ball, self._depth_self, self._ball_c,
                self._ball_v, self._ball_r, self._ball_on, self._sub_dt, self._pin_count, self._cand_top,
                self._slipped, self._anchored, self._grip_top, self._pin_tether_to, self._pin_tether_len,
                self._covered, self._taut, k, n_sub - k,
                p.gravity, p.damping, p.max_speed, self.table_z, r_c, p.pinch_gap, p.pinch_min_radius,
                p.pinch_release_factor, gap, stack_moves])
            if self._hinges:  # the axes the hinges turn about, held for the substep
                wp.launch(hinge_axes, n, inputs=[self._x, self._axis, p.resolution])
            if self._hinges and p.bend_yield_m > 0:
                # the rest bends follow bends moved past the yield, every substep: an elastic
                # moment held above the yield's for a whole control step lifted the cloth around a
                # crease pressed flat by more as the substeps got finer (a pressed fold sprang open
                # at 1/4800 s and stayed at 1/1200 s)
                wp.launch(slide_anchor, self._bend_count, inputs=[  # (the rest bends as the anchors)
                    self._x, self._axis, self._ci, self._cj, self._cm, self._crest, p.bend_yield_m, p.spacing,
                    self._bend_offset])
            for it in range(p.iterations):
                for off, cnt in self._sweeps:
                    wp.launch(solve_distance, cnt, inputs=[
                        self._x, self._w, self._ci, self._cj, self._crest, self._ccomp, self._ccomp_c, self._lam,
                        self._sub_dt, off, int(it == 0)])
                for off, cnt in self._hinge_sweeps:
                    wp.launch(solve_hinge, cnt, inputs=[
                        self._x, self._w, self._axis, self._ci, self._cj, self._cm, self._crest, self._ccomp,
                        self._lam, self._sub_dt, p.spacing, off, int(it == 0)])
                for off, cnt in self._hinge_sweeps if p.bend_friction_n > 0 else []:
                    wp.launch(hold_hinge, cnt, inputs=[
                        self._x, self._w, self._axis, self._ci, self._cj, self._cm, self._bend_anchor,
                        self._lam_hold, p.bend_friction_n, p.bend_friction_compliance, self._sub_dt, p.spacing,
                        off, int(it == 0)])
                wp.launch(collide, n, inputs=[
                    self._x, self._w, self._depth_table, self._depth_ball, self._depth_self, self._ball_c,
                    self._ball_r, self._ball_on, self._supports, self._tether_to, self._tether_len,
                    self._pin_tether_to, self._pin_tether_len, self._texture, k, self.table_z, r_c, gap,
                    self._support_radius])
            wp.launch(friction_velocity, n, inputs=[
                self._x, self._v, self._x_prev, self._w, self._depth_table, self._depth_ball,
                self._depth_self, self._covered, self._ball_c, self._ball_v, self._ball_r, self._sub_dt,
                self._slipped, self._pin_count, self._resist, self._tether_to, self._tether_len,
                self._pin_tether_to, self._pin_tether_len, self._texture, k, p.cloth_table_friction, p.finger_friction,
                p.self_friction, p.max_speed, abs(p.gravity), self.table_z, r_c])
            wp.launch(pinch_tethers, n, inputs=[self._pinched, self._pin_count, self._rest_wp, self._pin_tether_to,
                                                 self._pin_tether_len, n, TETHER_SLACK])
            wp.launch(roll_pinch_count, 1, inputs=[self._pin_count, self._cand_top, self._resist])
            wp.launch(taut_edges, n, inputs=[self._x, self._taut, p.resolution, ANCHOR_TAUT * p.spacing])
            if self._hinges and p.bend_friction_n > 0:  # Dahl's anchors follow the bends pulled past them
                wp.launch(hinge_axes, n, inputs=[self._x, self._axis, p.resolution])
                wp.launch(slide_anchor, self._bend_count, inputs=[
                    self._x, self._axis, self._ci, self._cj, self._cm, self._bend_anchor,
                    p.bend_friction_n * p.bend_friction_compliance, p.spacing, self._bend_offset])
            elif p.bend_slack_m > 0 and self._bend_count and not self._hinges:
                wp.launch(bend_plastic, self._bend_count, inputs=[self._x, self._ci, self._cj, self._crest,
                                                                     self._crest_flat, p.bend_slack_m, self._bend_offset])

    # ------------------------------------------------------------------ checks
    def health(self) -> str | None:
        """None when the cloth is fine, else a one-line reason to end the trial."""
        if self._fault is None:
            self._fault = self._check()
        return self._fault

    def _check(self) -> str | None:
        p = self.params
        return cloth_fault(self._x.numpy(), self.center_xy, self.table_z, (self._edge_i, self._edge_j), p.spacing,
                           HealthLimits(p.blowup_distance, p.sink_tolerance, p.max_stretch_ratio))

    def pull_on(self, ids: np.ndarray) -> float:
        """Horizontal force (N) with which the cloth around the patch `ids` pulls on it: the
        tension of every stretch edge that leaves the patch, stiffness x elongation (an edge
        stands for a strip of its own width, so its spring is the cloth's stretch stiffness)."""
        inside = np.zeros(self.n_vertices, bool)
        inside[np.asarray(ids, np.int64)] = True
        cross = inside[self._edge_i] != inside[self._edge_j]
        a = np.where(inside[self._edge_i], self._edge_i, self._edge_j)[cross]
        b = np.where(inside[self._edge_i], self._edge_j, self._edge_i)[cross]
        x = self._x.numpy().astype(np.float64)
        d = x[b] - x[a]
        length = np.linalg.norm(d, axis=1)
        tension = np.maximum(length - self.params.spacing, 0.0) / self.params.stretch_compliance
        pull = (d / np.maximum(length, 1e-12)[:, None] * tension[:, None]).sum(axis=0)
        return float(np.hypot(pull[0], pull[1]))

    def max_stretch(self) -> float:
        x = self._x.numpy()
        e = x[self._edge_i] - x[self._edge_j]
        return float(np.sqrt((e * e).sum(axis=1)).max() / self.params.spacing)

    # ------------------------------------------------------------------ areas
    def flat_area(self) -> float:
        return float(self.params.size_m ** 2)

    def coverage_area(self, cell: float = 0.0005) -> float:
        """Area (m^2) of the top-down projection of the cloth (triangles rasterised at `cell`)."""
        x = self._x.numpy()
        if not np.isfinite(x).all():
            return float("nan")
        lo, hi = x[:, :2].min(axis=0) - cell, x[:, :2].max(axis=0) + cell
        cell = max(cell, float((hi - lo).max()) / 4096)  # bound the raster for scattered cloth
        nx, ny = (np.ceil((hi - lo) / cell).astype(int) + 1).tolist()
        mask = wp.zeros((ny, nx), dtype=int, device=self.device)
        wp.launch(rasterize, len(self._faces), inputs=[self._x, self._faces_wp, mask, float(lo[0]),
                                                         float(lo[1]), float(cell), nx, ny], device=self.device)
        return float(mask.numpy().sum()) * cell * cell
