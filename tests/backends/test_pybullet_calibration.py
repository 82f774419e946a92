"""PyBullet's intrinsics adapter: a marker at a known 3D point renders where
`Intrinsics.project` says (what hand-eye calibration on PyBullet relies on, issue 5; the
calibration itself: tests/test_calibration.py)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")


@pytest.fixture(scope="module")
def scene_and_arm():
    from backends.pybullet.arm import BulletArm
    from backends.pybullet.scene import BulletScene

    scene = BulletScene()
    arm = BulletArm(scene)
    arm.reset()
    yield scene, arm
    scene.close()


def test_marker_at_a_known_point_renders_where_projected(scene_and_arm):
    scene, arm = scene_and_arm
    base_T_cam = scene.base_T_cam()
    np.testing.assert_allclose(base_T_cam, arm.camera_pose(), atol=1e-5)
    np.testing.assert_allclose(base_T_cam, arm.observe_camera_pose(), atol=1e-4)
    K = scene.intrinsics()
    assert (K.width, K.height) == (720, 720)
    assert K.fx == pytest.approx(360 / np.tan(np.deg2rad(30)), rel=1e-4)
    assert (K.cx, K.cy) == (360.0, 359.0)  # TinyRenderer: see backends/pybullet/scene.py
    for cam_P in ([0.0, 0.0, 0.3], [0.06, -0.04, 0.3], [-0.08, 0.07, 0.25], [0.1, 0.09, 0.35]):
        cam_P = np.array(cam_P)
        marker = scene.add_marker((base_T_cam @ np.r_[cam_P, 1.0])[:3], radius=0.004)
        try:
            _, seg = scene.capture()
        finally:
            scene.clear_markers()
        v, u = np.nonzero(seg == marker)
        assert len(u) > 50
        expected = K.project(cam_P)[0]
        print(f"marker at {cam_P}: centroid ({u.mean():.2f}, {v.mean():.2f}), projected "
              f"({expected[0]:.2f}, {expected[1]:.2f})")
        np.testing.assert_allclose([u.mean(), v.mean()], expected, atol=0.3)  # the issue asks for 1 px
