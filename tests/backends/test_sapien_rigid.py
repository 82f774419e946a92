"""The rigid SAPIEN workcell: robot model, impedance control, camera, rendering, press-drag.

One scene per module: the first render of a process compiles shaders (a few seconds on
lavapipe). The controller tests at the top need only Pinocchio.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
import pinocchio as pin
import pytest

from backends.panda import robot_model
from backends.panda.kinematics import ArmModel, IKError
from backends.sim.control import CartesianImpedanceController
from backends.sim.gains import ImpedanceGains


@pytest.fixture(scope="module")
def model() -> ArmModel:
    return ArmModel(robot_model.panda_finger_urdf(), robot_model.TOOL_FRAME)


# --- robot model and controller (Pinocchio only) --------------------------------------------

def test_combined_urdf_has_arm_and_finger_with_absolute_meshes():
    path = robot_model.panda_finger_urdf()
    root = ET.parse(path).getroot()
    links = {link.get("name") for link in root.iter("link")}
    assert {f"panda_link{i}" for i in range(9)} <= links
    assert {"finger_base", "finger_rod", "finger_tip", "camera_optical"} <= links
    assert not links & {"panda_hand", "panda_leftfinger", "panda_rightfinger"}
    meshes = [m.get("filename") for m in root.iter("mesh")]
    assert meshes and all(Path(m).is_absolute() and Path(m).is_file() for m in meshes)
    assert robot_model.panda_finger_urdf() == path  # cached by content


def test_tool_and_camera_frames(model):
    q = robot_model.Q_READY
    base_T_flange = model.fk(q, robot_model.FLANGE_FRAME)
    base_T_tool = model.fk(q)
    np.testing.assert_allclose(base_T_flange @ robot_model.flange_T_tool(), base_T_tool,
                               atol=1e-9)
    # the ball centre is 0.11 m out along the flange z axis (plate 0.01 + rod 0.10)
    flange_p_tool = np.linalg.inv(base_T_flange) @ np.r_[base_T_tool[:3, 3], 1.0]
    np.testing.assert_allclose(flange_p_tool[:3], [0, 0, 0.11], atol=1e-9)
    np.testing.assert_allclose(base_T_tool @ robot_model.tool_T_cam(),
                               model.fk(q, robot_model.CAMERA_FRAME), atol=1e-9)


def test_ik_round_trip(model):
    rng = np.random.default_rng(0)
    for _ in range(5):
        q_true = robot_model.Q_READY + rng.uniform(-0.4, 0.4, 7)
        q_true = model.clip_q(q_true, 0.05)
        target = model.fk(q_true)
        q = model.solve_ik(target, robot_model.Q_READY)
        np.testing.assert_allclose(model.fk(q), target, atol=1e-4)
    with pytest.raises(IKError):
        far = model.fk(robot_model.Q_READY)
        far[:3, 3] = [2.0, 0.0, 0.5]  # out of reach
        model.solve_ik(far, robot_model.Q_READY, max_iters=100)


def test_ik_gives_up_early_on_a_target_out_of_reach(model):
    """A reach check solves IK from several seeds and turns: a target the arm cannot reach
    stops making progress within a few dozen iterations, and the solver stops there."""
    far = model.fk(robot_model.Q_READY)
    far[:3, 3] = [1.2, 0.3, 0.0]
    with pytest.raises(IKError, match=r"in (\d+) iterations") as err:
        model.solve_ik(far, robot_model.Q_READY, max_iters=400)
    spent = int(err.value.args[0].split(" in ")[1].split()[0])
    print(f"\nIK out of reach: gave up after {spent} of 400 iterations")
    assert spent < 200


@pytest.mark.parametrize("nullspace", ["dynamic", "pinv"])
def test_controller_torque_is_the_impedance_law(model, nullspace):
    """tau = J^T F + N^T tau0 + nle, F = K e + D (xd_des - xd) + Lambda a_des, D = zeta (A K1 +
    K1 A) with A = sqrt(Lambda), Lambda = (J M^-1 J^T)^-1: the controller's compact arithmetic
    against the same law written out with full matrices."""
    gains = ImpedanceGains(nullspace=nullspace, max_force=1e9, max_moment=1e9, max_torque_rate=None)
    ctrl = CartesianImpedanceController(model, gains, q_nullspace=robot_model.Q_READY)
    rng = np.random.default_rng(3)
    q = model.clip_q(robot_model.Q_READY + rng.uniform(-0.3, 0.3, 7), 0.05)
    qd = rng.uniform(-0.2, 0.2, 7)
    target = model.fk(robot_model.Q_READY)
    target[:3, 3] += [0.02, -0.01, 0.03]
    twist, accel = rng.uniform(-0.1, 0.1, 6), rng.uniform(-0.5, 0.5, 6)
    tau = ctrl.torque(q, qd, target, twist, target_accel=accel)

    M, J = model.mass_matrix(q), model.jacobian(q)
    Minv = np.linalg.inv(M)
    Lam = np.linalg.inv(J @ Minv @ J.T + 1e-6 * np.eye(6))
    w, v = np.linalg.eigh(Lam)
    A = v @ np.diag(np.sqrt(w)) @ v.T
    K1 = np.diag(np.sqrt(gains.stiffness))
    D = gains.damping_ratio * (A @ K1 + K1 @ A)
    from backends.panda.kinematics import pose_error

    F = gains.stiffness * pose_error(model.fk(q), target) + D @ (twist - J @ qd) + Lam @ accel
    kn = gains.nullspace_stiffness
    tau0 = kn * (robot_model.Q_READY - q) - 2 * np.sqrt(kn) * qd
    N = np.eye(7) - (J.T @ Lam @ J @ Minv if nullspace == "dynamic" else J.T @ np.linalg.pinv(J, rcond=1e-4).T)
    expected = J.T @ F + N @ tau0 + model.nle(q, qd)
    np.testing.assert_allclose(tau, np.clip(expected, -model.effort_limit, model.effort_limit), rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize("nullspace", ["dynamic", "pinv"])
def test_impedance_tracks_target_in_pinocchio_dynamics(model, nullspace):
    """Integrate the model's own forward dynamics (ABA) under the controller."""
    gains = ImpedanceGains(nullspace=nullspace)
    ctrl = CartesianImpedanceController(model, gains, q_nullspace=robot_model.Q_READY)
    q = robot_model.Q_READY.copy()
    v = np.zeros(7)
    target = model.fk(q)
    target[:3, 3] += [0.03, -0.02, -0.04]
    dt = 1e-3
    for _ in range(1500):
        tau = ctrl.torque(q, v, target, dt=dt)
        a = pin.aba(model.model, model.data, q, v, tau)
        v = v + dt * a
        q = pin.integrate(model.model, q, dt * v)
    assert np.linalg.norm(ctrl.state.pose_error[:3]) < 1e-3
    assert np.linalg.norm(ctrl.state.pose_error[3:]) < 1e-2
    assert np.all(np.abs(ctrl.state.tau) <= model.effort_limit + 1e-9)


def test_wrench_and_torque_saturation(model):
    gains = ImpedanceGains(max_force=10.0, max_moment=1.0, torque_scale=0.5,
                           wrench_limit=[np.inf, np.inf, 3.0, np.inf, np.inf, np.inf],
                           max_torque_rate=None)
    ctrl = CartesianImpedanceController(model, gains)
    q = robot_model.Q_READY
    target = model.fk(q)
    target[:3, 3] += [0.5, 0.0, -0.5]  # huge error
    target[:3, :3] = target[:3, :3] @ pin.exp3(np.array([0.0, 0.0, 1.0]))
    tau = ctrl.torque(q, np.zeros(7), target)
    F = ctrl.state.wrench
    assert np.linalg.norm(F[:3]) <= 10.0 + 1e-9
    assert abs(F[2]) <= 3.0 + 1e-9
    assert np.linalg.norm(F[3:]) <= 1.0 + 1e-9
    assert np.all(np.abs(tau) <= 0.5 * model.effort_limit + 1e-9)


def test_the_table_holds_any_towel_the_arm_can_still_touch(model):
    """A towel the finger can still press on lies within its diagonal (0.35 sqrt 2 = 0.5 m) of
    a reachable press point; in front of the robot's base (x >= 0.15 m) every press the arm
    reaches with a vertical finger (IK from the ready pose, one of four yaws) must lie that far
    inside the cell's table, on both engines' shared scene, so that no towel hangs over an edge
    (Bullet's towel blows up there). Also prints the reach."""
    from backends.sim.arm_poses import PRESS_YAWS, look_down_pose
    from backends.sim_scene import SimSceneConfig
    from flatten.cloth import ClothSpec

    table = SimSceneConfig()
    diagonal = ClothSpec().size_m * np.sqrt(2.0)
    z = table.table_top_z + robot_model.BALL_RADIUS + 0.001

    def reached(x: float, y: float) -> bool:
        for yaw in PRESS_YAWS:
            try:
                model.solve_ik(look_down_pose([x, y, z], (np.cos(yaw), np.sin(yaw), 0.0)), robot_model.Q_READY)
                return True
            except IKError:
                continue
        return False

    grid = [(x, y) for x in np.arange(0.15, 1.0, 0.05) for y in np.arange(0.0, 1.0, 0.05)]  # (symmetric in y)
    reach = np.array([p for p in grid if reached(*p)])
    far_x, far_y = reach[:, 0].max(), reach[:, 1].max()
    print(f"\nreached {len(reach)} of {len(grid)} presses: x up to {far_x:.2f} m, |y| up to {far_y:.2f} m, "
          f"{np.hypot(reach[:, 0], reach[:, 1]).max():.2f} m from the base; table x {table.table_x}, y {table.table_y}")
    assert far_x > 0.6 and far_y > 0.6  # (the sweep found the Panda's reach)
    assert far_x + diagonal <= table.table_x[1]
    assert far_y + diagonal <= min(-table.table_y[0], table.table_y[1])


# --- the SAPIEN scene -------------------------------------------------------------------------

def _wrinkled_cloth(centre, size=0.35, n=36):
    xs = np.linspace(-size / 2, size / 2, n)
    X, Y = np.meshgrid(xs, xs)
    Z = 0.0015 + 0.006 * np.exp(-((0.8 * X + 0.6 * Y) / 0.015) ** 2)
    V = np.stack([X + centre[0], Y + centre[1], Z + centre[2]], -1).reshape(-1, 3)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[:-1, 1:], idx[1:, 1:]
    F = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3),  # counter-clockwise from +z
                        np.stack([b, c, d], -1).reshape(-1, 3)])
    return V, F


@pytest.fixture(scope="module")
def cell():
    # SAPIEN is asked for here, by the tests that need its scene, so the Pinocchio tests above run without it
    pytest.importorskip("sapien")
    from backends.sapien.arm import SapienArm
    from backends.sapien.scene import SapienWorkcellScene

    scene = SapienWorkcellScene()
    arm = SapienArm(scene)
    arm.reset()
    return scene, arm


def test_sapien_and_pinocchio_agree_on_kinematics(cell, model):
    scene, arm = cell
    rng = np.random.default_rng(1)
    try:
        for _ in range(3):
            q = model.clip_q(robot_model.Q_READY + rng.uniform(-0.5, 0.5, 7), 0.05)
            scene.robot.set_qpos(q.astype(np.float32))
            for name in (robot_model.TOOL_FRAME, robot_model.CAMERA_FRAME):
                np.testing.assert_allclose(scene.link_pose(name), model.fk(q, name), atol=2e-5)
            # PhysX's passive forces match Pinocchio's gravity + Coriolis
            np.testing.assert_allclose(
                scene.robot.compute_passive_force(True, True), model.nle(q, np.zeros(7)),
                atol=1e-3)
    finally:
        arm.reset()


def test_camera_convention_point_ahead_projects_to_principal_point(cell):
    scene, arm = cell
    arm.reset()
    base_T_cam = scene.base_T_cam()
    np.testing.assert_allclose(base_T_cam, arm.camera_pose(), atol=1e-5)
    np.testing.assert_allclose(base_T_cam, arm.observe_camera_pose(), atol=1e-4)
    # observe pose: optical axis straight down, image up = +x (away from the robot)
    np.testing.assert_allclose(base_T_cam[:3, 2], [0, 0, -1], atol=1e-4)
    np.testing.assert_allclose(base_T_cam[:3, 1], [-1, 0, 0], atol=1e-4)
    K = scene.intrinsics()
    assert (K.width, K.height) == (720, 720)
    assert K.fx == pytest.approx(360 / np.tan(np.deg2rad(30)), rel=1e-4)
    assert (K.cx, K.cy) == (359.5, 359.5)
    for cam_P in ([0.0, 0.0, 0.3], [0.06, -0.04, 0.3], [-0.08, 0.07, 0.25]):
        cam_P = np.array(cam_P)
        marker = scene.add_marker((base_T_cam @ np.r_[cam_P, 1.0])[:3], radius=0.004)
        marker_id = marker.per_scene_id  # reads 0 once the entity left the scene
        try:
            scene.capture()
            seg = scene.segmentation()
        finally:
            scene.clear_markers()
        v, u = np.nonzero(seg == marker_id)
        assert len(u) > 50
        np.testing.assert_allclose([u.mean(), v.mean()], K.project(cam_P)[0], atol=0.5)
        if cam_P[0] == 0 and cam_P[1] == 0:
            np.testing.assert_allclose([u.mean(), v.mean()], [K.cx, K.cy], atol=0.25)


def test_observe_frame_shows_table_cloth_and_marker_where_projected(cell):
    scene, arm = cell
    arm.reset()
    table_z = scene.table_top_z
    V, F = _wrinkled_cloth((0.47, 0.03, table_z))
    cloth = scene.add_cloth_visual(rgb=(0.1, 0.25, 0.85))
    cloth.update(V, F)
    marker_P = np.array([0.56, -0.12, table_z + 0.004])
    scene.add_marker(marker_P, radius=0.008, rgb=(0.9, 0.1, 0.1))
    try:
        frame = scene.capture()
    finally:
        scene.clear_markers()
        cloth.remove()
    rgb, depth, K, base_T_cam = frame.rgb, frame.depth, frame.intrinsics, frame.base_T_cam
    assert rgb.shape == (720, 720, 3) and rgb.dtype == np.uint8
    assert depth.shape == (720, 720) and depth.dtype == np.float32
    cam_T_base = np.linalg.inv(base_T_cam)

    def project(base_P):
        P = np.atleast_2d(base_P)
        cam = P @ cam_T_base[:3, :3].T + cam_T_base[:3, 3]
        return K.project(cam)

    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    hue, sat = hsv[..., 0].astype(int), hsv[..., 1].astype(int)
    blue = (sat > 120) & (hue > 100) & (hue < 130)  # OpenCV hue: 0..180
    red = (sat > 120) & ((hue < 10) | (hue > 170))

    # the cloth: HSV mask == the projected flat square (its outline is flat, z = 1.5 mm)
    corners = np.array([V[0], V[35], V[-1], V[-36]])
    poly = project(corners)
    expected = np.zeros((720, 720), np.uint8)
    cv2.fillPoly(expected, [np.round(poly * 8).astype(np.int32)], 1, shift=3)
    expected = expected.astype(bool)
    got = blue & ~red  # the marker sits on the cloth
    iou = (got & expected).sum() / (got | expected).sum()
    assert iou > 0.98, iou
    ys, xs = np.nonzero(blue)
    uv = project(V)  # all vertices: the ridge's ends stick out of the flat outline
    np.testing.assert_allclose([xs.min(), xs.max(), ys.min(), ys.max()],
                               [uv[:, 0].min(), uv[:, 0].max(),
                                uv[:, 1].min(), uv[:, 1].max()], atol=1.0)

    # the marker: red centroid on its projection
    ys, xs = np.nonzero(red)
    np.testing.assert_allclose([xs.mean(), ys.mean()], project(marker_P)[0], atol=1.5)

    # the table: pale and unsaturated where there is no cloth; depth = camera height
    assert np.isfinite(depth).all()  # the table fills the view
    table = ~expected & np.isfinite(depth)
    table[:, :120] = False  # the arm's shadow may lie near the image border
    assert np.median(sat[table]) < 40
    h = base_T_cam[2, 3] - table_z
    assert h == pytest.approx(arm.config.observe_height, abs=1e-3)
    np.testing.assert_allclose(np.median(depth[table]), h, atol=1e-3)
    # wrinkle shading: the ridge's lit and shaded flanks differ in brightness
    v_cloth = hsv[..., 2][expected & blue]
    assert np.percentile(v_cloth, 99) - np.percentile(v_cloth, 1) > 20


def test_cloth_visual_normals_and_back_faces(cell):
    import sapien

    from backends.sapien.scene import ClothVisual

    scene, _ = cell
    V, F = _wrinkled_cloth((0.5, 0, 0), n=10)
    V[:, 2] = 0.0
    n = ClothVisual.vertex_normals(V, F)
    np.testing.assert_allclose(n, np.tile([0, 0, 1.0], (len(V), 1)), atol=1e-9)
    cloth = scene.add_cloth_visual()
    try:
        cloth.update(V, F)
        first_id = cloth.entity_id
        cloth.update(V + [0, 0, 0.001], F)  # rebuilt: a new entity, the old one gone
        assert cloth.entity_id != first_id
        assert sum(e.name == "cloth" for e in scene.scene.entities) == 1
        body = cloth.entity.find_component_by_type(sapien.render.RenderBodyComponent)
        part = body.render_shapes[0].parts[0]
        tris, normals = np.asarray(part.get_triangles()), np.asarray(part.get_vertex_normal())
        assert len(tris) == 2 * len(F) and len(normals) == 2 * len(V)
        np.testing.assert_array_equal(tris[len(F):], F[:, ::-1] + len(V))  # reversed winding
        np.testing.assert_allclose(normals[len(V):], -normals[:len(V)], atol=1e-6)
    finally:
        cloth.remove()
    assert cloth.entity_id is None


def test_the_brdf_table_is_a_mirrors_fresnel_at_zero_roughness():
    """The split-sum table's (A, B) weigh F0 and 1 in F0 A + B. A mirror (roughness -> 0)
    reflects along one direction, where the half vector is n, so v.h = n.v and the visibility
    term is 1: A + B = 1 and B = (1 - n.v)^5, Schlick's Fresnel. Rougher surfaces lose some
    light to shadowing: A + B < 1 at normal view."""
    from backends.sapien.brdf_lut import split_sum_brdf_lut

    table = split_sum_brdf_lut(size=32, samples=256)
    n_dot_v = (np.arange(32) + 0.5) / 32
    mirror = table[:, 0]  # the first column: roughness 1/64
    np.testing.assert_allclose(mirror.sum(axis=1), 1.0, atol=0.02)
    np.testing.assert_allclose(mirror[:, 1], (1 - n_dot_v) ** 5, atol=0.02)
    assert (table[-1, 1:].sum(axis=1) < 1.0).all() and table[-1, -1].sum() < 0.9
    assert np.isfinite(table).all() and (table >= 0).all() and not table.flags.writeable


def test_frames_with_our_brdf_table_are_the_renderers_own(cell):
    """The workcell's camera samples our BRDF table instead of the one SAPIEN's renderer
    computes on its first frame (6-8 s of CPU on lavapipe). The table only weighs light from
    an environment map, which the workcell has none of, so a second camera at the same pose
    with the renderer's own table sees the same frame, to the bit."""
    scene, arm = cell
    arm.reset()
    V, F = _wrinkled_cloth((0.47, 0.03, scene.table_top_z))
    cloth = scene.add_cloth_visual()
    cloth.update(V, F)
    own = scene.scene.add_mounted_camera(
        "renderer_table", scene.camera_link.entity, scene.camera.get_local_pose(), scene.config.width,
        scene.config.height, np.deg2rad(scene.config.fovy_deg), scene.config.near, scene.config.far)
    try:
        ours = scene.capture().rgb
        own.take_picture()
        theirs = (np.clip(own.get_picture("Color")[..., :3], 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    finally:
        cloth.remove()
        own.entity.remove_component(own)
    assert ours.std() > 10  # a real frame (table, cloth, arm), not a blank one
    np.testing.assert_array_equal(ours, theirs)


def test_impedance_holds_observe_pose(cell):
    scene, arm = cell
    arm.reset(robot_model.Q_READY)
    arm.home()  # a real move: ready posture -> observe pose
    arm.hold(1.0)
    err = np.linalg.norm(arm.tool_pose()[:3, 3] - arm.observe_pose()[:3, 3])
    assert err < 2e-3
    R_err = arm.tool_pose()[:3, :3].T @ arm.observe_pose()[:3, :3]
    assert np.linalg.norm(pin.log3(R_err)) < 5e-3


def test_free_space_moves_are_kinematic_end_at_rest_on_the_pose_and_call_the_hooks(cell):
    """Nothing touches anything on the way from the ready posture to the observe pose, so
    move_to follows the min-jerk path by IK: the clock moves on by the move's duration, the
    hooks see the ball all along the path at their own rate, and the arm ends at rest exactly
    on the pose, where the controller then holds it. `free_space: simulated` integrates the
    same move under the controller and ends within the settle tolerance."""
    scene, arm = cell
    calls = []
    hook = lambda t, p, v: calls.append((t, p.copy(), v.copy()))  # noqa: E731
    for mode in ("kinematic", "simulated"):
        arm.config.free_space = mode
        arm.reset(robot_model.Q_READY)
        start_ball, t0 = arm.tool_pose()[:3, 3], arm.time
        calls.clear()
        arm.add_step_hook(hook, every=10)
        try:
            arm.move_to(arm.observe_pose())
        finally:
            arm.remove_step_hook(hook)
            arm.config.free_space = "kinematic"
        goal = arm.observe_pose()
        took = arm.time - t0
        distance = np.linalg.norm(goal[:3, 3] - start_ball)
        assert took >= distance / arm.config.move_speed - arm.dt
        times = np.array([c[0] for c in calls])
        assert len(calls) >= int(took / (10 * arm.dt)) - 1 and np.all(np.diff(times) > 0)
        balls = np.array([c[1] for c in calls])
        assert np.linalg.norm(balls[0] - start_ball) < 0.05 and np.linalg.norm(balls[-1] - goal[:3, 3]) < 2e-3
        err = np.linalg.norm(arm.tool_pose()[:3, 3] - goal[:3, 3])
        print(f"\nfree space {mode}: {took:.2f} s simulated, {len(calls)} hook calls, ends {err * 1e3:.3f} mm off")
        if mode == "kinematic":
            assert err < 1e-4 and np.abs(arm.qd()).max() < 1e-6
            arm.hold(0.5)
            assert np.linalg.norm(arm.tool_pose()[:3, 3] - goal[:3, 3]) < 2e-3
        else:
            assert err < 2e-3


def test_press_drag_contacts_bounds_force_and_moves_by_distance(cell):
    from backends.sim.arm_config import PressDragConfig

    scene, arm = cell
    arm.reset()
    calls = []
    hook = lambda t, p, v: calls.append((t, p.copy(), v.copy()))  # noqa: E731
    arm.add_step_hook(hook, every=5)
    start = np.array([0.52, -0.04, scene.table_top_z])
    direction = np.array([0.6, 0.8, 0.0])
    distance = 0.08
    try:
        result = arm.press_drag(start, direction, distance, PressDragConfig(press_force=4.0))
    finally:
        arm.remove_step_hook(hook)
    r = robot_model.BALL_RADIUS
    assert result.completed and result.contact
    # start/end: the ball's lowest point, on the table
    assert result.start[2] == pytest.approx(scene.table_top_z, abs=1e-3)
    assert result.end[2] == pytest.approx(scene.table_top_z, abs=1e-3)
    np.testing.assert_allclose(result.start[:2], start[:2], atol=3e-3)
    assert result.error < 5e-3
    np.testing.assert_allclose(result.displacement[:2], direction[:2] * distance, atol=5e-3)
    assert result.max_normal_force_filtered < 10.0
    assert result.max_normal_force < 15.0
    assert 2.5 < result.mean_normal_force < 5.5
    # the ball stayed on the table during the drag
    drag = result.log["phase"] == 2
    assert np.all(np.abs(result.log["ball"][drag, 2] - (scene.table_top_z + r)) < 1.5e-3)
    # the hook saw the motion, every 5 steps, in world coordinates
    t = np.array([c[0] for c in calls])
    np.testing.assert_allclose(np.diff(t), 5 * scene.timestep, atol=1e-9)
    p = np.array([c[1] for c in calls])
    assert p[:, 2].min() == pytest.approx(scene.table_top_z + r, abs=1e-3)
    v = np.array([c[2] for c in calls])
    assert np.abs(v).max() > 0.01
    # and it came back to the observe pose
    assert np.linalg.norm(arm.tool_pose()[:3, 3] - arm.observe_pose()[:3, 3]) < 2e-3
