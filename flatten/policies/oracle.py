"""Oracle (simulation only, privileged): chooses the press-and-drag from the cloth mesh.

It is not a baseline a robot could run: it reads the simulator's ground truth, the cloth's
vertices now and in the flat rest state. It lays the flat cloth where it best fits the
current one (a rigid 2-D Procrustes fit), so every vertex has a target and an error, and
among the uncovered vertices it picks the one whose fixed-length drag, moving the top layer
within `influence_radius_m` of the finger rigidly along that vertex's error (the layers
under it stay), most reduces the summed distance to the targets. That is the expert that generates demonstrations for
learning, and an upper reference in reports.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from scipy.spatial import cKDTree

from flatten.errors import UsageError
from flatten.geometry import depth_at, invert, pixel_to_base, transform
from flatten.perception.segmentation import SegmentParams
from flatten.policies.base import Action, Observation, PolicyBase, TrialStop

#: a vertex lower than a neighbour within COVER_RADIUS_M by more than this lies under a layer
COVER_DROP_M = 0.002
COVER_RADIUS_M = 0.006


@dataclass(frozen=True)
class DragPlan:
    """A press point and a drag direction in the robot base frame, and what it should gain (m)."""

    point: np.ndarray  # (3,)
    direction: np.ndarray  # (3,) unit, horizontal
    gain: float


def flat_targets(vertices: np.ndarray, rest: np.ndarray, recentre: float) -> np.ndarray:
    """(n, 2): where each vertex would lie if the flat cloth were laid, turned as it best
    fits the current one (least squares over all vertices; reflections excluded), at the
    current centroid moved `recentre` of the way back to where the flat cloth lay (a cloth
    that slid away drifts out of the camera's view and the arm's reach)."""
    home = rest[:, :2].mean(0)
    a = rest[:, :2] - home
    centroid = vertices[:, :2].mean(0)
    u, _, vt = np.linalg.svd(a.T @ (vertices[:, :2] - centroid))
    flip = np.diag([1.0, np.sign(np.linalg.det(u @ vt))])
    return a @ (u @ flip @ vt) + centroid + recentre * (home - centroid)


def uncovered(vertices: np.ndarray) -> np.ndarray:
    """(n,) bool: vertices with no other part of the cloth above them (what a finger touches)."""
    pairs = cKDTree(vertices[:, :2]).query_pairs(COVER_RADIUS_M, output_type="ndarray")
    top = np.ones(len(vertices), bool)
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        dz = vertices[j, 2] - vertices[i, 2]
        top[i[dz > COVER_DROP_M]] = False
        top[j[dz < -COVER_DROP_M]] = False
    return top


@dataclass(frozen=True)
class ClothErrors:
    """The cloth now against its flat targets: what a drag is scored on."""

    vertices: np.ndarray  # (n, 3)
    error: np.ndarray  # (n, 2) target - position
    top: np.ndarray  # indices of the uncovered vertices
    top_tree: cKDTree  # over the uncovered vertices' (x, y)

    @classmethod
    def of(cls, vertices: np.ndarray, rest: np.ndarray, recentre: float) -> ClothErrors:
        top = np.flatnonzero(uncovered(vertices))
        return cls(vertices=vertices, error=flat_targets(vertices, rest, recentre) - vertices[:, :2], top=top,
                   top_tree=cKDTree(vertices[top, :2]))

    def drag_gain(self, point_xy: np.ndarray, direction_xy: np.ndarray, drag_m: float, influence_m: float) -> float:
        """How much closer to their targets (summed, m) the top layer within `influence_m` of
        `point_xy` gets when dragged rigidly `drag_m` along the unit `direction_xy` (the
        finger drags the layer it touches; what lies under it is held on the table)."""
        near = self.top[self.top_tree.query_ball_point(point_xy, influence_m)]
        e = self.error[near]
        return float(np.sum(np.linalg.norm(e, axis=1) - np.linalg.norm(e - drag_m * np.asarray(direction_xy), axis=1)))


def plan_drags(vertices: np.ndarray, rest: np.ndarray, drag_m: float, influence_m: float, min_error_m: float,
               candidates: int, recentre: float, rng: np.random.Generator) -> list[DragPlan]:
    """Candidate drags, best first. Each candidate is an uncovered vertex with an error above
    `min_error_m` (any uncovered vertex when none has), dragged along its own error."""
    cloth = ClothErrors.of(vertices, rest, recentre)
    size = np.linalg.norm(cloth.error, axis=1)
    pool = cloth.top[size[cloth.top] > min_error_m]
    if len(pool) == 0:
        pool = cloth.top
    plans = []
    for i in rng.choice(pool, min(candidates, len(pool)), replace=False):
        u = cloth.error[i] / max(size[i], 1e-9)
        plans.append(DragPlan(point=vertices[i].copy(), direction=np.array([u[0], u[1], 0.0]),
                              gain=cloth.drag_gain(vertices[i, :2], u, drag_m, influence_m)))
    return sorted(plans, key=lambda p: -p.gain)


@dataclass
class OraclePolicy(PolicyBase):
    segment: SegmentParams = field(default_factory=SegmentParams)  # unused: the oracle needs no image
    drag_distance_m: float = 0.08  # the protocol's drag (set from protocol.drag_distance_m)
    influence_radius_m: float = 0.04  # the patch a drag is assumed to move rigidly
    min_error_m: float = 0.01  # vertices closer than this to their target are not worth a drag
    candidates: int = 80  # uncovered vertices scored per decision
    recentre: float = 0.5  # 0: flatten wherever the cloth lies; 1: also bring it back home
    tries: int = 20  # best candidates checked against the arm's reach before giving up
    name: str = "oracle"
    image_only: ClassVar[bool] = False
    needs_ground_truth: ClassVar[bool] = True

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        for key in ("drag_distance_m", "influence_radius_m"):
            if not getattr(self, key) > 0:
                raise ValueError(f"method.params.{key} must be positive, got {getattr(self, key)}")
        if not 0 <= self.recentre <= 1:
            raise ValueError(f"method.params.recentre must be in [0, 1], got {self.recentre}")
        if self.min_error_m < 0:
            raise ValueError(f"method.params.min_error_m must be >= 0, got {self.min_error_m}")
        for key in ("candidates", "tries"):
            if not isinstance(getattr(self, key), int) or getattr(self, key) < 1:
                raise ValueError(f"method.params.{key} must be an integer >= 1, got {getattr(self, key)!r}")

    def act(self, obs: Observation, rng: np.random.Generator) -> Action:
        known = obs.privileged
        if known is None:
            raise RuntimeError("the oracle needs Observation.privileged (the procedure hands it to a method that "
                               "declares needs_ground_truth)")
        truth = known.ground_truth
        if not truth or "rest_vertices" not in truth:
            raise UsageError("method=oracle reads the simulator's cloth mesh and this workcell has none "
                             "(use backend=sapien or backend=pybullet)")
        if obs.intrinsics is None or obs.base_T_cam is None:
            raise ValueError("the oracle needs the frame's intrinsics and camera pose to aim in the image")
        plans = plan_drags(np.asarray(truth["vertices"], float), np.asarray(truth["rest_vertices"], float),
                           self.drag_distance_m, self.influence_radius_m, self.min_error_m, self.candidates,
                           self.recentre, rng)
        h, w = obs.rgb.shape[:2]
        cam_T_base = invert(obs.base_T_cam)
        for plan in plans[: self.tries]:
            ends = np.stack([plan.point, plan.point + 0.01 * plan.direction])
            pixels = obs.intrinsics.project(transform(cam_T_base, ends))
            (u, v), tip = pixels
            if not (0 <= u < w and 0 <= v < h):
                continue  # out of view: the procedure could not map it back
            # the press the procedure will make of this pixel (it maps it back through the depth)
            start = pixel_to_base((u, v), obs.intrinsics, obs.base_T_cam, known.table_z, depth_at(obs.depth, (u, v)))
            if known.press_refusal(start, plan.direction, self.drag_distance_m):
                continue
            return Action(pixel=(u, v), direction=tuple(tip - pixels[0]),
                          info={"source": "oracle", "expected_gain_m": plan.gain, "target_base": plan.point.tolist()})
        raise TrialStop("unreachable", f"none of the oracle's best {self.tries} drags is in view and in reach")
