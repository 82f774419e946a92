"""flatten.env.FlattenEnv: the trial as a Gymnasium environment (the procedure loops over it)."""

from __future__ import annotations

import math
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from backends.synthetic.workcell import SyntheticWorkcell
from flatten.env import ENV_ID, FlattenEnv, action_from_array
from flatten.hal import DragResult
from flatten.perception.segmentation import SegmentParams
from flatten.procedure import run_trial
from flatten.trial import ProtocolParams


def synthetic_env(**protocol) -> FlattenEnv:
    return FlattenEnv(SyntheticWorkcell(gain=0.6), ProtocolParams(**protocol), SegmentParams())


def on_cloth(info) -> np.ndarray:
    """(u, v, angle) at the cloth's centroid, dragging along +u."""
    vs, us = np.nonzero(info["mask"])
    return np.array([us.mean(), vs.mean(), 0.0], np.float32)


def test_gymnasiums_checker_passes_on_the_synthetic_workcell():
    env = synthetic_env(max_steps=3)
    check_env(env, skip_render_check=False)  # spaces, reset(seed) determinism, step's returns


def test_a_drag_is_rewarded_by_the_change_in_R_and_the_horizon_truncates():
    env = synthetic_env(max_steps=2, stop_at_flat=False)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    r0 = info["R"]
    assert r0 < 0.99 and "stop_reason" not in info
    obs, reward, terminated, truncated, info = env.step(on_cloth(info))
    # the synthetic cloth gets back 60 % of its missing coverage a drag
    assert reward == pytest.approx(info["R"] - r0) and reward > 0.05
    assert (terminated, truncated, info["steps"]) == (False, False, 1)
    assert info["record"].step == 1 and info["record"].relative_coverage == info["R"]
    obs, reward, terminated, truncated, info = env.step(on_cloth(info))
    assert (terminated, truncated) == (False, True)  # the horizon, not the task, ended it
    assert info["stop_reason"] == "max_steps" and info["steps"] == 2
    # an episode that is over moves nothing
    pose = env.workcell.arm.tool_pose()
    _, reward, _, truncated, after = env.step(on_cloth(info))
    assert reward == 0.0 and truncated and after["steps"] == 2
    np.testing.assert_array_equal(env.workcell.arm.tool_pose(), pose)


def test_reaching_flat_terminates_with_success():
    env = synthetic_env(max_steps=20, flat_threshold=0.9)
    _, info = env.reset(seed=0)
    terminated = False
    while not terminated:
        _, _, terminated, truncated, info = env.step(on_cloth(info))
        assert not truncated
    assert info["stop_reason"] == "flat" and info["success"] and info["R"] > 0.9


class _RefusingArm:
    """Refuses every press left of u_min in the base frame's y (the synthetic image's u runs along -y)."""

    def __init__(self, arm, limit_y: float) -> None:
        self._arm, self.limit_y, self.drags = arm, limit_y, 0

    def press_refusal(self, start, direction, distance):
        return "out of reach" if start[1] > self.limit_y else None

    def press_drag(self, start, direction, distance) -> DragResult:
        self.drags += 1
        return self._arm.press_drag(start, direction, distance)

    def __getattr__(self, name):
        return getattr(self._arm, name)


@pytest.mark.parametrize("on_unreachable", ["next", "stop"])
def test_a_refused_drag_moves_nothing_and_the_protocol_decides_what_follows(on_unreachable):
    cell = SyntheticWorkcell(gain=0.6)
    arm = _RefusingArm(cell.arm, limit_y=0.0)
    cell.arm = arm
    env = FlattenEnv(cell, ProtocolParams(max_steps=3, on_unreachable=on_unreachable, max_refusals=3), SegmentParams())
    obs, info = env.reset(seed=1)
    left = np.array([5.0, 120.0, 0.0], np.float32)  # u small: base y large, refused
    obs2, reward, terminated, truncated, info2 = env.step(left)
    assert arm.drags == 0 and reward == 0.0 and info2["refusal"] == "out of reach"
    np.testing.assert_array_equal(obs2["rgb"], obs["rgb"])
    if on_unreachable == "stop":
        assert terminated and info2["stop_reason"] == "unreachable: out of reach"
        return
    assert not (terminated or truncated) and info2["refused"] == ((5.0, 120.0),)
    env.step(left)
    _, _, terminated, _, info3 = env.step(left)  # the third refusal of the step is the last allowed
    assert terminated and info3["stop_reason"] == "unreachable: out of reach (after 3 operation points)"


def test_actions_are_pixels_and_an_angle_in_the_image():
    a = action_from_array([10.0, 20.0, math.pi / 2])
    assert a.pixel == (10.0, 20.0) and a.direction == pytest.approx((0.0, 1.0), abs=1e-12)
    with pytest.raises(ValueError, match=r"\(u, v, angle\)"):
        action_from_array([1.0, 2.0])


def test_the_procedure_is_the_environments_loop():
    """run_trial's result is what stepping the environment with the same method gives."""
    from flatten.policies.registry import make_policy

    protocol = ProtocolParams(max_steps=4, flat_threshold=0.999)
    result = run_trial(SyntheticWorkcell(gain=0.6), make_policy("random"), protocol, SegmentParams(),
                       np.random.default_rng(7))
    wrinkle_seed, policy_seed = np.random.SeedSequence(int(np.random.default_rng(7).integers(2**63))).spawn(2)
    env = FlattenEnv(SyntheticWorkcell(gain=0.6), protocol, SegmentParams())
    obs, info = env.reset(options={"rng": np.random.default_rng(wrinkle_seed)})
    policy, rng, done = make_policy("random"), np.random.default_rng(policy_seed), False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.act(info["observation"], rng))
        done = terminated or truncated
    assert result.relative_coverage == env.record.relative_coverage
    assert result.stop_reason == info["stop_reason"] and result.steps == info["steps"] == 4


def test_importing_flatten_registers_the_environment():
    """`import flatten` is enough for gymnasium.make (a fresh interpreter: nothing else imported)."""
    code = ("import sys, gymnasium, flatten; print(gymnasium.registry['flatten/Flatten-v0'].entry_point, "
            "'flatten.env' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["flatten.env:make_env", "False"]
    assert ENV_ID in gymnasium.registry


def test_a_bad_override_for_gymnasium_make_is_one_line():
    from flatten.errors import UsageError

    with pytest.raises(UsageError, match="protocol.max_stepz"):
        gymnasium.make(ENV_ID, backend="sapien", overrides=["protocol.max_stepz=2"])


@pytest.mark.slow
def test_gymnasium_make_runs_a_random_agent_on_sapien():
    """A quick episode of the registered environment on SAPIEN, as a Gymnasium user runs one."""
    env = gymnasium.make(ENV_ID, backend="sapien", overrides=["protocol=quick", "protocol.max_steps=2",
                                                              "protocol.stop_at_flat=false", "operator=gentle"])
    try:
        obs, info = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        first = obs["rgb"].copy()
        obs_again, _ = env.reset(seed=0)  # the same seed, the same wrinkled towel
        np.testing.assert_array_equal(obs_again["rgb"], first)
        rng, steps, done = np.random.default_rng(0), 0, False
        while not done:
            vs, us = np.nonzero(obs["mask"])  # a random agent that presses somewhere on the towel
            k = rng.integers(len(us))
            obs, reward, terminated, truncated, info = env.step(
                np.array([us[k], vs[k], rng.uniform(-math.pi, math.pi)], np.float32))
            assert np.isfinite(reward)
            steps += "record" in info
            done = terminated or truncated
        assert info["stop_reason"] in ("max_steps", "flat") or info["stop_reason"].startswith("unreachable")
        assert info["steps"] == steps <= 2
    finally:
        env.close()


def test_only_a_method_that_declares_it_gets_the_ground_truth():
    from flatten.policies.registry import image_policy_names, policy_class

    assert [n for n in ("oracle", "random", "proposed", "human", "replay") if policy_class(n).needs_ground_truth] == ["oracle"]
    assert image_policy_names() == ["heuristic", "learned", "proposed", "random"]
    for privileged in (False, True):
        env = FlattenEnv(SyntheticWorkcell(gain=0.6), ProtocolParams(), SegmentParams(), privileged=privileged)
        obs, info = env.reset(seed=0)
        seen = info["observation"].privileged
        assert (seen is not None) == privileged
    assert seen.table_z == 0.0 and seen.press_refusal(np.zeros(3), np.array([1.0, 0, 0]), 0.08) is None
    np.testing.assert_array_equal(seen.ground_truth["vertices"], env.workcell.truth.ground_truth()["vertices"])


def test_the_oracle_without_a_mesh_is_one_line():
    from flatten.errors import UsageError
    from flatten.policies.registry import make_policy

    with pytest.raises(UsageError, match="cloth mesh") as err:
        run_trial(SyntheticWorkcell(gain=0.6, mesh=False), make_policy("oracle"), ProtocolParams(max_steps=1),
                  SegmentParams(), np.random.default_rng(0))
    assert "\n" not in str(err.value)


@pytest.mark.slow
def test_the_view_follows_a_towel_that_a_drag_slid_whole():
    """Coulomb with the towel (conf/cloth/towel.yaml): the fingertip's grip at 4 N, up to
    (1.1 - 0.26) x 4 = 3.4 N, is ~30 x what holds the 0.48 N towel on the table (0.125 N), so
    each 8 cm drag slides the flat towel whole about 8 cm. Three drags along the image's +u
    (the base's -y) take its far edge 0.175 + 0.24 = 0.415 m off the middle of the fixed
    view, which ends 0.345 m out: that camera would see ~80 % of it. With protocol.view follow
    the observe pose moves with the towel, so the whole towel stays in view at every capture
    and R stays flat, and the view's centre has moved with the towel."""
    from flatten.env import make_env
    from flatten.geometry import invert
    from flatten.metrics import share_in_view

    env = make_env("sapien", ["operator=none", "protocol=quick", "protocol.stop_at_flat=false"])
    try:
        assert env.protocol.view == "follow"
        obs, info = env.reset(seed=0)
        fixed_pose = info["base_T_cam"].copy()
        for _ in range(3):
            obs, _, _, _, info = env.step(on_cloth(info))
        truth = env.workcell.truth.ground_truth()
        fixed_share = share_in_view(truth["vertices"], truth["faces"], info["intrinsics"], invert(fixed_pose))
        moved = np.asarray(env.record.view_centre[-1]) - env.record.view_centre[0]
        print(f"sapien, 3 drags of 8 cm along -y: R {[round(r, 3) for r in env.record.relative_coverage]}, share in "
              f"view {[round(s, 3) for s in env.record.cloth_in_view]}, the view moved {np.round(moved, 3).tolist()} m, "
              f"the fixed view would see {fixed_share:.3f}")
        assert min(env.record.cloth_in_view) >= 0.98
        assert fixed_share < 0.9  # the drags did take the towel out of the fixed view
        assert moved[1] < -0.15 and abs(moved[0]) < 0.05
        assert info["R"] >= 0.97
    finally:
        env.close()


def test_the_view_protocol_is_checked():
    with pytest.raises(ValueError, match="protocol.view must be follow or fixed"):
        ProtocolParams(view="wide")
    with pytest.raises(ValueError, match="protocol.follow_tolerance_m must be positive"):
        ProtocolParams(follow_tolerance_m=0.0)


def test_what_comes_into_view_after_the_flat_capture_is_cloth_only_in_the_cloths_colour():
    """The table model calls anything not the table's colour cloth. From the flat capture on,
    the env keeps only pixels of the colour that capture showed the cloth in, so a grey thing
    that comes into view later (a robot's base at the image's edge) leaves R as it was, where
    the table model alone counts it as cloth."""
    import dataclasses

    def env_with(threshold: float | None, base: bool) -> float:
        cell = SyntheticWorkcell(gain=0.6)
        capture = cell.camera.capture

        def capture_with_base():
            frame = capture()
            if base and cell.state.wrinkle > 0:  # after the flat capture
                rgb = frame.rgb.copy()
                rgb[200:240, 60:180] = (225, 225, 222)  # a white dome
                frame = dataclasses.replace(frame, rgb=rgb)
            return frame

        cell.camera.capture = capture_with_base  # type: ignore[method-assign]
        env = FlattenEnv(cell, ProtocolParams(view="fixed"), SegmentParams(cloth_colour_threshold=threshold))
        return env.reset(seed=0)[1]["R"]

    without = env_with(8.0, base=False)
    assert env_with(None, base=False) == without  # nothing else in view: the same mask
    assert env_with(8.0, base=True) == pytest.approx(without, abs=1e-3)
    assert env_with(None, base=True) > without + 0.1


@pytest.mark.slow
@pytest.mark.parametrize("backend, overrides", [("sapien", []), ("pybullet", ["backend.solver.resolution=15"])])
def test_gymnasiums_checker_passes_on_the_registered_environment_of_each_engine(backend, overrides):
    """check_env on `gymnasium.make(...).unwrapped`: with the env's spec its determinism checks
    run (reset(seed) -> reset() -> reset(seed) must give the same observation), here with the
    default operator's wrinkles and the camera following the towel. A reset teleports the arm
    to the observe configuration with its step count at 0, and each return to the observe pose
    ends on that configuration, so a reset does not depend on where the last one left the arm."""
    env = gymnasium.make(ENV_ID, backend=backend, overrides=["protocol=quick", *overrides])
    try:
        assert env.spec is not None and env.spec.id == ENV_ID
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_reset_with_a_trial_and_an_operator_is_that_trial_of_flatten_run(tmp_path):
    """reset(options={"trial": N, "operator": NAME}) wrinkles the towel as `flatten.run trial=N
    operator=NAME` does (the seed from the operator's name and the trial, the wrinkling's stream
    of it), so the first R is the run's; another trial is another towel."""
    from conftest import synthetic_run

    record = synthetic_run(tmp_path, "trial=3", "operator=gentle")
    env = gymnasium.make(ENV_ID, backend="synthetic", overrides=["protocol=quick"])
    try:
        _, info = env.reset(options={"trial": 3, "operator": "gentle"})
        assert env.unwrapped.workcell.operator_steps.style.name == "gentle"
        assert info["R"] == record["relative_coverage"][0]
        _, other = env.reset(options={"trial": 4, "operator": "gentle"})
        assert other["R"] != info["R"]
        with pytest.raises(ValueError, match="unknown reset option 'trail'"):
            env.reset(options={"trail": 3})
    finally:
        env.close()
