"""A workcell without a simulator: a newcomer's first trial (`backend=synthetic`) and the
tests' workcell (recorders, exporters, the procedure, the CLI).

The camera renders `flatten.synthetic` images of a quadrilateral cloth that grows back
towards its flat shape with every press-and-drag; the arm only remembers its pose; the
ground truth is a small grid mesh that follows the same shape. Everything is seeded and
takes milliseconds per capture at the default 240 x 240.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flatten.hal import Arm, Camera, DragResult, Frame, Intrinsics, OperatorSteps, SimulatorTruth, Workcell
from flatten.operators import CrumpleStyle
from flatten.synthetic import SyntheticScene, Wrinkles, render

LOOK_DOWN = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # camera z down, image u along -y


@dataclass
class SyntheticState:
    size: int = 240
    scale: float = 1.0  # 1 = flat
    wrinkle: float = 0.0  # wrinkle amplitude
    stamp: float = 0.0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    def polygon(self) -> np.ndarray:
        s = self.size
        flat = np.array([(0.21, 0.18), (0.82, 0.22), (0.78, 0.83), (0.24, 0.79)]) * s
        centre = flat.mean(0)
        return centre + (flat - centre) * self.scale


class SyntheticCamera(Camera):
    def __init__(self, state: SyntheticState, arm: SyntheticArm, tool_T_cam: np.ndarray) -> None:
        self.state, self.arm, self.tool_T_cam = state, arm, tool_T_cam
        s = state.size
        self.intrinsics = Intrinsics(s, s, fx=1.1 * s, fy=1.1 * s, cx=(s - 1) / 2, cy=(s - 1) / 2)

    def image_size(self) -> tuple[int, int]:
        return self.intrinsics.width, self.intrinsics.height

    def capture(self) -> Frame:
        st = self.state
        s = st.size
        wrinkles: tuple[Wrinkles, ...] = ()
        if st.wrinkle > 0:
            wrinkles = (Wrinkles(center=(0.4 * s, 0.45 * s), radius=0.3 * s, direction=np.deg2rad(30), wavelength=24.0,
                                 amplitude=st.wrinkle),)
        scene = SyntheticScene(size=(s, s), polygon=tuple(map(tuple, st.polygon())), wrinkles=wrinkles)
        img = render(scene, st.rng)
        base_T_cam = self.arm.tool_pose() @ self.tool_T_cam
        depth = np.full((s, s), float(base_T_cam[2, 3]), np.float32)
        st.stamp += 0.5
        return Frame(img.rgb, depth, self.intrinsics, base_T_cam, st.stamp)


class SyntheticArm(Arm):
    def __init__(self, on_drag=None) -> None:
        self.on_drag = on_drag
        self.observe = np.eye(4)
        self.observe[:3, :3] = LOOK_DOWN
        self.observe[:3, 3] = (0.5, 0.0, 0.55)
        self.pose = self.observe.copy()

    def tool_pose(self) -> np.ndarray:
        return self.pose.copy()

    def move_to(self, base_T_tool: np.ndarray) -> None:
        self.pose = np.asarray(base_T_tool, float).copy()

    def press_drag(self, start: np.ndarray, direction: np.ndarray, distance: float) -> DragResult:
        start = np.asarray(start, float)
        end = start + distance * np.asarray(direction, float)
        self.pose = self.observe.copy()
        self.pose[:3, 3] = end + (0, 0, 0.01)
        if self.on_drag is not None:
            self.on_drag()
        return DragResult(start=start, end=end, max_normal_force=4.0)

    def home(self) -> None:
        self.pose = self.observe.copy()


class SyntheticOperator(OperatorSteps):
    """Lays the quadrilateral flat and shrinks it by a drawn share (step 3's wrinkles)."""

    def __init__(self, state: SyntheticState, seed: int, wrinkled_scale: float, style: CrumpleStyle) -> None:
        self.state, self.seed, self.wrinkled_scale = state, seed, wrinkled_scale
        self.style = style  # (its name seeds a task; the drawn towel shrinks alike in every style)

    def make_flat(self) -> None:
        # a fresh start of the world, the camera's noise included: a trial depends only on the
        # workcell's seed and the wrinkling's generator (FlattenEnv.reset(seed) is repeatable)
        self.state.scale, self.state.wrinkle = 1.0, 0.0
        self.state.rng = np.random.default_rng(self.seed)

    def make_wrinkles(self, rng: np.random.Generator) -> int:
        self.state.scale = self.wrinkled_scale * float(rng.uniform(0.95, 1.05))
        self.state.wrinkle = 0.3
        return 1


class SyntheticTruth(SimulatorTruth):
    """The quadrilateral as a grid mesh on the table, seen by the camera from the observe pose."""

    def __init__(self, cell: SyntheticWorkcell, mesh_n: int) -> None:
        self.cell, self.mesh_n = cell, mesh_n

    def ground_truth(self) -> dict[str, Any]:
        cell, n = self.cell, self.mesh_n
        cam = cell.camera
        assert isinstance(cam, SyntheticCamera)
        poly = cell.state.polygon()
        a, b = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
        top = poly[0] + a[..., None] * (poly[1] - poly[0])
        bottom = poly[3] + a[..., None] * (poly[2] - poly[3])
        px = (top + b[..., None] * (bottom - top)).reshape(-1, 2)
        base_T_cam = cell.arm.observe @ cell.tool_T_cam
        z = base_T_cam[2, 3]
        cam_pts = cam.intrinsics.deproject(px, z)
        vertices = cam_pts @ base_T_cam[:3, :3].T + base_T_cam[:3, 3]
        faces = []
        for r in range(n - 1):
            for c in range(n - 1):
                i = r * n + c
                faces += [(i, i + 1, i + n), (i + 1, i + n + 1, i + n)]
        return {"vertices": vertices, "faces": np.array(faces, np.int32)}

    def cloth_coverage(self) -> float:
        return float(self.cell.state.scale) ** 2

    def true_tool_T_cam(self) -> np.ndarray:
        return self.cell.tool_T_cam.copy()


class SyntheticWorkcell(Workcell):
    """`gain`: how much of the missing coverage a press-and-drag gives back; `mesh`: whether
    it offers a ground truth (the privileged methods need one)."""

    arm: SyntheticArm  # set in __init__ (no dataclass field: this class is no dataclass)

    def __init__(self, size: int = 240, seed: int = 0, gain: float = 0.45, wrinkled_scale: float = 0.8,
                 mesh: bool = True, mesh_n: int = 6, style: CrumpleStyle | None = None) -> None:
        self.seed = seed
        self.state = SyntheticState(size=size, rng=np.random.default_rng(seed))
        self.gain = gain
        arm = SyntheticArm(on_drag=self.drag_done)
        tool_T_cam = np.eye(4)
        tool_T_cam[:3, 3] = (0.0, 0.05, 0.0)
        super().__init__(camera=SyntheticCamera(self.state, arm, tool_T_cam), arm=arm, tool_T_cam=tool_T_cam,
                         table_z=0.0, name="synthetic")
        self._operator = SyntheticOperator(self.state, seed, wrinkled_scale, style or CrumpleStyle(name="none"))
        self._truth = SyntheticTruth(self, mesh_n) if mesh else None

    @property
    def operator_steps(self) -> SyntheticOperator:
        return self._operator

    @property
    def truth(self) -> SyntheticTruth | None:
        return self._truth

    def drag_done(self) -> None:
        self.state.scale += self.gain * (1.0 - self.state.scale)
        self.state.wrinkle *= 0.6

    def observe(self) -> Frame:
        self.arm.home()
        return self.camera.capture()
