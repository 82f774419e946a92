"""The Intel RealSense camera through pyrealsense2: a live D435 by serial number, or the
playback of a `.db3` recording (SDK 2.58+). Colour as RGB, depth aligned to the colour
stream in metres (NaN where unknown), the colour stream's intrinsics from the SDK."""

from __future__ import annotations

import time
from typing import Any, get_args

import numpy as np

from flatten import hal
from flatten.hal import BackendError, Intrinsics

from .config import CameraConfig


def import_realsense():
    try:
        import pyrealsense2 as rs
    except ImportError as err:
        if "libusb" in str(err):
            raise BackendError(f"pyrealsense2 needs the system library libusb-1.0-0 ({err}); "
                               "apt-get install libusb-1.0-0") from None
        raise BackendError(f"the real camera needs pyrealsense2 ({err}); pip install pyrealsense2==2.59.1.11053") from None
    return rs


def intrinsics_from_realsense(intr: Any) -> Intrinsics:
    """`rs.intrinsics` -> `flatten.hal.Intrinsics`, or a one-line ValueError naming a model
    that cannot be represented exactly.

    Brown-Conrady is OpenCV's (k1, k2, p1, p2, k3) term for term. All-zero coefficients
    (a D435's depth stream, most colour streams) are "none" whatever the model. The SDK
    projects modified and inverse Brown-Conrady alike: radial factor first, then the
    tangential terms evaluated at the distorted point; with p1 = p2 = 0 that is OpenCV's
    model exactly, otherwise it is refused. Kannala-Brandt4 is OpenCV's fisheye model
    (k1..k4), mapped when flatten.hal knows "kannala_brandt4"; F-theta is refused.
    """
    rs = import_realsense()
    model = intr.model
    coeffs = tuple(float(c) for c in intr.coeffs)
    base: dict[str, Any] = dict(width=int(intr.width), height=int(intr.height), fx=float(intr.fx), fy=float(intr.fy),
                cx=float(intr.ppx), cy=float(intr.ppy))
    name = str(model).split(".")[-1]
    if model == rs.distortion.none or not any(coeffs):
        return Intrinsics(**base, model="none")
    if model == rs.distortion.brown_conrady:
        return Intrinsics(**base, model="brown_conrady", coeffs=coeffs[:5])
    if model in (rs.distortion.modified_brown_conrady, rs.distortion.inverse_brown_conrady):
        if coeffs[2] == 0 and coeffs[3] == 0:
            return Intrinsics(**base, model="brown_conrady", coeffs=coeffs[:5])
        raise ValueError(f"RealSense distortion model {name} with tangential terms (p1={coeffs[2]:g}, "
                         f"p2={coeffs[3]:g}) differs from OpenCV's Brown-Conrady; flatten.hal.Intrinsics cannot hold it")
    if model == rs.distortion.kannala_brandt4:
        if "kannala_brandt4" in get_args(hal.DistortionModel):
            return Intrinsics(**base, model="kannala_brandt4", coeffs=coeffs[:4])
        raise ValueError(f"RealSense distortion model {name} (fisheye) is not supported by flatten.hal.Intrinsics")
    raise ValueError(f"RealSense distortion model {name} is not supported by flatten.hal.Intrinsics")


class _Streams:
    """Colour and depth straight from a device's sensors (a .db3 playback, or a
    software_device such as the rehearsal's), paired by timestamp into one frameset for
    rs.align.

    Not through rs.pipeline: its start races a playback (the first colour or depth frame
    is played before the other sensor has started, and the pair is lost about one run in
    three), its syncer hands the first pair over as two single frames, and it does not
    list software devices. A playback is paused while both sensors start and a full queue
    holds it back, so every recorded frame comes in order; a live device drops its oldest
    frame when the queue is full, as a camera does."""

    def __init__(self, rs, device, timeout_s: float, live: bool) -> None:
        import queue

        self.rs, self.timeout_s, self.live = rs, timeout_s, live
        self.device = device
        self.playback = None if live else device.as_playback()
        if self.playback is not None:
            self.playback.set_real_time(False)
        self.queue: queue.Queue = queue.Queue(maxsize=4 if not live else 8)
        self.closing = False
        self.sensors, self.profiles = [], {}
        for sensor in self.device.query_sensors():
            wanted = [p for p in sensor.get_stream_profiles() if p.stream_type() in (rs.stream.color, rs.stream.depth)]
            if wanted:
                sensor.open(wanted)
                self.sensors.append(sensor)
                for p in wanted:
                    self.profiles[p.stream_type()] = p
        if set(self.profiles) != {rs.stream.color, rs.stream.depth}:
            self.close()
            raise BackendError(f"the device needs a colour and a depth stream, has "
                               f"{sorted(str(k) for k in self.profiles)}")
        self.pending: list = []
        self.combine = rs.processing_block(lambda frame, source: source.frame_ready(
            source.allocate_composite_frame(self.pending)))
        self.combined = rs.frame_queue(2, keep_frames=True)
        self.combine.start(self.combined)
        self.held: dict = {rs.stream.color: [], rs.stream.depth: []}
        if self.playback is not None:
            self.playback.pause()
        for sensor in self.sensors:
            sensor.start(self._on_frame)
        if self.playback is not None:
            self.playback.resume()

    def _on_frame(self, frame) -> None:
        import queue

        frame.keep()
        while not self.closing:
            try:
                self.queue.put(frame, timeout=0.1)
                return
            except queue.Full:
                if self.live:  # a camera does not wait: the oldest frame goes
                    try:
                        self.queue.get_nowait()
                    except queue.Empty:
                        pass

    def next_frameset(self, not_before_ms: float | None = None):
        """The next colour + depth pair as one frameset (live: the next one whose colour
        timestamp is not before `not_before_ms`), or None when none comes within the timeout."""
        import queue

        rs = self.rs
        color_fps = self.profiles[rs.stream.color].fps()
        tolerance_ms = 500.0 / max(color_fps, 1)
        deadline = time.perf_counter() + self.timeout_s
        while True:
            try:
                frame = self.queue.get(timeout=max(deadline - time.perf_counter(), 0.001))
            except queue.Empty:
                return None
            kind = frame.get_profile().stream_type()
            other = rs.stream.depth if kind == rs.stream.color else rs.stream.color
            t = frame.get_timestamp()
            match = [f for f in self.held[other] if abs(f.get_timestamp() - t) <= tolerance_ms]
            if not match:
                self.held[kind].append(frame)
                del self.held[kind][:-8]
                continue
            partner = min(match, key=lambda f: abs(f.get_timestamp() - t))
            self.held[other] = [f for f in self.held[other] if f.get_timestamp() > partner.get_timestamp()]
            self.held[kind] = [f for f in self.held[kind] if f.get_timestamp() > t]
            color, depth = (frame, partner) if kind == rs.stream.color else (partner, frame)
            if not_before_ms is not None and color.get_timestamp() < not_before_ms:
                continue
            self.pending = [color, depth]
            self.combine.invoke(color)
            return self.combined.wait_for_frame(int(self.timeout_s * 1000)).as_frameset()

    def drop_queued(self) -> None:
        """Live: forget the frames that queued up (while the arm moved)."""
        import queue

        while True:
            try:
                self.queue.get_nowait()
            except queue.Empty:
                break
        for held in self.held.values():
            held.clear()

    def close(self) -> None:
        import queue

        self.closing = True
        while True:
            try:
                self.queue.get_nowait()
            except queue.Empty:
                break
        for sensor in self.sensors:
            for step in (sensor.stop, sensor.close):
                try:
                    step()
                except RuntimeError:
                    pass
        self.sensors = []


class RealSenseCamera(hal.Camera):
    """A live D435 by serial number, a `.db3` playback (config.playback), or a given
    device's sensors (`device`: a software_device, the rehearsal's)."""

    def __init__(self, config: CameraConfig, device: Any = None) -> None:
        rs = self.rs = import_realsense()
        self.config = config
        self.playback = config.playback is not None and device is None
        self.align = rs.align(rs.stream.color)
        self.frames_read = 0
        self.pipeline: Any = None  # a live camera's rs.pipeline
        self.player: _Streams | None = None  # a recording's or a given device's streams
        if self.playback or device is not None:
            try:
                if device is None:
                    device = rs.context().load_device(str(config.playback))
                self.player = _Streams(rs, device, config.timeout_s, live=not self.playback)
            except RuntimeError as err:
                what = f"play the recording {config.playback}" if self.playback else "start the device's sensors"
                raise BackendError(f"cannot {what} ({err})") from None
            device, color = self.player.device, self.player.profiles[rs.stream.color]
        else:
            device, color = self._start_live(rs, config)
        self.serial = device.get_info(rs.camera_info.serial_number)
        self.depth_scale = float(device.first_depth_sensor().get_depth_scale())
        try:
            self.intrinsics = intrinsics_from_realsense(color.as_video_stream_profile().get_intrinsics())
        except ValueError as err:
            self.close()
            raise BackendError(str(err)) from None
        self._global_time = False
        if not self.playback:  # and at least one frame: its clock domain says how to wait for the next
            frames = None
            for _ in range(max(config.warmup_frames, 1)):
                frames = self._next_live(None)
            if frames is None or not frames.get_color_frame():
                self.close()
                raise BackendError(f"the RealSense {self.serial} sent no frame within {config.timeout_s} s")
            self._global_time = (frames.get_color_frame().get_frame_timestamp_domain()
                                 == rs.timestamp_domain.global_time)

    def _start_live(self, rs, config: CameraConfig):
        serials = [d.get_info(rs.camera_info.serial_number) for d in rs.context().query_devices()]
        if not serials:
            raise BackendError("no RealSense camera connected (check the USB 3 cable; "
                               "or play a recording with backend.camera.playback=PATH.db3)")
        if config.serial and config.serial not in serials:
            raise BackendError(f"no RealSense camera with serial {config.serial!r}; connected: {', '.join(serials)}")
        if not config.serial and len(serials) > 1:
            raise BackendError(f"{len(serials)} RealSense cameras connected ({', '.join(serials)}): "
                               "pick one with backend.camera.serial")
        rs_config = rs.config()
        rs_config.enable_device(config.serial or serials[0])
        rs_config.enable_stream(rs.stream.color, config.width, config.height, rs.format.rgb8, config.fps)
        rs_config.enable_stream(rs.stream.depth, config.width, config.height, rs.format.z16, config.fps)
        self.pipeline = rs.pipeline()
        try:
            profile = self.pipeline.start(rs_config)
        except RuntimeError as err:
            raise BackendError(f"cannot start the RealSense camera ({err})") from None
        return profile.get_device(), profile.get_stream(rs.stream.color)

    def _next_live(self, not_before_ms: float | None):
        if self.pipeline is None:
            assert self.player is not None  # a camera without a pipeline plays its own streams
            return self.player.next_frameset(not_before_ms)
        while True:
            ok, frames = self.pipeline.try_wait_for_frames(int(self.config.timeout_s * 1000))
            if not ok:
                return None
            color = frames.get_color_frame()
            if not_before_ms is None or not color or color.get_timestamp() >= not_before_ms:
                return frames

    def image_size(self) -> tuple[int, int]:
        return self.intrinsics.width, self.intrinsics.height

    def capture(self) -> hal.Frame:
        """The next frame of a recording, or the live camera's first frame exposed after
        this call. Its base_T_cam is the identity: the workcell's observe() sets the
        calibrated chain, from the pose the arm reports after the capture."""
        rs = self.rs
        if self.playback:
            assert self.player is not None  # a playback has its streams
            frames = self.player.next_frameset()
            if frames is None:
                raise BackendError(f"the recording {self.config.playback} has no more frames "
                                   f"(played {self.frames_read}); record a longer one")
        else:
            # Frames reach the host some 2-3 periods after their exposure: the newest one
            # queued, or even the next to arrive, can show the arm still moving. With the
            # SDK's global time (a D435's default) a frame's timestamp is its exposure on
            # the host's clock: wait for one exposed after this call.
            requested_ms = time.time() * 1000.0
            if self.pipeline is not None:
                while self.pipeline.poll_for_frames():  # drop what queued up while the arm moved
                    pass
            else:
                assert self.player is not None  # a camera without a pipeline plays its own streams
                self.player.drop_queued()
            frames = self._next_live(requested_ms if self._global_time else None)
            if frames is None:
                raise BackendError(f"the RealSense {self.serial} sent no frame within {self.config.timeout_s} s")
        frames = self.align.process(frames)
        color, depth = frames.get_color_frame(), frames.get_depth_frame()
        if not color or not depth:
            raise BackendError("the RealSense frame set lacks colour or depth")
        self._global_time = color.get_frame_timestamp_domain() == rs.timestamp_domain.global_time
        rgb = np.asanyarray(color.get_data()).copy()
        if color.get_profile().format() == rs.format.bgr8:
            rgb = rgb[..., ::-1].copy()
        z = np.asanyarray(depth.get_data()).astype(np.float32) * self.depth_scale
        z[z <= 0] = np.nan
        self.frames_read += 1
        # the exposure on the host's clock where the SDK knows it, else the arrival
        stamp = float(color.get_timestamp()) / 1000.0 if self.playback or self._global_time else time.time()
        return hal.Frame(rgb=rgb, depth=z, intrinsics=self.intrinsics, base_T_cam=np.eye(4), stamp=stamp)

    def close(self) -> None:
        if self.player is not None:
            self.player.close()
            self.player = None
        if self.pipeline is not None:
            try:
                self.pipeline.stop()
            except RuntimeError:
                pass
            self.pipeline = None
