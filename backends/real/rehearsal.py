"""The rehearsal camera: a RealSense device (pyrealsense2's software_device) whose colour
and depth frames are drawn live from where the arm's camera is, for a dress rehearsal of
the real cell against franky-sim before the lab (backend.camera.rehearsal=true).

Each frame: the arm's pose read through the cell's own driver at its exposure, times
the rehearsal's true mounting (the CAD mounting of data/finger as a bracket is really
bolted on: a few mm and about a degree off), rendered with a D435's colour and depth
intrinsics (depth from the left imager 15 mm beside the colour camera, aligned by the
SDK as on the real camera), stamped with its exposure on the host's clock (the SDK's
global time) and handed over `latency_s` later, as a D435 over USB does. The camera of
the cell is then the ordinary `RealSenseCamera` on this device.

What lies on the table is set by the person's steps, which the rehearsal also plays:
the chessboard when the calibration asks for it, the towel flat at step 1 and wrinkled
at step 3 (it does not move under the finger).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from backends.panda import robot_model
from flatten import hal
from flatten.calibration import Chessboard
from flatten.geometry import pixel_to_base, pose
from flatten.hal import BackendError, Intrinsics

from .camera import RealSenseCamera, import_realsense
from .config import CameraConfig
from .d435 import DEPTH_IN_COLOUR_M, d435_intrinsics
from .rehearsal_scene import TableTexture, chessboard_texture, render_colour, render_depth, towel_texture

DEPTH_UNITS_M = 0.001
COLOUR_NOISE = 2.0  # 8-bit levels
DEPTH_NOISE_M = 0.0006  # a D435's RMS at half a metre

# The rehearsal's truth: the camera as mounted, relative to the CAD mounting of data/finger.
MOUNTING_ERROR_MM = (3.0, -2.0, 1.5)
MOUNTING_ERROR_DEG = 1.2
MOUNTING_ERROR_AXIS = (0.6, -0.3, 0.74)


def true_mounting() -> np.ndarray:
    """tool_T_cam as the rehearsal mounts its camera (what the calibration must find)."""
    from scipy.spatial.transform import Rotation

    axis = np.asarray(MOUNTING_ERROR_AXIS) / np.linalg.norm(MOUNTING_ERROR_AXIS)
    error = pose(Rotation.from_rotvec(math.radians(MOUNTING_ERROR_DEG) * axis).as_matrix(),
                 np.asarray(MOUNTING_ERROR_MM) / 1000.0)
    return robot_model.tool_T_cam() @ error


def _rs_intrinsics(rs, intr: Intrinsics):
    out = rs.intrinsics()
    out.width, out.height = intr.width, intr.height
    out.fx, out.fy, out.ppx, out.ppy = intr.fx, intr.fy, intr.cx, intr.cy
    out.model, out.coeffs = rs.distortion.inverse_brown_conrady, [0.0] * 5  # what a D435's colour reports
    return out


@dataclass(frozen=True)
class _Truth:
    stamp_ms: float
    base_T_cam: np.ndarray


class RehearsalDevice:
    """The software_device and the thread that draws its frames."""

    def __init__(self, config: CameraConfig, tool_pose: Callable[[], np.ndarray], table_z: float,
                 mounting: np.ndarray, latency_s: float, seed: int) -> None:
        rs = self.rs = import_realsense()
        self.colour_intr, self.depth_intr = d435_intrinsics(config.width, config.height)
        self.tool_pose, self.table_z, self.mounting = tool_pose, table_z, mounting
        self.latency_s, self.period = latency_s, 1.0 / config.fps
        self.colour_T_depth = pose(None, DEPTH_IN_COLOUR_M)
        self.rng = np.random.default_rng(seed)
        pad = 64
        self.colour_noise = self.rng.normal(0.0, COLOUR_NOISE, (config.height + pad, config.width + pad, 3)).astype(np.float32)
        self.depth_noise = self.rng.normal(0.0, DEPTH_NOISE_M, (config.height + pad, config.width + pad)).astype(np.float32)
        self.texture: TableTexture | None = None
        self.truths: list[_Truth] = []
        self.error: str | None = None
        self._clean: tuple | None = None  # the last picture without noise, and what it showed
        self._lock = threading.Lock()
        self._stop = threading.Event()

        dev = self.device = rs.software_device()
        dev.register_info(rs.camera_info.serial_number, "REHEARSAL435")
        dev.register_info(rs.camera_info.name, "Intel RealSense D435 (rehearsal)")
        depth_sensor, colour_sensor = dev.add_sensor("Stereo Module"), dev.add_sensor("RGB Camera")
        self.sensors = {}
        for sensor, kind, fmt, bpp, uid, intr in (
                (depth_sensor, rs.stream.depth, rs.format.z16, 2, 0, self.depth_intr),
                (colour_sensor, rs.stream.color, rs.format.rgb8, 3, 1, self.colour_intr)):
            vs = rs.video_stream()
            vs.type, vs.index, vs.uid, vs.fmt, vs.bpp = kind, 0, uid, fmt, bpp
            vs.width, vs.height, vs.fps, vs.intrinsics = intr.width, intr.height, config.fps, _rs_intrinsics(rs, intr)
            self.sensors[kind] = (sensor, sensor.add_video_stream(vs), bpp)
        depth_sensor.add_read_only_option(rs.option.depth_units, DEPTH_UNITS_M)
        extrinsics = rs.extrinsics()  # depth -> colour: p_colour = R p_depth + t
        extrinsics.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        extrinsics.translation = list(DEPTH_IN_COLOUR_M)
        self.sensors[rs.stream.depth][1].register_extrinsics_to(self.sensors[rs.stream.color][1], extrinsics)
        self.thread = threading.Thread(target=self._run, name="rehearsal-camera", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def lay(self, texture: TableTexture | None) -> None:
        """The rehearsal's person puts this on the table (None: clears it)."""
        with self._lock:
            self.texture = texture

    def truth_at(self, stamp_s: float) -> np.ndarray:
        """The true base_T_cam of the frame stamped `stamp_s` (its exposure)."""
        with self._lock:
            truths = list(self.truths)
        best = min(truths, key=lambda t: abs(t.stamp_ms - 1000.0 * stamp_s), default=None)
        if best is None or abs(best.stamp_ms - 1000.0 * stamp_s) > 0.5:
            raise KeyError(f"no rehearsal frame was exposed at {stamp_s:.3f} s")
        return best.base_T_cam

    def _noise(self, bank: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        """A crop of a noise bank at a random offset (drawing fresh noise would take as long
        as drawing the frame)."""
        dv, du = (int(self.rng.integers(0, bank.shape[i] - shape[i] + 1)) for i in (0, 1))
        return bank[dv:dv + shape[0], du:du + shape[1]]

    def _draw(self, base_T_cam: np.ndarray, texture: TableTexture | None) -> tuple[np.ndarray, np.ndarray]:
        # a still arm over a still scene: the same picture, fresh noise (a frame at a time is
        # drawn on the CPU beside the simulator; most frames are of a still arm)
        last = self._clean
        if last is None or last[2] is not texture or not np.allclose(last[3], base_T_cam, rtol=0, atol=1e-7):
            self._clean = last = (render_colour(texture, base_T_cam, self.colour_intr),
                                  render_depth(base_T_cam @ self.colour_T_depth, self.depth_intr, self.table_z),
                                  texture, base_T_cam)
        rgb = last[0] + self._noise(self.colour_noise, last[0].shape)
        z = last[1] + self._noise(self.depth_noise, last[1].shape) * (last[1] > 0)
        return (np.clip(np.round(rgb), 0, 255).astype(np.uint8),
                np.clip(np.round(z / DEPTH_UNITS_M), 0, 65535).astype(np.uint16))

    def _run(self) -> None:
        rs = self.rs
        k = 0
        next_t = time.perf_counter()
        while not self._stop.is_set():
            exposed = time.time()
            try:  # (franky's Robot.state is behind its own mutex: safe beside the control loop)
                base_T_cam = self.tool_pose() @ self.mounting
                with self._lock:
                    texture = self.texture
                rgb, z = self._draw(base_T_cam, texture)
            except Exception as err:  # the arm's connection went (the arm reports it), or a view
                self.error = f"{type(err).__name__}: {err}"  # it cannot draw: no more frames
                return
            wait = exposed + self.latency_s - time.time()
            if wait > 0 and self._stop.wait(wait):
                return
            with self._lock:
                self.truths.append(_Truth(exposed * 1000.0, base_T_cam))
                del self.truths[:-300]
            for kind, pixels in ((rs.stream.depth, z), (rs.stream.color, rgb)):
                sensor, profile, bpp = self.sensors[kind]
                f = rs.software_video_frame()
                f.pixels, f.bpp, f.stride = pixels, bpp, bpp * pixels.shape[1]
                f.timestamp, f.frame_number = exposed * 1000.0, k
                f.domain = rs.timestamp_domain.global_time
                f.profile = profile.as_video_stream_profile()
                if kind == rs.stream.depth:
                    f.depth_units = DEPTH_UNITS_M
                sensor.on_video_frame(f)
            k += 1
            next_t = max(next_t + self.period, time.perf_counter())
            self._stop.wait(max(next_t - time.perf_counter(), 0.0))

    def close(self) -> None:
        self._stop.set()
        if self.thread.is_alive():
            self.thread.join(2.0)


class RehearsalTruth(hal.SimulatorTruth):
    """What a rehearsal knows because it draws the frames: the camera's true mounting. It
    simulates no cloth mesh."""

    def __init__(self, mounting: np.ndarray) -> None:
        self.mounting = mounting

    def ground_truth(self) -> dict[str, Any]:
        return {}

    def true_tool_T_cam(self) -> np.ndarray:
        return self.mounting.copy()


class RehearsalCamera(hal.Camera):
    """`RealSenseCamera` on the rehearsal's device. Its frames carry the true base_T_cam
    of their exposure, as a simulator's do (flatten.calibrate's chain error uses it; the
    workcell's observe() replaces it by the calibrated chain)."""

    def __init__(self, config: CameraConfig, tool_pose: Callable[[], np.ndarray], table_z: float,
                 latency_s: float, seed: int = 0) -> None:
        self.mounting = true_mounting()
        self.truth = RehearsalTruth(self.mounting)
        try:
            self.device = RehearsalDevice(config, tool_pose, table_z, self.mounting, latency_s, seed)
        except ValueError as err:
            raise BackendError(str(err)) from None
        self.device.start()
        try:
            self.camera = RealSenseCamera(config, device=self.device.device)
        except BaseException:
            self.device.close()
            raise
        self.intrinsics = self.camera.intrinsics
        self.table_z = table_z

    def image_size(self) -> tuple[int, int]:
        return self.intrinsics.width, self.intrinsics.height

    def capture(self) -> hal.Frame:
        try:
            frame = self.camera.capture()
        except BackendError:
            if self.device.error is not None:
                raise BackendError(f"the rehearsal camera stopped drawing ({self.device.error})") from None
            raise
        return replace(frame, base_T_cam=self.device.truth_at(frame.stamp))

    # --- the rehearsal's person ------------------------------------------------------------
    def view_centre(self, base_T_tool: np.ndarray) -> np.ndarray:
        """The table point in the middle of the true camera's view from base_T_tool."""
        base_T_cam = base_T_tool @ self.mounting
        centre = ((self.intrinsics.width - 1) / 2, (self.intrinsics.height - 1) / 2)
        return pixel_to_base(centre, self.intrinsics, base_T_cam, self.table_z)

    def lay_chessboard(self, board: Chessboard, centre: np.ndarray, yaw_rad: float) -> np.ndarray:
        """Lay the board face up, its centre at `centre`, turned by yaw; base_T_board."""
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        # board z into the board: down on a face-up board
        rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
        base_T_board = pose(rotation, [0.0, 0.0, 0.0])
        base_T_board[:3, 3] = np.array([centre[0], centre[1], self.table_z]) - rotation @ board.center()
        self.device.lay(chessboard_texture(board, base_T_board))
        return base_T_board

    def lay_towel(self, centre: np.ndarray, wrinkled: bool, seed: int) -> None:
        self.device.lay(towel_texture((float(centre[0]), float(centre[1])), self.table_z, wrinkled, seed))

    def close(self) -> None:
        try:
            self.device.close()  # no frame pushed into sensors that are stopping
        finally:
            self.camera.close()

