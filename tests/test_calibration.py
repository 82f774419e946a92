"""Hand-eye calibration: the solver on exact synthetic data, its refusals, and the whole
procedure on the SAPIEN and PyBullet workcells (views rendered, corners found, mounting
recovered)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import REPO

from flatten.calibration import (
    BoardView,
    CalibrationError,
    CalibrationParams,
    Calibrator,
    Chessboard,
    check_motion,
    load_hand_eye,
    look_at,
    plan_views,
)
from flatten.cli.calibrate import BOARD_FILE
from flatten.geometry import invert, pose, rot_x, rot_z

TRUE_TOOL_T_CAM = pose(rot_z(0.05) @ rot_x(-0.03), [0.002, -0.07, -0.09])
BASE_T_BOARD = pose(rot_x(np.pi), [0.45, 0.1, 0.0])


def synthetic_views(n: int = 12, seed: int = 0) -> list[BoardView]:
    rng = np.random.default_rng(seed)
    target = BASE_T_BOARD[:3, 3]
    poses = plan_views(target, TRUE_TOOL_T_CAM, CalibrationParams(n_views=n, min_views=n), rng, lambda _: True)
    return [BoardView(p, invert(p @ TRUE_TOOL_T_CAM) @ BASE_T_BOARD, 0.05) for p in poses]


@pytest.mark.parametrize("method", ["tsai", "park", "horaud", "andreff", "daniilidis"])
def test_every_method_recovers_an_exact_mounting(method):
    result = Calibrator(Chessboard(), CalibrationParams(method=method)).solve(synthetic_views(), truth=TRUE_TOOL_T_CAM)
    assert result.error_vs_truth["translation_mm"] < 0.1
    assert result.error_vs_truth["rotation_deg"] < 0.01
    assert result.board_spread_mm < 0.1


def test_motion_without_two_rotation_axes_is_refused():
    eye = np.array([0.5, 0.0, 0.45])
    # every view rotated only about the optical axis: AX = XB is singular
    about_one_axis = [look_at(eye, [0.5, 0.0, 0.0], roll=r) @ invert(TRUE_TOOL_T_CAM) for r in np.linspace(-0.6, 0.6, 12)]
    with pytest.raises(CalibrationError, match="degenerate motion"):
        check_motion(about_one_axis, 10.0)
    translations_only = [pose(np.eye(3), [0.4 + 0.01 * k, 0.0, 0.4]) for k in range(12)]
    with pytest.raises(CalibrationError, match="degenerate motion: the calibration poses rotate"):
        check_motion(translations_only, 10.0)


def test_too_few_reachable_views_is_refused():
    params = CalibrationParams(n_views=12, min_views=12)
    with pytest.raises(CalibrationError, match=r"only \d+ of 12 calibration poses are reachable"):
        plan_views(np.zeros(3), TRUE_TOOL_T_CAM, params, np.random.default_rng(0), lambda p: p[0, 3] > 0.9)


def test_board_not_found_is_refused():
    blank = np.full((480, 640, 3), 200, np.uint8)

    class Frame:
        rgb = blank
        intrinsics = None

    calibrator = Calibrator(Chessboard(), CalibrationParams(n_views=10, min_views=10))
    poses = [np.eye(4)] * 10
    with pytest.raises(CalibrationError, match="found in only 0 of 10 views"):
        calibrator.collect(poses, lambda p: None, lambda: np.eye(4), lambda: Frame())


def test_bad_parameters_and_files_name_the_problem(tmp_path):
    with pytest.raises(ValueError, match="calibration.method must be one of"):
        CalibrationParams(method="magic")
    with pytest.raises(ValueError, match="n_views"):
        CalibrationParams(n_views=5, min_views=10)
    with pytest.raises(ValueError, match="not found"):
        load_hand_eye(tmp_path / "missing.yaml")
    (tmp_path / "bad.yaml").write_text("tool_T_cam: [[1, 2], [3, 4]]\n")
    with pytest.raises(ValueError, match="4x4"):
        load_hand_eye(tmp_path / "bad.yaml")


def test_chessboard_geometry_file():
    board = Chessboard.from_yaml(BOARD_FILE)
    assert board.pattern == (8, 5)
    assert board.object_points().shape == (40, 3)
    assert len(board.dark_squares()) == 27  # of 9 x 6 squares, the corner ones dark


def run_cli(module: str, *args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout)


def calibrate_and_check(backend: str, out, n_views: int = 12) -> dict:
    """`python -m flatten.calibrate` on a simulated backend; the mounting it writes is
    within 2 mm / 0.5 deg of the truth and moves a pixel's table point by < 3 mm."""
    done = run_cli("flatten.calibrate", f"backend={backend}", f"calibration.n_views={n_views}", f"out={out}")
    assert done.returncode == 0, done.stderr[-2000:]
    summary = yaml.safe_load(done.stdout.strip().splitlines()[-1])
    print(f"calibration on {backend}:", summary)
    written = yaml.safe_load((out / "hand_eye.yaml").read_text())
    assert written["n_views"] >= 10 and written["method"] == "park"
    assert written["error_vs_truth"]["translation_mm"] < 2.0
    assert written["error_vs_truth"]["rotation_deg"] < 0.5
    assert written["error_vs_truth"]["chain_error_mm"] < 3.0
    assert written["reprojection_px"]["max"] < 1.0
    return written


def test_calibration_on_sapien_end_to_end_then_a_trial_uses_the_file(tmp_path):
    calibrate_and_check("sapien", tmp_path)
    run_dir = tmp_path / "run"
    done = run_cli("flatten.run", "protocol=quick", "protocol.max_steps=1", f"calibration=file:{tmp_path / 'hand_eye.yaml'}",
                   f"hydra.run.dir={run_dir}")
    assert done.returncode == 0, done.stderr[-2000:]
    record = yaml.safe_load((run_dir / "results.json").read_text())
    assert record["config"]["calibration"].startswith("file:")
    assert record["steps"] == 1


def test_calibration_on_pybullet_end_to_end_and_the_file_drives_the_chain(tmp_path):
    pytest.importorskip("pybullet")
    from backends.panda import robot_model
    from backends.pybullet.config import PyBulletConfig
    from backends.pybullet.workcell import PyBulletWorkcell
    from flatten.operators import CrumpleStyle

    calibrate_and_check("pybullet", tmp_path)
    # observe() builds base_T_cam from the arm's pose and the calibration in use (the paper's chain)
    measured = load_hand_eye(tmp_path / "hand_eye.yaml")
    with PyBulletWorkcell(PyBulletConfig(), CrumpleStyle(name="test")) as cell:
        cell.tool_T_cam = measured
        frame = cell.observe()
        np.testing.assert_allclose(frame.base_T_cam, cell.arm.tool_pose() @ measured, atol=1e-9)
        assert np.linalg.norm(frame.base_T_cam[:3, 3] - cell.scene.base_T_cam()[:3, 3]) < 2e-3
        cell.tool_T_cam = robot_model.tool_T_cam() @ pose(rot_z(0.1), [0.01, 0.0, 0.0])  # a wrong mounting shows
        assert np.linalg.norm(cell.observe().base_T_cam[:3, 3] - cell.scene.base_T_cam()[:3, 3]) > 9e-3


def test_calibrate_refuses_bad_parameters_in_one_line():
    done = run_cli("flatten.calibrate", "calibration.method=magic")
    assert done.returncode == 2 and "calibration.method must be one of" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
