"""The workcell contract (flatten/hal.py), as every workcell keeps it: the synthetic one and both
simulators here, the real one against franky-sim in test_real_backend.py (the same checks). What the
procedure and the recorder rely on, and Gymnasium's checker on the environment built on it
(reset(seed) repeatable: the same seed gives the same trial)."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from flatten.backends import make_workcell
from flatten.config import compose_trial
from flatten.env import FlattenEnv
from flatten.hal import Frame, JointState, Workcell
from flatten.perception.segmentation import SegmentParams
from flatten.trial import ProtocolParams

WORKCELLS = ["synthetic", pytest.param("sapien", marks=pytest.mark.slow), pytest.param("pybullet", marks=pytest.mark.slow)]


@pytest.fixture(scope="module", params=WORKCELLS)
def cell(request):
    # operator=none: the flat towel, so that a reset costs a lay-flat and two captures; PyBullet's
    # on a 15 x 15 grid (the contract is the workcell's, not the grid's; a quarter of the solver's cost a step)
    coarse = ["backend.solver.resolution=15"] if request.param == "pybullet" else []
    _, spec = compose_trial([f"backend={request.param}", "operator=none", "protocol=quick", *coarse])
    with make_workcell(spec.backend, spec.backend_config, spec.operator) as workcell:
        yield workcell


def keeps_the_frame_contract(cell: Workcell) -> None:
    """observe(): a frame of the declared size, and the paper's chain for its pose."""
    cell.operator_steps.make_flat()
    frame = cell.observe()
    width, height = cell.camera.image_size()
    assert isinstance(frame, Frame) and frame.rgb.shape == (height, width, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth is None or frame.depth.shape == (height, width)
    assert (frame.intrinsics.width, frame.intrinsics.height) == (width, height)
    # the paper's chain: where the arm says it is, times the hand-eye mounting
    np.testing.assert_allclose(frame.base_T_cam, cell.arm.tool_pose() @ cell.tool_T_cam, atol=1e-6)
    assert cell.health() is None


def keeps_the_arm_contract(cell: Workcell, reaches_everywhere: bool = False) -> None:
    """press_refusal: one line for a press 3 m away; joint_state: 7 joints, the skeleton at the tool."""
    far = cell.arm.press_refusal(np.array([3.0, 0.0, cell.table_z]), np.array([1.0, 0.0, 0.0]), 0.08)
    if reaches_everywhere:  # an arm without a reach of its own may take every press
        assert far is None
    else:
        assert isinstance(far, str) and far and "\n" not in far
    joints = cell.arm.joint_state()
    if joints is not None:  # (the synthetic arm has none)
        assert isinstance(joints, JointState) and len(joints.names) == len(joints.positions) == 7
        np.testing.assert_allclose(joints.skeleton[-1], cell.arm.tool_pose()[:3, 3], atol=1e-6)


def test_observe_gives_a_frame_of_the_declared_size_and_the_calibrated_chain(cell: Workcell):
    keeps_the_frame_contract(cell)


def test_the_arm_refuses_in_one_line_and_reports_its_joints(cell: Workcell):
    keeps_the_arm_contract(cell, reaches_everywhere=cell.name == "synthetic")


def test_gymnasiums_checker_passes_on_the_environment_of_the_workcell(cell: Workcell):
    check_env(FlattenEnv(cell, ProtocolParams(max_steps=5, stop_at_flat=False), SegmentParams()), skip_render_check=True)
