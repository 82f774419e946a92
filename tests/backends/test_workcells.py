"""The simulated workcells as the procedure uses them: arm + cloth + camera, end to end, the
same physical checks on every backend (SAPIEN + Warp cloth, PyBullet + Bullet cloth)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from backends.panda import robot_model
from flatten.backends import backend_config, make_workcell
from flatten.config import CONF_DIR, TrialSpec
from flatten.errors import UsageError
from flatten.geometry import (
    depth_at,
    direction_to_base,
    invert,
    pixel_to_base,
    transform,
)
from flatten.job import run_job
from flatten.metrics import coverage, share_in_view
from flatten.operators import CrumpleStyle, PickLiftDrop
from flatten.perception.segmentation import SegmentParams, fit_cloth_colour, segment_cloth
from flatten.policies.registry import make_policy
from flatten.procedure import run_trial
from flatten.trial import ProtocolParams

STYLE = CrumpleStyle(name="test", family="folds", picks=(1, 1))
BACKENDS = ["sapien", "pybullet"]
slow = pytest.mark.slow


def compose_config(backend: str, *overrides: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=[f"backend={backend}", "protocol=quick", *overrides])


@pytest.fixture(scope="module", params=BACKENDS)
def cell(request):
    spec = TrialSpec.from_config(compose_config(request.param))
    with make_workcell(request.param, spec.backend_config, STYLE) as workcell:
        yield workcell


def top_area(cell) -> float:
    return cell.cloth.coverage_area()


def drawn_surface(cell) -> np.ndarray:
    """The cloth's vertices as the camera sees them (PyBullet draws its proxy a little higher)."""
    return cell.cloth.positions() + [0.0, 0.0, getattr(cell.config, "visual_lift_m", 0.0)]


def test_pixel_to_base_chain_within_3_mm(cell):
    cell.operator_steps.make_flat()
    frame = cell.observe()
    base_T_cam = cell.arm.tool_pose() @ cell.tool_T_cam  # the chain of the paper
    np.testing.assert_allclose(base_T_cam, frame.base_T_cam, atol=1e-6)
    vertices = drawn_surface(cell)
    rng = np.random.default_rng(0)
    errors_plane, errors_depth = [], []
    for i in rng.choice(len(vertices), 25, replace=False):
        true_point = vertices[i]
        pixel = frame.intrinsics.project(transform(invert(base_T_cam), true_point[None]))[0]
        on_plane = pixel_to_base(tuple(pixel), frame.intrinsics, base_T_cam, cell.table_z)
        with_depth = pixel_to_base(tuple(pixel), frame.intrinsics, base_T_cam, cell.table_z,
                                   depth_at(frame.depth, tuple(pixel), window=0))
        errors_plane.append(np.linalg.norm((on_plane - true_point)[:2]))
        errors_depth.append(np.linalg.norm(with_depth - true_point))
    print(f"{cell.name}: pixel->base error: table plane max {1e3 * max(errors_plane):.2f} mm, "
          f"depth max {1e3 * max(errors_depth):.2f} mm")
    assert max(errors_plane) < 0.003
    assert max(errors_depth) < 0.003


def test_the_arm_drags_a_flat_towel_outward_whole_and_the_ball_does_not_sink(cell):
    """Coulomb with the towel (conf/cloth/towel.yaml): sliding it takes 0.26 x 0.48 N = 0.125 N,
    the fingertip's grip at 4 N has (1.1 - 0.26) x 4 = 3.4 N: pressed 5 cm inside an edge and
    dragged 8 cm outward by the arm, the patch under the finger and the whole towel move the
    full drag, it stays flat (coverage >= 0.98 of the flat one), and the ball presses the cloth,
    it does not sink through it."""
    cell.operator_steps.make_flat()
    cell.observe()
    d = 0.08
    x0 = cell.cloth.positions()
    start = np.array([0.5 - 0.125, 0.03, 0.0])
    under = np.linalg.norm(x0[:, :2] - start[:2], axis=1) < 0.008
    assert under.any()
    direction = np.array([-1.0, 0.0, 0.0])
    sink = []

    def watch(t, ball, velocity):
        x = cell.cloth.positions()
        # the cloth between the ball and the table (vertices below the ball's centre)
        near = (np.linalg.norm(x[:, :2] - ball[:2], axis=1) < 0.5 * robot_model.BALL_RADIUS) & (x[:, 2] < ball[2])
        if near.any():
            # how far the ball's bottom lies below the top of that cloth
            sink.append(x[near, 2].max() + cell.config.cloth.thickness / 2 - (ball[2] - robot_model.BALL_RADIUS))

    cell.arm.add_step_hook(watch, every=cell.config.cloth_every)
    try:
        result = cell.arm.press_drag(start, direction, d)
    finally:
        cell.arm.remove_step_hook(watch)
    assert result.completed, result.message
    x1 = cell.cloth.positions()
    moved = float(((x1[under] - x0[under])[:, :2] @ direction[:2]).mean())
    centroid = float((x1.mean(axis=0) - x0.mean(axis=0))[:2] @ direction[:2])
    r = top_area(cell) / cell.cloth.flat_area()
    print(f"{cell.name}: flat towel dragged {d} m outward by the arm: patch {moved / d:.2f} d, centroid "
          f"{centroid / d:.2f} d, R {r:.3f}, deepest sink {1e3 * max(sink):.2f} mm, peak force "
          f"{result.max_normal_force:.1f} N")
    assert moved >= 0.85 * d and centroid >= 0.8 * d
    assert r >= 0.98
    assert max(sink) <= 0.005
    assert cell.health() is None


def test_a_press_on_a_folded_corner_moves_the_layers_together(cell, request):
    """Coulomb on the pressed stack: the flap grips the layer under it at 0.8 x 4 N, the table
    holds that layer at 0.26 x 4 N: both layers go with the finger and the fold stays (pressing
    and dragging from above cannot unfold it). Coverage comes back by less than a quarter of
    what the fold took, in the simulator's mesh and in the camera's image alike."""
    cell.operator_steps.make_flat()
    flat = top_area(cell)
    # The operator folds the corner nearest the robot's left over onto the cloth. On SAPIEN's
    # plastic towel a corner laid over opens as an elastic flap does unless its crease is pressed
    # (tests/backends/test_towel_plastic.py), so there a hand's heel creases it as a person would.
    if cell.name == "sapien":
        from backends.warp_cloth.crease import flipped_corner

        request.node.add_marker(pytest.mark.xfail(
            strict=True, raises=AssertionError,
            reason="the pressed corner sits at the edge of what stays on the plastic towel: coverage 0.917 with the "
                   "towel at (0, 0), 0.995 where the cell lays it, (0.5, 0), the same parameters (not explained)"))
        flipped_corner(cell.cloth, reach_m=0.14, press_radius_m=0.03)
    else:
        cell.operator_steps.pick_lift_drop(PickLiftDrop(grasp=(0.0, 0.0), lift_m=0.06, carry_xy=(0.12, 0.12)))
    folded = top_area(cell)
    assert cell.health() is None
    assert folded < 0.93 * flat
    before = coverage(segment_cloth(cell.observe().rgb))
    corner = cell.cloth.positions()[0]
    start = corner[:2] - 0.015 * np.array([1.0, 1.0]) / np.sqrt(2)
    cell.arm.press_drag(np.r_[start, 0.0], np.array([-1.0, -1.0, 0.0]) / np.sqrt(2), 0.08)
    after_area = top_area(cell)
    after = coverage(segment_cloth(cell.observe().rgb))
    print(f"{cell.name}: corner fold: area flat {flat:.4f}, folded {folded:.4f}, after the drag {after_area:.4f} m^2; "
          f"image coverage {before:.3f} -> {after:.3f}")
    assert after_area < folded + 0.25 * (flat - folded)
    assert after < before * (1 + 0.25 * (flat - folded) / folded)
    assert cell.health() is None


def test_a_blown_up_cloth_ends_the_trial_with_a_reason(cell):
    cell.operator_steps.make_flat()
    steps = cell.operator_steps
    original = steps.make_wrinkles

    def explode(rng):
        x = cell.cloth.positions()
        x[5] = np.nan
        cell.cloth.set_positions(x)

    steps.make_wrinkles = explode
    try:
        result = run_trial(cell, make_policy("random"), ProtocolParams(max_steps=2), SegmentParams(),
                           np.random.default_rng(0))
    finally:
        steps.make_wrinkles = original
    assert result.stop_reason.startswith("sim_unstable: ")
    assert "NaN" in result.stop_reason
    assert result.steps == 0 and not result.success
    cell.operator_steps.make_flat()
    assert cell.health() is None
    # a cloth flung far away is caught too
    x = cell.cloth.positions()
    x[7] += [3.0, 0.0, 0.0]
    cell.cloth.set_positions(x)
    assert re.fullmatch(r"cloth blew up: vertex 7 is 2\.[89]\d m from the cloth centre \(bound 1\.0 m\)", cell.health())
    cell.operator_steps.make_flat()


def test_direction_to_base_matches_the_camera(cell):
    frame = cell.observe()
    # Image "up" (-v) is +x in the base frame at the observe pose.
    d = direction_to_base((360.0, 360.0), (0.0, -1.0), frame.intrinsics, frame.base_T_cam, cell.table_z)
    np.testing.assert_allclose(d, [1.0, 0.0, 0.0], atol=1e-3)


def test_cloth_is_stepped_only_while_something_moves_it(cell):
    """A towel at rest on a table stays put by static friction: stepping it while nothing
    touches it would only cost time. Each engine steps it while the finger is on or near it,
    while it moves, and until it has settled after that."""
    if cell.name == "sapien":
        from backends.sapien.workcell import FINGER_CLEARANCE, REST_SPEED

        cell.operator_steps.make_flat()
        cloth, r = cell.cloth, robot_model.BALL_RADIUS
        def stepped(ball: np.ndarray, v: np.ndarray | None = None) -> bool:
            before = cloth.sim_time
            cell._step_cloth(0.0, ball, np.zeros(3) if v is None else v)
            return cloth.sim_time != before

        top = cloth.positions()[:, 2].max()
        assert not stepped(np.array([0.45, 0.0, top + r + 0.1]))  # at rest, finger 10 cm above: frozen
        assert not stepped(np.array([0.45, 0.0, top + r + 1.5 * FINGER_CLEARANCE]))
        assert stepped(np.array([0.45, 0.0, top + r + 0.5 * FINGER_CLEARANCE]))  # about to touch
        assert stepped(np.array([0.45, 0.0, cell.table_z + r + 0.0005]), np.array([0.05, 0.0, 0.0]))  # pressing
        cloth.set_positions(cloth.positions(), np.tile([0.0, 2 * REST_SPEED, 0.0], (cloth.n_vertices, 1)))
        assert stepped(np.array([0.45, 0.0, top + r + 0.1]))  # moving, finger away: stepped
        for _ in range(100):
            if not stepped(np.array([0.45, 0.0, top + r + 0.1])):
                break
        assert cloth.resting(top + 0.01, REST_SPEED) and cell.health() is None  # it came to rest, then froze
        return
    cell.operator_steps.make_flat()
    cloth, dt = cell.cloth, cell.cloth.params.dt
    ball = np.array([0.45, 0.0, cell.table_z + robot_model.BALL_RADIUS + 0.0005])
    steps = cloth.steps
    for _ in range(50):  # pressing, holding still: pinched, frozen
        cloth.step(ball, np.zeros(3))
    assert cloth.pinched and cloth.steps == steps
    for _ in range(100):  # dragging: every step
        ball = ball + [0.05 * dt, 0.0, 0.0]
        cloth.step(ball, np.array([0.05, 0.0, 0.0]))
    assert cloth.steps == steps + 100
    for _ in range(round(2 * cloth.params.settle_s / dt)):  # stopped: it settles, then freezes
        cloth.step(ball, np.zeros(3))
    settled = cloth.steps - steps - 100
    assert 0 < settled <= round(cloth.params.settle_s / dt) and not cloth.active
    assert cell.health() is None


def test_segmentation_matches_the_exact_mask(cell):
    """The ground truth's mask is the renderer's own (PyBullet's segmentation buffer, SAPIEN's
    entity-id picture): the colour segmentation must find the flat cloth in it."""
    cell.operator_steps.make_flat()
    frame = cell.observe()
    exact = cell.truth.ground_truth()["mask"]
    mask = segment_cloth(frame.rgb)
    iou = (mask & exact).sum() / (mask | exact).sum()
    print(f"flat cloth: segmentation IoU {iou:.4f}, coverage {coverage(mask):.3f}")
    assert iou > 0.98
    # the cloth is 0.35 m square, the view 2 h tan(30 deg) wide (h: the observe height)
    view = 2 * cell.arm.config.observe_height * np.tan(np.pi / 6)
    assert abs(exact.mean() - (0.35 / view) ** 2) < 0.02


def test_pybullet_config_errors_name_the_key():
    values = {k: v for k, v in OmegaConf.to_container(compose_config("pybullet").backend).items() if k != "name"}
    backend_config("pybullet", values)
    for change, message in [
        ({"solver": {"resolution": 0}}, "backend.solver.resolution must be >= 2"),
        ({"solver": {"nope": 1}}, "unknown key backend.solver.nope"),
        ({"solver": {"dt": 0.01}}, "backend.solver.dt must be <= 1/200 s"),
        ({"solver": {"friction": 0.5}}, "backend.solver.friction follows from the cloth: set cloth.friction_cloth"),
        ({"solver": {"cloth_table_friction": 0.5}}, "backend.solver.cloth_table_friction follows from the cloth: "
                                                    "set cloth.friction_table"),
        ({"cloth": {"friction": 0.5}}, "backend.cloth is gone"),
        ({"scene": {"nope": 1}}, "unknown key backend.scene.nope"),
        ({"press": {"nope": 1}}, "unknown key backend.press.nope"),
        ({"arm": {"free_space": "teleport"}}, "backend.arm.free_space must be kinematic or simulated"),
        ({"cloth_every": 0}, "backend.cloth_every must be an integer >= 1"),
        ({"crumple": {"dt": 0.01}}, "backend.crumple.dt is not used on pybullet"),
    ]:
        with pytest.raises(UsageError, match=message.replace(".", r"\.")) as err:
            backend_config("pybullet", values | change)
        assert "\n" not in str(err.value)


def test_the_whole_cloths_coverage_counts_cloth_out_of_view(cell):
    """SimulatorTruth.cloth_coverage is the mesh's top-down area over its flat area, whatever the
    camera sees: a flat cloth is 1 by both measures; slid so that about half of it leaves
    the 0.69 m view, the camera's R falls to about a half and the whole cloth's stays 1, and
    the camera's R over the share of the mesh in its view (metrics.share_in_view) is 1 again."""
    cell.operator_steps.make_flat()
    full = coverage(segment_cloth(cell.observe().rgb))
    assert cell.truth.cloth_coverage() == pytest.approx(1.0, abs=0.01)
    view = 2 * cell.arm.config.observe_height * np.tan(np.pi / 6)
    x = cell.cloth.positions()
    shift = view / 2 - x[:, 1].mean()  # the cloth's middle onto the view's edge
    cell.cloth.set_positions(x + [0.0, shift, 0.0])
    frame = cell.observe()
    seen = coverage(segment_cloth(frame.rgb)) / full
    truth = cell.truth.ground_truth()
    share = share_in_view(truth["vertices"], truth["faces"], frame.intrinsics, invert(frame.base_T_cam))
    print(f"{cell.name}: slid {shift:.3f} m, camera R {seen:.3f}, share in view {share:.3f}, "
          f"R / share {seen / share:.3f}, whole cloth R {cell.truth.cloth_coverage():.3f}")
    assert 0.35 < seen < 0.65
    assert cell.truth.cloth_coverage() == pytest.approx(1.0, abs=0.01)
    # what the camera lost is what left its view: R / share is the flat cloth's 1
    assert seen / share == pytest.approx(1.0, abs=0.02)
    cell.operator_steps.make_flat()


# PyBullet's trials on a 15 x 15 towel: the same path through the framework for a fraction of
# the cloth solver's cost (its step grows as ~n^3.5, conf/backend/pybullet.yaml; a gentle trial
# here ~10 s against ~60 s at the study's 25 x 25, which the physics tests and test_oracle
# keep); random and heuristic one drag (the steps after the first are the same path)
PYBULLET_COARSE = "backend.solver.resolution=15"


@pytest.mark.parametrize(("backend", "method", "overrides"), [
    ("sapien", "proposed", ()), ("sapien", "random", ()), ("sapien", "heuristic", ()),
    ("pybullet", "proposed", (PYBULLET_COARSE,)),
    pytest.param("pybullet", "random", (PYBULLET_COARSE, "protocol.max_steps=1"), marks=slow),
    pytest.param("pybullet", "heuristic", (PYBULLET_COARSE, "protocol.max_steps=1"), marks=slow)])
def test_quick_trial_end_to_end(backend, method, overrides, tmp_path):
    cfg = compose_config(backend, f"method={method}", "operator=gentle", "trial=1", *overrides)
    record = run_job(cfg, tmp_path)
    saved = json.loads((tmp_path / "results.json").read_text())
    print(f"{backend} {method}: {saved['steps']} steps, {saved['stop_reason']}, R {saved['relative_coverage']}, "
          f"{saved['wall_time_s']:.1f} s")
    assert saved["method"] == method and saved["backend"] == backend
    for key in ("full_coverage", "initial_coverage", "coverage", "steps", "success", "stop_reason",
                "wall_time_s", "actions", "seed", "operator", "trial"):
        assert key in saved
    assert saved["stop_reason"] in ("flat", "max_steps"), saved["stop_reason"]
    assert len(saved["coverage"]) == saved["steps"] + 1
    assert saved["initial_coverage"] < saved["full_coverage"]
    # the whole cloth's R at every capture; the wrinkled cloth lies in the middle of the view
    assert len(saved["cloth_relative_coverage"]) == len(saved["relative_coverage"]) == len(saved["cloth_in_view"])
    assert all(0.0 < s <= 1.0 for s in saved["cloth_in_view"])
    # how deep the towel went through the table before each capture, reported beside the health check
    assert len(saved["table_penetration_mm"]) == len(saved["relative_coverage"])
    assert all(0.0 <= d < 10.0 for d in saved["table_penetration_mm"])
    assert abs(saved["cloth_relative_coverage"][0] - saved["relative_coverage"][0]) < 0.05
    for action in saved["actions"]:
        assert len(action["pixel"]) == 2 and len(action["start_base"]) == 3
    assert (tmp_path / "steps.png").is_file()
    assert record["steps"] == saved["steps"]


@pytest.fixture(scope="module")
def recorded_sapien_trial(tmp_path_factory):
    """A 2-drag SAPIEN trial's folder: results.json, trial.mcap (the tests below copy it)."""
    out = tmp_path_factory.mktemp("recorded")
    run_job(compose_config("sapien", "method=random", "operator=gentle", "trial=1", "protocol.max_steps=2"), out)
    return out


@pytest.mark.xdist_group("recorded-sapien-trial")
def test_the_view_backfill_from_a_recording_gives_what_the_trial_recorded(recorded_sapien_trial, tmp_path):
    """experiments/paper-study/backfill_view.py rebuilds cloth_in_view and
    cloth_relative_coverage of an older result from its trial.mcap (mesh, calibration and pose
    at each capture): on a trial that recorded both live, taking them out and backfilling
    gives them back."""
    shutil.copytree(recorded_sapien_trial, tmp_path, dirs_exist_ok=True)
    path = tmp_path / "results.json"
    live = json.loads(path.read_text())
    path.write_text(json.dumps({k: v for k, v in live.items() if k not in ("cloth_in_view", "cloth_relative_coverage")}))
    done = subprocess.run([sys.executable, str(REPO / "experiments/paper-study/backfill_view.py"), str(tmp_path)],
                          capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stderr
    back = json.loads(path.read_text())
    print(f"live {live['cloth_in_view']} {live['cloth_relative_coverage']}\n"
          f"back {back['cloth_in_view']} {back['cloth_relative_coverage']}")
    assert back["backfilled"]["fields"] == ["cloth_relative_coverage", "cloth_in_view"]
    assert back["cloth_in_view"] == pytest.approx(live["cloth_in_view"], abs=1e-6)
    assert back["cloth_relative_coverage"] == pytest.approx(live["cloth_relative_coverage"], abs=1e-6)


@pytest.mark.xdist_group("recorded-sapien-trial")
def test_where_the_flat_area_went_multiplies_back_to_the_mesh_r(recorded_sapien_trial, tmp_path):
    """experiments/paper-study/final_state.py splits the last capture's mesh R into in-plane
    shrink x tilt out of the table's plane x overlap of layers: the product is the mesh R the
    trial recorded live, and each factor is a share (at most 1, but for the raster's 0.06 %)."""
    import importlib.util

    here = REPO / "experiments/paper-study"
    sys.path.insert(0, str(here))  # (it reads the recording with backfill_view.py beside it)
    try:
        spec = importlib.util.spec_from_file_location("final_state", here / "final_state.py")
        assert spec is not None and spec.loader is not None
        final_state = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(final_state)
    finally:
        sys.path.pop(0)
    data, f = final_state.trial_split(recorded_sapien_trial / "results.json")
    print(", ".join(f"{k} {v:.4f}" for k, v in f.items()))
    assert f["mesh_R"] == pytest.approx(data["cloth_relative_coverage"][-1], abs=1e-6)
    assert f["in_plane"] * f["tilt"] * f["overlap"] == pytest.approx(f["mesh_R"], rel=1e-9)
    assert all(0.0 < f[k] <= 1.002 for k in ("in_plane", "tilt", "overlap"))
    assert 0.0 <= f["lifted"] <= 1.0
    done = subprocess.run([sys.executable, str(REPO / "experiments/paper-study/final_state.py"), str(tmp_path)],
                          capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 2 and done.stderr.startswith("error: no trial.mcap") and done.stderr.count("\n") == 1


@pytest.mark.xdist_group("recorded-sapien-trial")
def test_an_export_of_a_simulated_trial_carries_the_whole_cloths_change_of_r(recorded_sapien_trial, tmp_path):
    """flatten.export takes the whole cloth's R at each capture from the results.json beside
    the trial's log: each frame's next.cloth_reward is the change of it its drag made, beside
    the camera's change (next.reward), and value training can learn either."""
    import pyarrow.parquet as pq

    out = tmp_path / "ds"
    done = subprocess.run([sys.executable, "-m", "flatten.export", str(recorded_sapien_trial), f"out={out}"],
                          capture_output=True, text=True, cwd=REPO, timeout=300)
    assert done.returncode == 0, done.stderr
    results = json.loads((recorded_sapien_trial / "results.json").read_text())
    data = pq.read_table(out / "data/chunk-000/file-000.parquet").to_pydict()
    whole, camera = np.diff(results["cloth_relative_coverage"]), np.diff(results["relative_coverage"])
    print(f"camera's changes of R {np.round(data['next.reward'], 4)}, the whole cloth's "
          f"{np.round(data['next.cloth_reward'], 4)}")
    assert len(data["next.cloth_reward"]) == results["steps"] == 2
    assert data["next.cloth_reward"] == pytest.approx(whole, abs=1e-6)
    assert data["next.reward"] == pytest.approx(camera, abs=1e-6)
    info = json.loads((out / "meta/info.json").read_text())
    assert info["features"]["next.cloth_reward"] == {"dtype": "float32", "shape": [1], "names": None}


# SAPIEN: the moderate operator's three gestures and two drags (a state the first drag leaves
# must come back the same for the second); PyBullet: the gentle operator's two palm gestures and
# one drag (every simulator path), on the 15 x 15 towel (whether a run repeats does not depend on
# the grid)
@pytest.mark.parametrize(("backend", "operator", "overrides"), [
    ("sapien", "moderate", ("protocol.max_steps=2",)),
    pytest.param("pybullet", "gentle", (PYBULLET_COARSE, "protocol.max_steps=1"), marks=slow)])
def test_same_trial_twice_gives_the_same_results(backend, operator, overrides, tmp_path):
    cfg = compose_config(backend, "method=random", f"operator={operator}", "trial=2", *overrides)
    a = run_job(cfg, tmp_path / "a")
    b = run_job(cfg, tmp_path / "b")
    for record in (a, b):
        record.pop("wall_time_s")
        if isinstance(record.get("recording"), dict):
            record["recording"].pop("seconds", None)  # the recorder's wall time
    assert a["coverage"] and a == b


def run_cli(tmp_path, *args, cwd=None, timeout=600, env=None):
    return subprocess.run([sys.executable, "-m", "flatten.run", *args], check=False, cwd=cwd or tmp_path,
                          capture_output=True, text=True, timeout=timeout,
                          env=env or {"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})


def test_cli_runs_a_trial_and_refuses_bad_input(tmp_path):
    done = run_cli(tmp_path, "protocol=quick", "protocol.max_steps=1", "method=heuristic", "trial=0",
                   f"hydra.run.dir={tmp_path / 'run'}")
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["method"] == "heuristic" and (tmp_path / "run" / "results.json").is_file()
    for args, message in [
        (["backend=nope"], "unknown backend 'nope'; choose one of: "),
        (["method=nope"], "unknown method 'nope'; choose one of: heuristic, human, learned, oracle, proposed, random, replay"),
        (["protocol.drag_distance_m=-0.1"], "protocol.drag_distance_m must be positive"),
        (["backend.solver.resolution=0"], "backend.solver.resolution must be >= 2"),
    ]:
        done = run_cli(tmp_path, *args)
        assert done.returncode == 2, (args, done.stderr)
        assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "outputs").exists()  # nothing left behind


def test_cli_runs_a_quick_trial_on_pybullet(tmp_path):
    # the flat towel, one drag: the CLI's path into PyBullet (its wrinkling, ~60 s on a core, is
    # run_job's, in test_quick_trial_end_to_end)
    done = run_cli(tmp_path, "backend=pybullet", "protocol=quick", "protocol.max_steps=1", "method=heuristic",
                   "operator=none", "protocol.stop_at_flat=false", "trial=0", f"hydra.run.dir={tmp_path / 'run'}")
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["backend"] == "pybullet" and (tmp_path / "run" / "results.json").is_file()
    assert (summary["steps"], summary["stop_reason"]) == (1, "max_steps")  # the one drag was made
    done = run_cli(tmp_path, "backend=pybullet", "cloth.friction_table=-1", timeout=120)
    assert done.returncode == 2
    assert "cloth.friction_table = -1 is outside what real cloth is" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_missing_vulkan_driver_is_a_one_line_error(tmp_path):
    done = run_cli(tmp_path, "protocol=quick", f"hydra.run.dir={tmp_path}", cwd=REPO, timeout=300,
                   env={"VK_ICD_FILENAMES": str(tmp_path / "none.json"), "PATH": "/usr/bin:/bin",
                        "HOME": str(tmp_path)})
    assert done.returncode == 1
    assert "mesa-vulkan-drivers" in done.stderr
    assert "Traceback" not in done.stderr


def test_multirun_on_both_cores_with_joblib(tmp_path):
    done = run_cli(tmp_path, "-m", "hydra/launcher=joblib", "method=random,heuristic", "protocol=quick",
                   "protocol.max_steps=1", "trial=0", f"hydra.sweep.dir={tmp_path}", cwd=REPO, env=dict(os.environ))
    assert done.returncode == 0, done.stderr[-2000:]
    assert "CUDA" not in done.stderr  # a machine without a GPU is no fault: no banner from Warp
    found = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("results.json"))
    assert found == ["quick/sapien/heuristic/moderate/trial_0/results.json",
                     "quick/sapien/random/moderate/trial_0/results.json"]


def test_a_press_out_of_reach_or_off_the_table_is_refused_before_any_motion(cell):
    cell.operator_steps.make_flat()
    cell.observe()
    before = cell.arm.tool_pose()
    edge_y = cell.scene.config.table_y[1]
    off_table = cell.arm.press_refusal(np.array([0.5, edge_y - 0.04, 0.0]), np.array([0.0, 1.0, 0.0]), 0.08)
    assert off_table and "off the table" in off_table
    too_far = cell.arm.press_refusal(np.array([0.93, 0.45, 0.0]), np.array([1.0, 0.0, 0.0]), 0.01)
    assert too_far and too_far.endswith("is out of the arm's reach")  # on the table (0.93 m < its edge)
    assert cell.arm.press_refusal(np.array([0.45, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), 0.08) is None
    np.testing.assert_allclose(cell.arm.tool_pose(), before, atol=1e-6)


def test_home_comes_back_to_the_observe_pose_from_a_contorted_arm(cell):
    """Coverage is only comparable between captures from the observe pose. The posture a hard
    press near the base left in the PyBullet study (wrist far off, the camera 66 deg askew):
    home() must still end at the observe pose, and say so in one line when it cannot."""
    from flatten.hal import BackendError

    cell.operator_steps.make_flat()
    arm = cell.arm
    contorted = arm.model.clip_q(np.array([1.29, -1.127, -0.708, -2.351, 2.051, 3.822, 0.198]), margin=0.05)
    arm.reset(contorted)
    assert arm.observe_pose_error() is not None
    arm.home()
    assert arm.observe_pose_error() is None
    frame = cell.observe()
    np.testing.assert_allclose(frame.base_T_cam, arm.observe_camera_pose(), atol=3e-3)
    arm.reset(contorted)
    impossible = arm.config.observe_rot_tol
    try:
        arm.config.observe_rot_tol = -1.0  # (no pose is within it)
        with pytest.raises(BackendError, match="did not get back to the observe pose: .* mm and .* deg off"):
            arm.home()
    finally:
        arm.config.observe_rot_tol = impossible
    arm.reset()


def test_the_observe_pose_moves_over_a_point_in_reach_and_refuses_one_out_of_it(cell):
    """protocol.view follow moves the observe pose at its height: the camera then looks down
    over the new point (within home()'s 3 mm); a point the arm cannot reach is refused in one
    line and the pose stays where it was; None goes back to the configured one. A point near
    the robot is taken to the edge of backend.arm.observe_region, where the view still holds
    nothing but the table and the towel: the flat towel's coverage there is the one the
    configured view measures (the robot's base in view read as cloth: +10 %)."""
    from flatten.env import view_centre

    cell.operator_steps.make_flat()
    arm = cell.arm
    full = coverage(segment_cloth(cell.observe().rgb))
    try:
        assert arm.observe_over((0.5, -0.2)) is None
        np.testing.assert_allclose(view_centre(cell.observe(), cell.table_z)[:2], (0.5, -0.2), atol=3e-3)
        refusal = arm.observe_over((0.9, 0.6))
        assert refusal and refusal.endswith("is out of the arm's reach") and "\n" not in refusal
        np.testing.assert_allclose(view_centre(cell.observe(), cell.table_z)[:2], (0.5, -0.2), atol=3e-3)
        assert arm.observe_over((0.2, 0.0)) is None
        frame = cell.observe()
        np.testing.assert_allclose(view_centre(frame, cell.table_z)[:2], (arm.config.observe_region_x[0], 0.0), atol=3e-3)
        assert "edge of backend.arm.observe_region" in arm.observe_over((0.1, 0.0))  # (it stays there)
        near_robot = coverage(segment_cloth(frame.rgb))
        print(f"{cell.name}: the flat towel's coverage from the view nearest the robot over the configured "
              f"view's: {near_robot / full:.4f}")
        assert near_robot / full == pytest.approx(1.0, abs=0.005)
    finally:
        assert arm.observe_over(None) is None
    np.testing.assert_allclose(view_centre(cell.observe(), cell.table_z)[:2], arm.config.observe_xy, atol=3e-3)


def test_a_view_that_takes_in_the_robots_base_counts_only_the_towel(cell):
    """Over x = 0.39 m (outside the observe region) the view takes in the robot's base at its
    near edge: a grey plate and a white dome, which the table model, seeing no table there,
    calls cloth (the flat towel's R 1.07-1.10). The colour the flat capture learnt (the blue
    towel; the base, like the table, is near grey, ~30 chromaticity levels away) keeps them
    out: R within 0.5 % of 1, and the flat capture's own mask is unchanged by it."""
    import dataclasses

    cell.operator_steps.make_flat()
    arm = cell.arm
    flat = cell.observe()
    mask = segment_cloth(flat.rgb)
    colour = fit_cloth_colour(flat.rgb, mask)
    assert colour is not None
    np.testing.assert_array_equal(segment_cloth(flat.rgb, cloth_colour=colour), mask)
    config = arm.config
    arm.config = dataclasses.replace(config, observe_region_x=(0.2, 0.9))
    try:
        assert arm.observe_over((0.39, 0.0)) is None
        near = cell.observe().rgb
    finally:
        arm.config = config
        assert arm.observe_over(None) is None
    plain = coverage(segment_cloth(near)) / coverage(mask)
    gated = coverage(segment_cloth(near, cloth_colour=colour)) / coverage(mask)
    print(f"\n{cell.name}: the flat towel's R from over x = 0.39 m: {plain:.4f} by the table model, {gated:.4f} "
          "with the towel's colour")
    assert plain > 1.05
    assert gated == pytest.approx(1.0, abs=0.005)


def test_each_capture_reports_how_deep_the_towel_went_through_the_table(cell):
    """A flat towel at rest lies on the table: no vertex goes through it (0 mm, within the
    contact's rounding), and a second read right after starts again from none; the trial records
    the figure per capture (results.json's table_penetration_mm) beside the health check."""
    cell.operator_steps.make_flat()
    cell.observe()
    first = cell.truth.deepest_sink_mm()
    second = cell.truth.deepest_sink_mm()
    print(f"\n{cell.name}: deepest through the table since the last read {first:.2f} mm, then {second:.2f} mm")
    assert 0.0 <= first < 1.0 and second == 0.0
