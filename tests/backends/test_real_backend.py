"""The real cell's backend against stand-ins that speak the real protocols: franky-sim
(a MuJoCo FR3 behind the libfranka protocol, on loopback) for the arm, and a `.db3`
recorded here with pyrealsense2's software_device for the camera."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from omegaconf import OmegaConf

franky = pytest.importorskip("franky", reason="franky-control is not installed")
rs = pytest.importorskip("pyrealsense2", reason="pyrealsense2 is not installed")
# franky-sim serves on 127.0.0.1:1337: with make test's two workers, these tests share one
pytestmark = pytest.mark.xdist_group("franky-sim")

from hydra import compose, initialize_config_dir

import flatten.cli.run
import flatten.job
from backends.panda import robot_model
from backends.panda.kinematics import ArmModel
from backends.real.camera import RealSenseCamera, intrinsics_from_realsense
from backends.real.config import CameraConfig, RealConfig
from backends.real.console import CellConsole, wrinkle_instructions
from backends.real.drivers import (
    ArmDriver,
    ConnectionLost,
    ImpedanceSession,
    Reading,
    Reflex,
)
from backends.real.safety import SafetyError
from backends.real.workcell import NO_CALIBRATION, RealWorkcell
from flatten import hal, synthetic
from flatten.backends import backend_config, make_workcell
from flatten.config import CONF_DIR, TrialSpec
from flatten.errors import UsageError
from flatten.operators import CrumpleStyle

FRANKY_SIM = Path(sys.executable).with_name("franky-sim")
TABLE_Z = 0.10  # the simulated FR3 stands on MuJoCo's floor: keep its hand well above it
OBSERVE_Q = [-0.1326, -0.5536, 0.1163, -2.507, 0.0659, 1.9557, 2.2979]  # camera 0.45 m over (0.45, 0)
SIZE = 720
FX = 1000.0  # the cloth spans about +-8 cm on the table from 0.35 m
COLOR_COEFFS = (0.02, -0.03, 0.0005, -0.0004, 0.004)
# franky-sim's FR3 has joint friction (fr3.xml frictionloss 1.137 Nm on joints 1-4, ...):
# feed 90 % of it forward, as one would measure and set it on a real arm
SIM_FRICTION = [1.0, 1.0, 1.0, 1.0, 0.7, 0.4, 0.2]
FAST = ["backend.safety.max_speed=0.2", "backend.press.move_speed=0.2", "backend.press.descend_speed=0.05",
        "backend.press.drag_speed=0.08", "backend.robot.joint_speed=0.3",
        "protocol.drag_distance_m=0.05", "backend.robot.friction_coulomb_nm=[" + ",".join(map(str, SIM_FRICTION)) + "]"]


# --- the stand-ins ---------------------------------------------------------------------------

def _die_with_parent() -> None:
    """In the child: SIGKILL when the test process goes, however it goes (a killed pytest
    would otherwise leave the simulator serving on 127.0.0.1:1337)."""
    import ctypes

    PR_SET_PDEATHSIG = 1
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


class Sim:
    """`franky-sim -s mujoco` as its own process (and process group) on loopback."""

    def __init__(self, log: Path, timeout: float = 90.0) -> None:
        if not FRANKY_SIM.exists():
            pytest.skip(f"franky-sim is not installed next to {sys.executable}")
        t0 = time.perf_counter()
        self.log = log
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        with open(log, "wb") as out:
            self.proc = subprocess.Popen([str(FRANKY_SIM), "-s", "mujoco"], stdout=out, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, env=env, start_new_session=True,
                                         preexec_fn=_die_with_parent)
        marker = "Connect to the server using '"
        while True:
            text = log.read_text(errors="replace")
            if marker in text:
                self.host = text.split(marker, 1)[1].split("'", 1)[0]
                break
            # installed but not serving is the simulator's failure, with what it printed
            if self.proc.poll() is not None:
                pytest.fail(f"franky-sim -s mujoco exited at start with {self.proc.returncode}; its output "
                            f"({log}):\n{text.strip()[-4000:]}")
            if time.perf_counter() - t0 > timeout:
                self.stop()
                pytest.fail(f"franky-sim did not start within {timeout:.0f} s; its output ({log}):\n"
                            f"{log.read_text(errors='replace').strip()[-4000:]}")
            time.sleep(0.1)
        self.startup_s = time.perf_counter() - t0

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait()

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.kill()


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    s = Sim(tmp_path_factory.mktemp("sim") / "franky-sim.log")
    yield s
    s.stop()


@pytest.fixture
def own_sim(tmp_path):
    s = Sim(tmp_path / "franky-sim.log")
    yield s
    s.stop()


def rs_intrinsics(model, coeffs=(0, 0, 0, 0, 0), fx=FX, fy=FX, size=SIZE):
    i = rs.intrinsics()
    i.width = i.height = size
    i.fx, i.fy, i.ppx, i.ppy = fx, fy, (size - 1) / 2, (size - 1) / 2 + 3.0
    i.model, i.coeffs = model, list(coeffs)
    return i


def camera_height() -> float:
    """Camera above the table at OBSERVE_Q (the Panda/FR3 kinematics of flatten)."""
    model = ArmModel(robot_model.panda_finger_urdf(), robot_model.TOOL_FRAME)
    return float((model.fk(np.array(OBSERVE_Q)) @ robot_model.tool_T_cam())[2, 3]) - TABLE_Z


def record_db3(path: Path, frames: list[tuple[np.ndarray, np.ndarray]], color_intr, depth_intr,
               depth_units: float = 0.001) -> None:
    """Colour (RGB8) + depth (Z16) frames through a software_device into a rosbag2 .db3."""
    dev = rs.software_device()
    dev.register_info(rs.camera_info.serial_number, "SYNTH0435")
    dev.register_info(rs.camera_info.name, "synthetic D435")
    depth_sensor, color_sensor = dev.add_sensor("Depth"), dev.add_sensor("Color")
    streams = []
    for sensor, kind, fmt, bpp, uid, intr in ((depth_sensor, rs.stream.depth, rs.format.z16, 2, 0, depth_intr),
                                                (color_sensor, rs.stream.color, rs.format.rgb8, 3, 1, color_intr)):
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid, vs.fmt, vs.bpp = kind, 0, uid, fmt, bpp
        vs.width, vs.height, vs.fps, vs.intrinsics = intr.width, intr.height, 30, intr
        streams.append(sensor.add_video_stream(vs))
    depth_profile, color_profile = streams
    depth_sensor.add_read_only_option(rs.option.depth_units, depth_units)
    identity = rs.extrinsics()
    identity.rotation, identity.translation = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], [0.0, 0.0, 0.0]
    depth_profile.register_extrinsics_to(color_profile, identity)  # rs.extrinsics() is all zeros
    recorder = rs.recorder(str(path), dev)
    depth_sensor.open(depth_profile)
    color_sensor.open(color_profile)
    depth_sensor.start(lambda f: None)
    color_sensor.start(lambda f: None)
    for k, (rgb, depth_m) in enumerate(frames):
        for sensor, profile, pixels, bpp in ((depth_sensor, depth_profile,
                                              np.round(depth_m / depth_units).astype(np.uint16), 2),
                                             (color_sensor, color_profile, np.ascontiguousarray(rgb), 3)):
            f = rs.software_video_frame()
            f.pixels, f.bpp, f.stride = pixels, bpp, bpp * pixels.shape[1]
            f.timestamp, f.frame_number = k * 1000.0 / 30, k
            f.domain = rs.timestamp_domain.hardware_clock
            f.profile = profile.as_video_stream_profile()
            if sensor is depth_sensor:
                f.depth_units = depth_units
            sensor.on_video_frame(f)
        time.sleep(0.03)
    for sensor in (depth_sensor, color_sensor):
        sensor.stop()
        sensor.close()
    del recorder  # the recording is written when the recorder goes


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """Frame 0 a flat cloth, then the example wrinkled cloth: enough for a quick trial
    (flat, wrinkled, 3 steps) and one spare."""
    rng = np.random.default_rng(7)
    scene = synthetic.example_scene()
    centre = np.mean(scene.polygon, axis=0)
    flat = synthetic.SyntheticScene(polygon=tuple(tuple(centre + 1.12 * (np.array(p) - centre))
                                                  for p in scene.polygon))
    depth = np.full((SIZE, SIZE), camera_height(), np.float32)
    frames = [(synthetic.render(flat, rng).rgb, depth)]
    frames += [(synthetic.render(scene, rng).rgb, depth) for _ in range(5)]
    path = tmp_path_factory.mktemp("rec") / "cloth.db3"
    record_db3(path, frames, rs_intrinsics(rs.distortion.brown_conrady, COLOR_COEFFS),
               rs_intrinsics(rs.distortion.brown_conrady))
    return path


@pytest.fixture(scope="module")
def hand_eye(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cal") / "hand_eye.yaml"
    path.write_text(yaml.safe_dump({"tool_T_cam": robot_model.tool_T_cam().tolist(), "method": "nominal"}))
    return path


def real_overrides(host: str, recording: Path, hand_eye: Path | None = None) -> list[str]:
    out = ["backend=real", "protocol=quick", "operator=alex", "method=proposed", "strip=false",
           f"backend.robot.host={host}", "backend.robot.realtime=ignore", "backend.confirm=auto",
           f"backend.camera.playback={recording}", f"backend.table_z={TABLE_Z}",
           "backend.robot.observe_q=[" + ",".join(map(str, OBSERVE_Q)) + "]", *FAST]
    if hand_eye is not None:
        out.append(f"calibration=file:{hand_eye}")
    return out


def compose_config(*overrides: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


class CellSpy:
    """Keeps the workcell run_job makes, to look at its motion log afterwards."""

    def __init__(self, monkeypatch, on_make=None) -> None:
        self.cell: RealWorkcell | None = None
        self.on_make = on_make

        def make(name, config, operator):
            self.cell = make_workcell(name, config, operator)
            if self.on_make:
                self.on_make(self.cell)
            return self.cell

        monkeypatch.setattr(flatten.job, "make_workcell", make)


def home_first(host: str, recording: Path) -> np.ndarray:
    """Put the simulated arm at the observe pose (tests must not depend on their order);
    its joint angles once settled."""
    spec = TrialSpec.from_config(compose_config(*real_overrides(host, recording)))
    from backends.real.arm import RealArm

    with make_workcell("real", spec.backend_config, spec.operator) as cell:
        assert isinstance(cell.arm, RealArm)
        cell.arm.home()
        time.sleep(0.5)
        return cell.arm.q()


def joint_angles(host: str) -> np.ndarray:
    """What the simulator reports, through a connection of its own."""
    from backends.real.drivers import FrankyDriver

    driver = FrankyDriver(host, "ignore")
    try:
        return driver.read().q
    finally:
        driver.close()


# --- the intrinsics adapter --------------------------------------------------------------------

def _grid_points() -> np.ndarray:
    xs, ys = np.meshgrid(np.linspace(-0.3, 0.3, 7), np.linspace(-0.3, 0.3, 7))
    return np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 1.0)]) * np.linspace(0.5, 1.5, 49)[:, None]


@pytest.mark.parametrize("model, coeffs, expected", [
    ("none", (0.1, 0.2, 0.0, 0.0, 0.0), "none"),
    ("brown_conrady", (0, 0, 0, 0, 0), "none"),
    ("brown_conrady", (0.08, -0.12, 0.0015, -0.0008, 0.03), "brown_conrady"),
    ("inverse_brown_conrady", (0, 0, 0, 0, 0), "none"),
    ("inverse_brown_conrady", (0.08, -0.12, 0.0, 0.0, 0.03), "brown_conrady"),
    ("modified_brown_conrady", (0.08, -0.12, 0.0, 0.0, 0.03), "brown_conrady"),
    ("inverse_brown_conrady", (0.08, -0.12, 0.0015, -0.0008, 0.03), "refused"),
    ("modified_brown_conrady", (0.08, -0.12, 0.0015, -0.0008, 0.03), "refused"),
    ("kannala_brandt4", (0.05, -0.01, 0.002, -0.0005, 0.0), "kannala_brandt4"),
    ("ftheta", (0.9, 0, 0, 0, 0), "refused"),
])
def test_intrinsics_adapter_matches_the_sdk(model, coeffs, expected):
    intr = rs_intrinsics(getattr(rs.distortion, model), coeffs, fx=612.3, fy=611.7, size=640)
    if expected == "kannala_brandt4" and "kannala_brandt4" not in hal.DistortionModel.__args__:
        expected = "refused"  # flatten.hal has no fisheye model yet
    if expected == "refused":
        with pytest.raises(ValueError) as err:
            intrinsics_from_realsense(intr)
        assert model in str(err.value) and "\n" not in str(err.value)
        return
    ours = intrinsics_from_realsense(intr)
    assert ours.model == expected
    assert (ours.width, ours.height, ours.fx, ours.fy) == (640, 640, pytest.approx(612.3), pytest.approx(611.7))
    points = _grid_points()
    sdk = np.array([rs.rs2_project_point_to_pixel(intr, list(map(float, p))) for p in points])
    np.testing.assert_allclose(ours.project(points), sdk, atol=0.01)


def test_playback_gives_the_recorded_frames_intrinsics_and_metres(recording):
    camera = RealSenseCamera(CameraConfig(playback=str(recording), timeout_s=1.0))
    try:
        intr = camera.intrinsics
        assert intr.model == "brown_conrady" and intr.fx == FX and intr.cy == (SIZE - 1) / 2 + 3.0
        np.testing.assert_allclose(intr.coeffs, COLOR_COEFFS, rtol=1e-6)  # float32 in the SDK
        first = camera.capture()
        assert first.rgb.shape == (SIZE, SIZE, 3) and first.depth.shape == (SIZE, SIZE)
        centre = first.depth[SIZE // 2 - 50:SIZE // 2 + 50, SIZE // 2 - 50:SIZE // 2 + 50]
        assert np.nanmedian(centre) == pytest.approx(camera_height(), abs=0.001)  # metres, 1 mm units
        for _ in range(5):
            camera.capture()
        with pytest.raises(hal.BackendError, match="no more frames"):
            camera.capture()
    finally:
        camera.close()


# --- the rehearsal camera (no simulator) --------------------------------------------------------

REHEARSAL = ["backend.camera.rehearsal=true", "backend.camera.width=640",
             "backend.camera.height=480", "backend.camera.fps=15", "backend.camera.warmup_frames=2"]


def test_rehearsal_frames_show_the_board_where_it_lies_and_come_after_the_capture_was_asked():
    """The drawn board projects where the true camera puts it (corners found to a tenth of a
    pixel), and with a latency the camera hands over a frame exposed after capture() was
    called, not the one in flight: its truth is the moving arm's pose after the call."""
    from backends.real.rehearsal import RehearsalCamera, true_mounting
    from flatten.calibration import Chessboard, detect_board
    from flatten.cli.calibrate import BOARD_FILE

    board = Chessboard.from_yaml(BOARD_FILE)
    t0 = time.time()
    speed = 0.05  # m/s along y
    down = np.eye(4)
    down[:3, :3] = np.diag([1.0, -1.0, -1.0])

    def tool_pose() -> np.ndarray:  # a tool sliding sideways at 0.35 m over the table
        T = down.copy()
        T[:3, 3] = [0.45, speed * (time.time() - t0), TABLE_Z + 0.35]
        return T

    latency = 0.25
    config = RealConfig.from_dict({"table_z": TABLE_Z, "camera": {"rehearsal": True, "width": 640, "height": 480,
                                                                   "fps": 15, "warmup_frames": 1,
                                                                   "rehearsal_latency_s": latency}}).camera
    camera = RehearsalCamera(config, tool_pose, TABLE_Z, latency)
    try:
        assert camera.camera.intrinsics.model == "none" and camera.intrinsics.fx == pytest.approx(608.3)
        base_T_board = camera.lay_chessboard(board, camera.view_centre(tool_pose()) + [0.0, 0.01, 0.0], 0.1)
        for _ in range(3):
            asked = time.time()
            frame = camera.capture()
            back = time.time()
            assert frame.stamp >= asked and back - frame.stamp >= latency - 0.01  # exposed after, handed late
            tool_at_exposure = frame.base_T_cam @ np.linalg.inv(true_mounting())
            assert tool_at_exposure[1, 3] == pytest.approx(speed * (frame.stamp - t0), abs=1e-4)
            corners = detect_board(frame.rgb, board)
            assert corners is not None
            in_cam = np.linalg.inv(frame.base_T_cam) @ base_T_board
            expected = frame.intrinsics.project(board.object_points() @ in_cam[:3, :3].T + in_cam[:3, 3])
            if np.linalg.norm(corners[0] - expected[0]) > np.linalg.norm(corners[0] - expected[-1]):
                expected = expected[::-1]  # OpenCV may start from the opposite corner
            assert np.abs(corners - expected).max() < 0.15, np.abs(corners - expected).max()
            # depth: the table plane as the (offset) depth imager sees it, aligned to colour by the SDK
            ray = frame.base_T_cam[:3, :3] @ frame.intrinsics.rays(np.array([[320.0, 240.0]]))[0]
            table_depth = (TABLE_Z - frame.base_T_cam[2, 3]) / ray[2]
            assert np.nanmedian(frame.depth[230:251, 310:331]) == pytest.approx(table_depth, abs=0.0015)
    finally:
        camera.close()


# --- config, operator prompts, reflexes (no simulator) --------------------------------------------

def test_config_refuses_what_leaves_the_envelope(recording):
    composed = OmegaConf.to_container(compose_config(*real_overrides("127.0.0.1", recording)).backend, resolve=True)
    values = {k: v for k, v in composed.items() if k != "name"}
    backend_config("real", values)
    cases = [
        ("press", "press_force", 50.0, "backend.press.press_force=50.0 exceeds backend.safety.max_press_force"),
        ("press", "drag_speed", 0.5, "backend.press.drag_speed=0.5 exceeds backend.safety.max_speed"),
        ("safety", "max_speed", 1.0, "backend.safety.max_speed must be in (0, 0.25] (a hard limit)"),
        ("safety", "max_press_force", 30.0, "backend.safety.max_press_force must be in (0, 20.0]"),
        ("robot", "collision_torque_nm", [90.0] * 7, "backend.robot.collision_torque_nm=90.0 exceeds"),
        ("robot", "driver", "ros", "backend.robot.driver must be franky or panda_py"),
        ("robot", "hots", "x", "unknown key backend.robot.hots"),
        ("camera", "playback", "/nowhere/x.db3", "no such recording"),
        ("camera", "width", 1000, "the rehearsal camera has the D435 profiles 1280x720, 848x480, 640x480; got"),
        ("camera", "rehearsal_latency_s", -0.1, "backend.camera.rehearsal_latency_s must be in [0, 1] s"),
    ]
    for group, key, value, message in cases:
        bad = {**values, group: {**values[group], key: value}}
        if key in ("width", "rehearsal_latency_s"):
            bad = {**bad, "camera": {**bad["camera"], "playback": None, "rehearsal": True}}
        with pytest.raises(UsageError, match=None) as err:
            backend_config("real", bad)
        assert message in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_operator_prompts_wait_for_the_person_or_answer_themselves():
    out = io.StringIO()
    CellConsole("ask", stdin=io.StringIO("\n"), stdout=out).confirm("lay the cloth flat")
    assert "lay the cloth flat" in out.getvalue() and "press Enter" in out.getvalue()
    with pytest.raises(hal.BackendError, match="backend.confirm=auto"):
        CellConsole("ask", stdin=io.StringIO(""), stdout=io.StringIO()).confirm("step 1")
    stdin = io.StringIO("never read\n")
    CellConsole("auto", stdin=stdin, stdout=io.StringIO()).confirm("step 1")
    assert stdin.tell() == 0
    style = CrumpleStyle(name="alex", family="folds", picks=(2, 2))
    a = wrinkle_instructions(style, np.random.default_rng(3))
    assert a == wrinkle_instructions(style, np.random.default_rng(3)) and a.count("lift") == 2
    # the paper's styles are palm gestures: the person is told where each palm goes and what it does
    palms = wrinkle_instructions(CrumpleStyle(name="gentle", gestures=(2, 2)), np.random.default_rng(3))
    assert palms.count("palms on the table") == 2 and "lift" not in palms


class FakeDriver(ArmDriver):
    """A driver that fails on cue, for the arm's error paths."""

    name = "fake"

    def __init__(self, fail_with: Exception | None, recover_ok: bool = True) -> None:
        self.fail_with, self.recover_ok = fail_with, recover_ok
        self.T = np.eye(4)
        self.T[:3, :3] = np.diag([1.0, -1.0, -1.0])
        self.T[:3, 3] = [0.45, 0.0, 0.35]
        self.recovered = self.stopped = 0

    def read(self) -> Reading:
        return Reading(O_T_EE=self.T.copy(), q=np.array(OBSERVE_Q), F_T_EE=np.eye(4), wrench=np.zeros(6))

    def set_collision(self, torque_nm, force_n) -> None:
        self.collision = (tuple(torque_nm), tuple(force_n))

    def move_joints(self, q, speed) -> None:
        pass

    def impedance(self, stiffness, error_clip, period, q_posture, friction) -> ImpedanceSession:
        driver = self

        class Session(ImpedanceSession):
            ticks = 0

            def set_target(self, O_T_EE, twist=None):
                driver.T = np.asarray(O_T_EE)

            def tick(self):
                self.ticks += 1
                if self.ticks == 20 and driver.fail_with is not None:
                    raise driver.fail_with
                return driver.read()

            def close(self):
                pass

        return Session()

    def stop(self) -> None:
        self.stopped += 1

    def recover(self) -> bool:
        self.recovered += 1
        return self.recover_ok


@pytest.mark.parametrize("error, kind", [(Reflex("cartesian_reflex"), None),
                                         (ConnectionLost("connection to the robot lost (UDP)"), "hardware")])
def test_reflexes_are_recovered_and_lost_connections_end_the_trial(error, kind, recording):
    from backends.real.arm import RealArm
    from backends.real.safety import Envelope

    config = RealConfig.from_dict({"table_z": TABLE_Z, "robot": {"control_period_s": 0.001},
                                   "press": {"move_speed": 0.1, "descend_speed": 0.1, "drag_speed": 0.1}})
    driver = FakeDriver(error)
    arm = RealArm(driver, config, Envelope(config.safety, config.table_z))
    assert driver.collision == (config.robot.collision_torque_nm, config.robot.collision_force_n)  # from config
    result = arm.press_drag(np.array([0.45, 0.0, TABLE_Z]), np.array([1.0, 0.0, 0.0]), 0.05)
    assert not result.completed
    if kind is None:
        assert driver.recovered == 1 and arm.trouble is None and "reflex" in result.message
        assert arm.press_drag(np.array([0.45, 0.0, TABLE_Z]), np.array([0.0, 1.0, 0.0]), 0.05).completed is False
    else:
        assert driver.recovered == 0 and arm.trouble.kind == kind and "connection" in arm.trouble.message


# --- against franky-sim -----------------------------------------------------------------------

def test_a_quick_trial_runs_through_franky_and_pyrealsense2(sim, recording, hand_eye, tmp_path, monkeypatch):
    spy = CellSpy(monkeypatch)
    t0 = time.perf_counter()
    record = flatten.job.run_job(compose_config(*real_overrides(sim.host, recording, hand_eye)), tmp_path)
    wall = time.perf_counter() - t0
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["stop_reason"] == record["stop_reason"] == "max_steps", record["stop_reason"]
    assert on_disk["steps"] == 3 and on_disk["backend"] == "real" and len(on_disk["actions"]) == 3
    cell = spy.cell
    assert len(cell.console.prompts) == 2  # step 1 and step 3, answered by backend.confirm=auto
    kinds = [m.kind for m in cell.arm.log]
    assert kinds == ["home", "home"] + ["press_drag", "home"] * 3, kinds
    drags = [m for m in cell.arm.log if m.kind == "press_drag"]
    for motion, action in zip(drags, on_disk["actions"]):
        c = {k: np.array(v) for k, v in motion.commanded.items() if isinstance(v, list)}
        assert motion.outcome == "ok" and not motion.dry_run
        np.testing.assert_allclose(c["start"], action["start_base"])
        press, drag, lift = motion.phase("press"), motion.phase("drag"), motion.phase("lift")
        # where the simulator reported the tool: at depth over the start, dragged to the
        # end along the commanded direction, lifted
        # (within 3 mm: the simulated joints have friction, the impedance no integrator)
        np.testing.assert_allclose(press[-1], c["press"], atol=0.003)
        np.testing.assert_allclose(drag[-1], c["drag_end"], atol=0.003)
        np.testing.assert_allclose(lift[-1][:2], c["lift"][:2], atol=0.003)
        assert lift[-1][2] > c["press"][2] + 0.03  # lifted clear (a fast move: it may not settle)
        assert np.linalg.norm(drag[-1][:2] - press[-1][:2]) == pytest.approx(0.05, abs=0.004)
        assert abs(drag[:, 2] - c["press"][2]).max() < 0.004  # the finger stayed down while dragging
        t = np.array([s[0] for s in motion.samples])
        p = np.array([s[2:5] for s in motion.samples])
        speed = np.linalg.norm(p[10:] - p[:-10], axis=1) / (t[10:] - t[:-10])  # over ~0.1 s
        # never much faster than asked (0.2 m/s peak), on the robot's clock: the path is
        # streamed in it, so a loaded machine (franky-sim ran at 0.87x real time beside two
        # busy cores) slows the path down instead of speeding it up on the robot. The lift's
        # peak is 0.237 m/s, loaded or not: it starts with the arm held up by the table above
        # its target, and catches up.
        assert speed.max() < 0.2 * 1.25
    for motion in cell.arm.log:
        if motion.kind == "home":
            np.testing.assert_allclose(motion.q_end, OBSERVE_Q, atol=0.005)
    # a played-back recording does not move with the arm: the view cannot follow the towel
    assert cell.arm.observe_over((0.5, 0.05)).startswith("a played-back recording (backend.camera.playback)")
    print(f"franky-sim start-up {sim.startup_s:.1f} s; quick trial {wall:.1f} s")


def test_out_of_envelope_commands_are_refused_and_nothing_moves(sim, recording):
    spec = TrialSpec.from_config(compose_config(*real_overrides(sim.host, recording)))
    with make_workcell("real", spec.backend_config, spec.operator) as cell:
        arm = cell.arm
        arm.home()
        time.sleep(0.5)  # let the simulated arm settle
        q0, n0 = arm.q(), len(arm.log)
        down = np.array([1.0, 0.0, 0.0])
        surface = np.array([0.45, 0.0, TABLE_Z])
        bad_drags = [
            (np.array([0.95, 0.0, TABLE_Z]), down, 0.05, "outside the workspace box (x must be"),
            (np.array([0.45, 0.5, TABLE_Z]), down, 0.05, "(y must be"),
            (surface, down, 0.5, "drag distance 0.500 m"),
            (surface, down, -0.02, "drag distance -0.020 m"),
            (np.array([0.70, 0.0, TABLE_Z]), down, 0.10, "press_drag (drag_end)"),  # the drag leaves the box
            (surface, np.array([0.6, 0.0, -0.8]), 0.05, "not a horizontal unit vector"),
            (surface, np.array([2.0, 0.0, 0.0]), 0.05, "not a horizontal unit vector"),
            (np.array([0.45, 0.0, TABLE_Z - 0.05]), down, 0.05, "(z must be"),  # pressing into the table
            (np.array([0.45, 0.0, TABLE_Z + 0.7]), down, 0.05, "(z must be"),
            (np.array([np.nan, 0.0, TABLE_Z]), down, 0.05, "not a finite 3-D point"),
        ]
        for start, direction, distance, reason in bad_drags:
            refusal = arm.press_refusal(start, direction, distance)  # what the procedure asks first
            assert refusal is not None and reason in refusal and cell.health() is None
            result = arm.press_drag(start, direction, distance)  # ... and press_drag refuses anyway
            assert not result.completed and reason in result.message, (reason, result.message)
            assert "\n" not in result.message and result.message.startswith("refused")
            assert cell.health() == result.message and cell.trouble_kind == "safety"
            arm.trouble = None  # the procedure would have ended the trial here
        assert arm.press_refusal(surface, down, 0.05) is None
        far = arm.tool_pose()
        far[:3, 3] = [0.45, 0.0, TABLE_Z + 0.9]
        tilted = arm.tool_pose()
        tilted[:3, :3] = tilted[:3, :3] @ np.array([[1, 0, 0], [0, 0.5, -0.866], [0, 0.866, 0.5]])
        for pose, reason in ((far, "outside the workspace box"), (tilted, "deg from straight down")):
            with pytest.raises(SafetyError, match="refused move_to") as err:
                arm.move_to(pose)
            assert reason in str(err.value) and not arm.reachable(pose)
        arm.observe_q = np.array([1.4, *OBSERVE_Q[1:]])  # a taught pose beside the table (y ~ 0.37 m)
        arm._observe_checked = False
        with pytest.raises(SafetyError, match="refused home"):
            arm.home()
        time.sleep(0.3)
        np.testing.assert_allclose(arm.q(), q0, atol=2e-3)  # the simulated arm did not move (a motion: cm)
        assert all(m.outcome.startswith("refused") for m in arm.log[n0:] if m.kind == "press_drag")
        assert not any(m.samples for m in arm.log[n0:])


def test_calibration_ground_truth_is_refused_without_a_nominal_mounting(sim, recording, tmp_path, monkeypatch):
    spy = CellSpy(monkeypatch)
    with pytest.raises(UsageError) as err:
        flatten.job.run_job(compose_config(*real_overrides(sim.host, recording)), tmp_path)
    assert str(err.value) == NO_CALIBRATION and "\n" not in NO_CALIBRATION
    assert spy.cell.arm.log == [] and spy.cell.console.prompts == []  # before any prompt or motion
    assert not (tmp_path / "results.json").exists()


def test_dry_run_runs_everything_but_motion(sim, recording, hand_eye, tmp_path, monkeypatch):
    q0 = home_first(sim.host, recording)
    spy = CellSpy(monkeypatch)
    record = flatten.job.run_job(compose_config(*real_overrides(sim.host, recording, hand_eye),
                                                "backend.dry_run=true"), tmp_path)
    assert record["stop_reason"] == "max_steps" and record["steps"] == 3
    log = spy.cell.arm.log
    assert [m.kind for m in log].count("press_drag") == 3
    assert all(m.dry_run and not m.samples for m in log)
    np.testing.assert_allclose(joint_angles(sim.host), q0, atol=2e-3)  # (the simulator settles by ~1e-3)


@pytest.fixture
def ctrl_c_reaches_python():
    """Python's own SIGINT handler, SIGINT unblocked, for the test's length: make test's
    pytest-xdist workers run with SIGINT ignored (SIG_IGN from their first test on: execnet's
    worker leaves Ctrl-C to the controlling process), so the trial ran on to max_steps there; a
    person's Ctrl-C at the cell's terminal reaches a process with Python's default handler."""
    handler = signal.signal(signal.SIGINT, signal.default_int_handler)
    mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    print(f"SIGINT before: handler {handler!r}, blocked {signal.SIGINT in mask}")
    yield
    signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    signal.signal(signal.SIGINT, handler)


def test_ctrl_c_stops_the_arm_and_keeps_the_trial(sim, recording, hand_eye, tmp_path, monkeypatch, ctrl_c_reaches_python):
    home_first(sim.host, recording)

    after = []

    def on_make(cell):
        press_drag = cell.arm.press_drag
        open_session = cell.arm.driver.impedance

        def impedance(*args, **kwargs):
            session = open_session(*args, **kwargs)
            tick, ticks = session.tick, [0]

            def tick_then_ctrl_c():
                ticks[0] += 1
                if ticks[0] == 300:  # Ctrl-C, mid-motion: sent from the control loop itself, not on a
                    os.kill(os.getpid(), signal.SIGINT)  # timer (under load a timer missed the motion)
                return tick()

            session.tick = tick_then_ctrl_c
            return session

        cell.arm.driver.impedance = impedance

        def interrupted(*args):
            result = press_drag(*args)
            after.append(cell.arm.q())
            time.sleep(0.3)
            after.append(cell.arm.q())
            return result

        cell.arm.press_drag = interrupted

    spy = CellSpy(monkeypatch, on_make)
    record = flatten.job.run_job(compose_config(*real_overrides(sim.host, recording, hand_eye)), tmp_path)
    on_disk = json.loads((tmp_path / "results.json").read_text())
    print("stop_reason:", on_disk["stop_reason"])
    assert "Ctrl-C" in on_disk["stop_reason"] and record["steps"] == 0 and on_disk["coverage"]
    arm = spy.cell.arm
    assert arm.trouble.kind == "interrupted" and spy.cell.trouble_kind == "interrupted"
    motion = arm.log[-1]
    assert motion.kind == "press_drag" and "Ctrl-C" in motion.outcome and motion.samples
    np.testing.assert_allclose(after[1], after[0], atol=2e-3)  # stopped, not still going
    with pytest.raises(hal.BackendError, match="not sent"):
        arm.home()  # nothing moves after Ctrl-C


def test_a_dropped_connection_ends_the_trial_with_a_clear_reason(own_sim, recording, hand_eye, tmp_path,
                                                                 monkeypatch):
    calls = []

    def on_make(cell):
        press_drag = cell.arm.press_drag

        def kill_on_second(*args):
            calls.append(time.perf_counter())
            if len(calls) == 2:
                threading.Timer(0.5, own_sim.kill).start()  # the simulator dies mid-motion
            return press_drag(*args)

        cell.arm.press_drag = kill_on_second

    spy = CellSpy(monkeypatch, on_make)
    record = flatten.job.run_job(compose_config(*real_overrides(own_sim.host, recording, hand_eye)), tmp_path)
    on_disk = json.loads((tmp_path / "results.json").read_text())
    print("stop_reason:", on_disk["stop_reason"])
    assert "connection to the robot lost" in on_disk["stop_reason"], on_disk["stop_reason"]
    assert "\n" not in on_disk["stop_reason"] and record["steps"] == 1 and len(on_disk["actions"]) == 1
    assert spy.cell.trouble_kind == "hardware"
    with pytest.raises(hal.BackendError, match="connection to the robot lost"):
        spy.cell.observe()


def test_a_connection_lost_while_homing_is_a_clear_one_line_error(own_sim, recording, hand_eye, tmp_path,
                                                                   monkeypatch):
    def on_make(cell):
        press_drag = cell.arm.press_drag

        def kill_after_first(*args):
            result = press_drag(*args)
            threading.Timer(0.3, own_sim.kill).start()  # dies during the joint motion home
            return result

        cell.arm.press_drag = kill_after_first

    CellSpy(monkeypatch, on_make)
    cfg = compose_config(*real_overrides(own_sim.host, recording, hand_eye))
    record = flatten.job.run_job(cfg, tmp_path)  # the trial's record is kept, with the reason
    message = record["stop_reason"]
    assert json.loads((tmp_path / "results.json").read_text())["stop_reason"] == message
    assert message.startswith("hardware: ") and record["steps"] == 0  # (step 1's drag is not looked at)
    print("error:", message)
    assert "connection to the robot lost" in message and "\n" not in message


# --- the dress rehearsal: franky-sim + the rehearsal camera -------------------------------------

def rehearsal_overrides(host: str) -> list[str]:
    """The rehearsal as the README runs it (a D435 profile the two cores here draw quickly)."""
    return ["backend=real", f"backend.robot.host={host}", "backend.robot.realtime=ignore", "backend.confirm=auto",
            f"backend.table_z={TABLE_Z}", "backend.robot.observe_q=[" + ",".join(map(str, OBSERVE_Q)) + "]",
            *REHEARSAL, *FAST]


def test_a_rehearsal_calibrates_through_the_real_drivers_and_presses_where_it_says(sim, tmp_path, monkeypatch):
    """flatten.calibrate backend=real against franky-sim and the rehearsal camera (frames
    handed over 70 ms after their exposure), then a trial from the file it wrote: the
    mounting it measures is the rehearsal's, and the presses land where the pixels the
    method chose are on the table."""
    from backends.real.rehearsal import true_mounting
    from flatten.calibration import compare_to_truth, load_hand_eye
    from flatten.cli import calibrate
    from flatten.geometry import pixel_to_base

    truth = true_mounting()
    cad = compare_to_truth(robot_model.tool_T_cam(), truth)
    assert cad["translation_mm"] > 3 and cad["rotation_deg"] > 1  # the aim is off: the solve must measure
    t0 = time.perf_counter()
    summary = calibrate.main([*rehearsal_overrides(sim.host), "calibration.n_views=8", "calibration.min_views=8",
                              f"out={tmp_path / 'cal'}"])
    calibration_s = time.perf_counter() - t0
    written = yaml.safe_load((tmp_path / "cal" / "hand_eye.yaml").read_text())
    assert summary["views"] == 8 and written["error_vs_truth"] == summary["error_vs_truth"] | {
        "chain_error_mm": summary["chain_error_mm"]}
    # where the views put the board agrees to a fraction of a millimetre (0.06 mm here; a
    # frame exposed before the arm had stopped, 0.25 s latency: 5.8 mm)
    assert summary["board_in_base_spread_mm"] < 1.0, summary
    error = compare_to_truth(load_hand_eye(tmp_path / "cal" / "hand_eye.yaml"), truth)  # not the file's own word
    assert error["translation_mm"] <= 2.0 and error["rotation_deg"] <= 0.5, error
    assert error["translation_mm"] == pytest.approx(summary["error_vs_truth"]["translation_mm"], abs=1e-3)

    frames: list[hal.Frame] = []

    def keep_frames(cell):
        observe = cell.observe

        def observed():
            frame = observe()
            frames.append(frame)
            return frame

        cell.observe = observed

    spy = CellSpy(monkeypatch, keep_frames)
    t0 = time.perf_counter()
    record = flatten.job.run_job(compose_config(*rehearsal_overrides(sim.host), "protocol=quick",
                                                "protocol.max_steps=2", "operator=alex", "method=proposed",
                                                "strip=false", f"calibration=file:{tmp_path / 'cal' / 'hand_eye.yaml'}"),
                                 tmp_path / "trial")
    trial_s = time.perf_counter() - t0
    cell = spy.cell
    assert cell.config.camera.rehearsal_latency_s == pytest.approx(0.07)  # the frame timing is on
    assert record["stop_reason"] == "max_steps" and record["steps"] == 2, record["stop_reason"]
    assert [m.kind for m in cell.arm.log] == ["home", "home"] + ["press_drag", "home"] * 2
    drags = [m for m in cell.arm.log if m.kind == "press_drag"]
    missed, touched = [], []
    for k, (action, motion) in enumerate(zip(record["actions"], drags), start=1):
        decided_on = frames[k]  # flat, wrinkled, after step 1: step k was decided on frame k
        seen = pixel_to_base(tuple(action["pixel"]), decided_on.intrinsics,
                             cell.rehearsal.device.truth_at(decided_on.stamp), TABLE_Z)
        missed.append(1e3 * np.linalg.norm(np.array(action["start_base"])[:2] - seen[:2]))
        touched.append(1e3 * np.linalg.norm(motion.phase("press")[-1][:2] - seen[:2]))  # + franky-sim's tracking
    assert max(missed) <= 2.0, missed
    assert max(touched) <= 2.0 + 3.0, touched  # (the existing trial test: tracking within 3 mm)
    print(f"rehearsed calibration {calibration_s:.1f} s: {summary['views']}/{summary['of']} views, error vs truth "
          f"{error['translation_mm']:.3f} mm {error['rotation_deg']:.4f} deg, chain {summary['chain_error_mm']} mm; "
          f"trial {trial_s:.1f} s: presses commanded {max(missed):.2f} mm and touched {max(touched):.2f} mm "
          "from the chosen pixels' table points")


def test_a_rehearsal_says_in_one_line_when_the_envelope_refuses_the_views(sim, tmp_path, monkeypatch):
    """Views tilted past backend.safety.max_tilt_deg are refused while planning: one line
    saying what to change, no view sent, nothing written (backends/real/README.md: when a view is refused)."""
    from flatten.calibration import CalibrationError
    from flatten.cli import calibrate

    cells = []
    monkeypatch.setattr("backends.real.workcell.RealWorkcell",  # what the real backend's SPEC builds
                        lambda config, operator: cells.append(RealWorkcell(config, operator)) or cells[-1])
    with pytest.raises(CalibrationError) as err:
        calibrate.main([*rehearsal_overrides(sim.host), "calibration.tilt_deg=[40,44]", f"out={tmp_path / 'cal'}"])
    message = str(err.value)
    assert message.startswith("only 0 of 14 calibration poses are reachable") and "calibration.tilt_deg" in message
    assert "\n" not in message and not (tmp_path / "cal").exists()
    assert [m.kind for m in cells[0].arm.log] == ["home"]  # the observe pose, no view


def test_the_real_arm_reports_its_joints_for_the_recordings():
    """The recorder logs /arm/joints and the skeleton through Arm.joint_state(): on the real
    arm, the driver's joint reading and forward kinematics of the FR3 + finger model."""
    from backends.real.arm import RealArm
    from backends.real.safety import Envelope

    config = RealConfig.from_dict({"table_z": TABLE_Z})
    driver = FakeDriver(None)
    arm = RealArm(driver, config, Envelope(config.safety, TABLE_Z))
    joints = arm.joint_state()
    assert len(joints.names) == 7 and joints.names[0].endswith("joint1")
    np.testing.assert_array_equal(joints.positions, OBSERVE_Q)
    assert joints.skeleton.shape == (9, 3)  # the base, 7 joints, the tool
    np.testing.assert_allclose(joints.skeleton[-1], arm.tool_pose()[:3, 3])
    np.testing.assert_allclose(joints.skeleton[0], 0.0)
    assert 0.3 < joints.skeleton[4, 2] < 0.7  # the elbow of the observe posture, above the base


def test_the_real_workcell_keeps_the_workcell_contract(sim, hand_eye):
    """The checks of test_contract.py, on the real backend against franky-sim and the rehearsal
    camera (Gymnasium's checker is left out here: each of its resets is a person's two steps)."""
    from test_contract import keeps_the_arm_contract, keeps_the_frame_contract

    spec = TrialSpec.from_config(compose_config(*rehearsal_overrides(sim.host), f"calibration=file:{hand_eye}"))
    with make_workcell("real", spec.backend_config, spec.operator) as cell:
        assert spec.hand_eye is not None
        cell.tool_T_cam = spec.hand_eye
        keeps_the_frame_contract(cell)
        keeps_the_arm_contract(cell)


# --- the view following the towel on the real cell ----------------------------------------------

class JointDriver(FakeDriver):
    """A driver whose arm goes where it is sent in joint space, for the observe pose's moves."""

    def __init__(self) -> None:
        super().__init__(None)
        self.q = np.array(OBSERVE_Q)
        self.sent: list[np.ndarray] = []

    def read(self) -> Reading:
        return Reading(O_T_EE=self.T.copy(), q=self.q.copy(), F_T_EE=np.eye(4), wrench=np.zeros(6))

    def move_joints(self, q, speed) -> None:
        self.q = np.asarray(q, float).copy()
        self.sent.append(self.q)


def follow_arm(**robot):
    from backends.real.arm import RealArm
    from backends.real.safety import Envelope

    values = {"table_z": TABLE_Z, "robot": {"observe_q": OBSERVE_Q, "observe_region_x": [0.40, 0.60], **robot}}
    config = RealConfig.from_dict(values)
    arm = RealArm(JointDriver(), config, Envelope(config.safety, TABLE_Z))
    return arm


def centre_seen(arm, q) -> np.ndarray:
    """The table point on the camera's optical axis at joint angles q (the CAD mounting)."""
    from flatten.geometry import ray_plane

    base_T_cam = arm.observe_tool_pose(q) @ robot_model.tool_T_cam()
    hit = ray_plane(base_T_cam[:3, 3], base_T_cam[:3, 2], TABLE_Z)
    assert hit is not None
    return hit[:2]


def test_the_real_observe_pose_moves_over_the_cloth_within_its_region_and_the_envelope():
    """protocol.view=follow on the real arm: the taught observe pose moved sideways, its height
    and orientation kept, puts the camera's optical axis over the asked point (inverse
    kinematics on the FR3 model, home() sends those joint angles); beyond
    backend.robot.observe_region it stops at the edge; a pose the envelope refuses, a dry run,
    an uncalibrated camera and a played-back recording each keep the pose and say why in one line."""
    arm = follow_arm()
    arm.camera_mount = robot_model.tool_T_cam
    taught = arm.observe_tool_pose()
    np.testing.assert_allclose(centre_seen(arm, arm.observe_q), (0.45, 0.0), atol=2e-3)  # the test's pose
    assert arm.observe_over((0.52, -0.06)) is None
    arm.home()
    q = arm.driver.sent[-1]
    np.testing.assert_allclose(centre_seen(arm, q), (0.52, -0.06), atol=1e-4)
    moved = arm.observe_tool_pose(q)
    np.testing.assert_allclose(moved[:3, :3], taught[:3, :3], atol=1e-4)  # the same orientation
    assert moved[2, 3] == pytest.approx(taught[2, 3], abs=1e-5)  # at the same height
    assert arm.log[-1].commanded["q"] == pytest.approx(list(q))
    # beyond the region (x up to 0.60 here): to its edge, and then it says so
    assert arm.observe_over((0.80, 0.0)) is None
    arm.home()
    np.testing.assert_allclose(centre_seen(arm, arm.driver.sent[-1]), (0.60, 0.0), atol=1e-4)
    edge = arm.observe_over((0.90, 0.0))
    assert "edge of backend.robot.observe_region" in edge and "\n" not in edge
    assert arm.observe_over(None) is None  # back to the taught pose
    arm.home()
    np.testing.assert_allclose(arm.driver.sent[-1], OBSERVE_Q)

    narrow = follow_arm(observe_region_y=[-0.3, 0.3])
    narrow.camera_mount = robot_model.tool_T_cam
    narrow.envelope.upper[1] = 0.1  # (safety.workspace_y up to 0.1 m)
    refusal = narrow.observe_over((0.45, 0.25))
    assert refusal.startswith("refused the observe pose over (0.450, 0.250) m") and "workspace box" in refusal
    narrow.home()
    np.testing.assert_allclose(narrow.driver.sent[-1], OBSERVE_Q)  # kept

    dry = follow_arm()
    dry.camera_mount, dry.dry_run = robot_model.tool_T_cam, True
    assert dry.observe_over((0.5, 0.0)).startswith("dry run: the observe pose over (0.500, 0.000) m checks out")
    assert follow_arm().observe_over((0.5, 0.0)) == "no hand-eye calibration loaded: the observe pose stays the taught one"
    away = follow_arm(observe_region_x=[0.50, 0.60])
    away.camera_mount = robot_model.tool_T_cam
    assert "outside backend.robot.observe_region_x" in away.observe_over((0.55, 0.0))


def test_the_real_region_is_checked_in_one_line():
    with pytest.raises(UsageError, match=r"^backend.robot.observe_region_x must be \[min, max\] in m"):
        RealConfig.from_dict({"robot": {"observe_region_x": [0.6, 0.4]}})
    with pytest.raises(UsageError, match=r"^backend.robot.observe_region_y must be \[min, max\] in m"):
        RealConfig.from_dict({"robot": {"observe_region_y": [0.1]}})


def test_a_rehearsal_view_follows_a_towel_laid_off_its_centre(sim, tmp_path, monkeypatch):
    """The rehearsal's person lays the towel 8 cm off the taught view (towards +x and -y):
    with protocol.view=follow the observe pose moves over it through the hand-eye file, so
    the recorded view centres come to the towel's centre within the follow tolerance (3 cm),
    and franky-sim's arm reports the joints it was sent. A played-back recording keeps the
    taught pose (test_a_quick_trial_runs_through_franky_and_pyrealsense2)."""
    from backends.real.rehearsal import true_mounting

    cal = tmp_path / "hand_eye.yaml"
    cal.write_text(yaml.safe_dump({"tool_T_cam": true_mounting().tolist(), "method": "nominal"}))
    offset = np.array([0.06, -0.05, 0.0])
    laid: list[np.ndarray] = []

    def off_centre(cell):
        lay = cell.rehearsal.lay_towel

        def lay_off(centre, wrinkled, seed):
            laid.append(np.asarray(centre, float) + offset)
            lay(laid[-1], wrinkled, seed)

        cell.rehearsal.lay_towel = lay_off

    spy = CellSpy(monkeypatch, off_centre)
    record = flatten.job.run_job(compose_config(*rehearsal_overrides(sim.host), "protocol=quick",
                                                "protocol.max_steps=1", "operator=alex", "method=proposed",
                                                "strip=false", "backend.robot.observe_region_x=[0.40,0.60]",
                                                f"calibration=file:{cal}"), tmp_path / "trial")
    assert record["stop_reason"] in ("max_steps", "flat"), record["stop_reason"]
    centres = np.array(json.loads((tmp_path / "trial" / "results.json").read_text())["view_centre"])
    towel = laid[0][:2]
    print(f"towel laid at {towel.round(3)}; view centres {centres.round(3).tolist()}")
    assert np.linalg.norm(centres[0] - towel) <= 0.03  # the first look already moved over it
    homes = [m for m in spy.cell.arm.log if m.kind == "home"]
    assert not np.allclose(homes[-1].commanded["q"], OBSERVE_Q, atol=0.01)
    np.testing.assert_allclose(homes[-1].q_end, homes[-1].commanded["q"], atol=0.005)
