"""The paper's trial as a Gymnasium environment, on any workcell.

`reset` is the protocol's steps 1-3 (lay the cloth flat, capture it for its coverage C,
wrinkle it, capture); `step(action)` is steps 5-6 (press, drag, return to the observe pose,
capture) for the operation point and direction the caller chose in step 4; the episode ends
as step 7 says (R = F / C above the flat threshold, or max_steps drags). The procedure
(flatten/procedure.py) is a loop over this environment with one of the framework's methods;
a learning agent can drive it the same way:

    import gymnasium, flatten.env
    env = gymnasium.make("flatten/Flatten-v0", backend="sapien", overrides=["operator=gentle"])
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Observation: the camera's image ("rgb", H x W x 3 uint8) and the cloth's segmentation
("mask", H x W uint8, 1 on the cloth; after the flat capture, only pixels of the cloth's
colour as that capture showed it: `segmentation.fit_cloth_colour`). Action: (u, v, angle),
press at pixel (u, v) and drag `protocol.drag_distance_m` along the image direction
(cos angle, sin angle) (u right, v down), or a `flatten.policies.Action`. With `protocol.view: follow` each capture may come
from an observe pose moved over the cloth (`Arm.observe_over`), so an image's pixels map
onto the table through that frame's own `base_T_cam` (in `info`), never a fixed one. Reward:
the change in R the drag made. `info` holds the frame's depth, intrinsics and camera pose
(what maps a pixel onto the table), the mask as booleans, R, the coverages, the whole
cloth's R where the workcell knows it ("cloth_R": a simulator's mesh, in view or not; None
on a real cell) and the share of it in the camera's view ("cloth_in_view": R / cloth_in_view
is what an unbounded view would have measured), the steps done, the operation points the arm
refused this step, the `flatten.policies.Observation` a framework method decides on
("observation"), and, once the episode is over, `stop_reason` and `success` as `flatten.run`
records them. The episode's record (`env.record`, a `TrialResult`: every capture's coverage
and R, the drags' `StepRecord`s) is the environment's, kept as it goes.

A drag the arm refuses (out of reach, off the table) moves nothing: the step returns the
same observation with reward 0 and the refusal in `info["refusal"]`, so the caller can choose
again (`protocol.on_unreachable: next`, up to `max_refusals` points a step); with
`on_unreachable: stop`, or past max_refusals, the episode ends as `unreachable`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from flatten import ENV_ID
from flatten.geometry import depth_at, direction_to_base, invert, pixel_to_base
from flatten.hal import BackendError, DragResult, Frame, Workcell
from flatten.metrics import coverage, is_flat, relative_coverage, share_in_view
from flatten.operators import CrumpleStyle
from flatten.perception import NoClothError
from flatten.perception.segmentation import ClothColour, SegmentParams, fit_cloth_colour, segment_cloth
from flatten.policies.base import Action, Observation, Privileged
from flatten.stop_signals import uninterrupted
from flatten.timing import RECORDING, SEGMENTATION_AND_POLICY, NoTimer, StageTimer
from flatten.trial import NoObserver, ProtocolParams, StepRecord, TrialObserver, TrialResult, trial_seed, trial_streams

FOLLOW_MOVES = 2  # (protocol.view follow) observe-pose moves at most, per capture


def view_centre(frame: Frame, table_z: float) -> np.ndarray:
    """The table point (base frame) under the image's principal point."""
    k = frame.intrinsics
    return pixel_to_base((k.cx, k.cy), k, frame.base_T_cam, table_z)


class FlattenEnv(gymnasium.Env):
    """One workcell's trials, an episode each (see the module's docstring). The workcell
    stays the caller's unless `owns_workcell` (then `close()` closes it too). `privileged`
    adds `info["privileged"]`, the simulator's ground truth and the arm's reach check, for a
    method that declares `needs_ground_truth` (the oracle). `timer` (flatten/timing.py) is
    told where the environment's own time goes (segmentation, the observers)."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, workcell: Workcell, protocol: ProtocolParams | None = None,
                 segment: SegmentParams | None = None, observer: TrialObserver | None = None,
                 owns_workcell: bool = False, render_mode: str | None = None, privileged: bool = False,
                 timer: StageTimer | None = None, styles: Callable[[str], CrumpleStyle] | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.workcell = workcell
        self.protocol = protocol or ProtocolParams()
        self.segment = segment or SegmentParams()
        self.observer = observer or NoObserver()
        self.owns_workcell = owns_workcell
        self.privileged = privileged
        self.render_mode = render_mode
        self.timer = timer or NoTimer()
        self.styles = styles  # an operator's name -> its style (conf/operator/), for reset's options
        width, height = workcell.camera.image_size()
        self.observation_space = spaces.Dict({
            "rgb": spaces.Box(0, 255, (height, width, 3), np.uint8),
            "mask": spaces.Box(0, 1, (height, width), np.uint8),
        })
        self.action_space = spaces.Box(np.array([0.0, 0.0, -math.pi], np.float32),
                                       np.array([width - 1, height - 1, math.pi], np.float32), dtype=np.float32)
        self._frame: Frame | None = None
        self._mask: np.ndarray | None = None
        self._cloth_colour: ClothColour | None = None  # learnt from the flat capture (step 2)
        self.record = new_record()  # the episode's, as it goes (stop_reason "" while it runs)
        self.refused: list[tuple[float, float]] = []  # this step's refused operation points

    # --- the protocol's steps -----------------------------------------------------------
    def _look(self) -> tuple[Frame, np.ndarray]:
        """A capture and its mask, from a view moved over the cloth when protocol.view is follow."""
        frame, mask = self._capture()
        if self.protocol.view == "follow":
            for _ in range(FOLLOW_MOVES):  # one move keeps up with a drag; a second settles a far slide
                centre = self._cloth_centre_off_view(frame, mask)
                if centre is None or self.workcell.arm.observe_over(centre) is not None:
                    break
                frame, mask = self._capture()
        return frame, mask

    def _take(self, step: int, stage: str, frame: Frame, mask: np.ndarray) -> float:
        """The capture becomes the trial's current one: the observers see it, the record keeps
        its view; its coverage. Called inside `uninterrupted` with the record's own entry, so
        that a stop leaves the video, the recordings and results.json with the same captures."""
        with self.timer.stage(RECORDING):
            self.observer.on_frame(step, stage, frame, mask)
        self._frame, self._mask = frame, mask
        self.record.view_centre.append([float(x) for x in view_centre(frame, self.workcell.table_z)[:2]])
        return coverage(mask)

    def _capture(self) -> tuple[Frame, np.ndarray]:
        frame = self.workcell.observe()
        with self.timer.stage(SEGMENTATION_AND_POLICY):
            return frame, segment_cloth(frame.rgb, self.segment, self._cloth_colour)

    def _cloth_centre_off_view(self, frame: Frame, mask: np.ndarray) -> tuple[float, float] | None:
        """The table point (x, y) under the segmented cloth's centre of mass, when it lies more
        than protocol.follow_tolerance_m from the one under the image's centre; else None."""
        vv, uu = np.nonzero(mask)
        if uu.size == 0:
            return None
        centre = pixel_to_base((float(uu.mean()), float(vv.mean())), frame.intrinsics, frame.base_T_cam,
                               self.workcell.table_z)
        if np.linalg.norm(centre[:2] - view_centre(frame, self.workcell.table_z)[:2]) <= self.protocol.follow_tolerance_m:
            return None
        return float(centre[0]), float(centre[1])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        """Steps 1-3. The wrinkling draws from the generator `seed` gives, or from the task
        `options` name: {"trial": N, "operator": NAME} is trial N of that operator's style
        (default: the env's), the same wrinkled towel as `flatten.run trial=N operator=NAME`;
        {"rng": generator} draws from that generator (the procedure hands its trial's stream)."""
        super().reset(seed=seed)
        rng = self._task_rng(dict(options or {}))
        self.record, self.refused = new_record(), []
        refusal = self.workcell.arm.observe_over(None)  # every trial starts from the configured view
        if refusal:
            raise BackendError(f"the configured observe pose: {refusal}")
        self._cloth_colour = None
        steps = self.workcell.operator_steps
        steps.make_flat()  # 1
        flat = self._look()  # 2
        with uninterrupted():
            self.record.full_coverage = self._take(0, "flat", *flat)
        if self.record.full_coverage <= 0:
            raise NoClothError("the flat cloth is not in view (coverage 0); check the camera and segmentation")
        # the cloth alone on the table: its colour tells it from whatever else comes into view
        if self._frame is not None and self._mask is not None:
            self._cloth_colour = fit_cloth_colour(self._frame.rgb, self._mask, self.segment)
        self.record.wrinkling_moves = steps.make_wrinkles(rng)  # 3
        wrinkled = self._look()
        with uninterrupted():
            self._record_coverage(self._take(0, "wrinkled", *wrinkled))
            self.record.initial_coverage = self.record.coverage[0]
        self._judge(self.workcell.health())
        return self._observation(), self._info()

    def _task_rng(self, options: dict[str, Any]) -> np.random.Generator:
        """The wrinkling's generator of reset's `options` (see reset)."""
        unknown = sorted(set(options) - {"rng", "trial", "operator"})
        if unknown:
            raise ValueError(f"unknown reset option {unknown[0]!r}; reset takes: trial, operator, rng")
        if "rng" in options:
            if "trial" in options or "operator" in options:
                raise ValueError("reset options: give 'rng', or 'trial' and 'operator', not both")
            if not isinstance(options["rng"], np.random.Generator):
                raise ValueError(f"options['rng'] must be a numpy.random.Generator, got {type(options['rng']).__name__}")
            return options["rng"]
        if "trial" not in options and "operator" not in options:
            return self.np_random
        steps = self.workcell.operator_steps
        if "operator" in options:
            if self.styles is None:
                raise ValueError("options['operator'] needs the environment of gymnasium.make('flatten/Flatten-v0', ...), "
                                 "which knows conf/operator/")
            steps.style = self.styles(str(options["operator"]))
        trial = options.get("trial", 0)
        if not isinstance(trial, int) or isinstance(trial, bool) or trial < 0:
            raise ValueError(f"options['trial'] must be a non-negative integer, got {trial!r}")
        return trial_streams(np.random.default_rng(trial_seed(steps.style.name, trial)))[0]

    def step(self, action: Action | np.ndarray | Any) -> tuple[dict, float, bool, bool, dict]:
        """Steps 5-6 for the operation point and direction of `action` (step 4's choice)."""
        if self.record.stop_reason:  # over (also when reset's capture was already flat): nothing moves
            return self._observation(), 0.0, *self._ended(), self._info()
        if self._frame is None:
            raise RuntimeError("FlattenEnv.step before reset()")
        action = action if isinstance(action, Action) else action_from_array(action)
        frame, arm = self._frame, self.workcell.arm
        start = pixel_to_base(action.pixel, frame.intrinsics, frame.base_T_cam, self.workcell.table_z,
                              depth_at(frame.depth, action.pixel))
        direction = direction_to_base(action.pixel, action.direction, frame.intrinsics, frame.base_T_cam,
                                      self.workcell.table_z)
        refusal = arm.press_refusal(start, direction, self.protocol.drag_distance_m)
        if refusal:
            if self.protocol.on_unreachable == "stop" or len(self.refused) + 1 >= self.protocol.max_refusals:
                tried = f" (after {len(self.refused) + 1} operation points)" if self.refused else ""
                self.record.stop_reason = f"unreachable: {refusal}{tried}"
                self._settle_success()
                return self._observation(), 0.0, *self._ended(), self._info(refusal)
            self.refused.append(action.pixel)
            return self._observation(), 0.0, False, False, self._info(refusal)
        before = self.record.relative_coverage[-1]
        drag: DragResult = arm.press_drag(start, direction, self.protocol.drag_distance_m)  # 5
        trouble = self.workcell.health()
        if trouble:  # the drag broke the simulation: no capture of what is left
            self._judge(trouble)
            return self._observation(), 0.0, *self._ended(), self._info()
        after = self._look()  # 6
        with uninterrupted():  # (the capture, the step's record and the observers' step: all or none)
            self._record_coverage(self._take(self.record.steps + 1, "after_drag", *after))
            self.record.steps += 1
            record = StepRecord(
                step=self.record.steps, pixel=list(action.pixel), direction_px=list(action.direction),
                start_base=[float(x) for x in start], direction_base=[float(x) for x in direction],
                coverage=self.record.coverage[-1], relative_coverage=self.record.relative_coverage[-1],
                max_normal_force=float(drag.max_normal_force), drag_completed=bool(drag.completed),
                fallback=action.info.get("fallback"), refused=len(self.refused),
            )
            self.refused = []
            self.record.actions.append(record)
            with self.timer.stage(RECORDING):
                self.observer.on_action(self.record.steps, frame, action, record)
        self._judge(self.workcell.health())  # 7
        return (self._observation(), self.record.relative_coverage[-1] - before, *self._ended(),
                self._info() | {"record": record})

    def _record_coverage(self, current: float) -> None:
        rec = self.record
        rec.coverage.append(current)
        rec.relative_coverage.append(relative_coverage(current, rec.full_coverage))
        truth = self.workcell.truth
        if truth is None:
            return
        whole = truth.cloth_coverage()
        if whole is not None:
            rec.cloth_relative_coverage.append(whole)
        sink = truth.deepest_sink_mm()
        if sink is not None:
            rec.table_penetration_mm.append(round(sink, 2))
        mesh = truth.ground_truth()
        if self._frame is not None and "vertices" in mesh and "faces" in mesh:
            frame = self._frame
            rec.cloth_in_view.append(share_in_view(mesh["vertices"], mesh["faces"], frame.intrinsics,
                                                   invert(frame.base_T_cam)))

    def _judge(self, trouble: str | None) -> None:
        """Step 7: whether the episode is over after a capture, in the protocol's order."""
        p, rec = self.protocol, self.record
        r = rec.relative_coverage[-1] if rec.relative_coverage else 0.0
        if trouble:
            rec.stop_reason = f"{self.workcell.trouble_kind}: {trouble}"
            return
        if r > p.max_relative_coverage:
            rec.stop_reason = (f"bad_view: R = {r:.2f} is more than the flat cloth could cover "
                                f"(protocol.max_relative_coverage {p.max_relative_coverage}); "
                                "something else was segmented as cloth")
        elif p.stop_at_flat and is_flat(r, p.flat_threshold):
            rec.success, rec.stop_reason = True, "flat"
        elif rec.steps >= p.max_steps:
            rec.stop_reason = "max_steps"
        self._settle_success()

    def _settle_success(self) -> None:
        """A fixed-horizon episode (stop_at_flat false) succeeds when its last R is flat,
        however it ended, unless the view was bad or the workcell in trouble."""
        rec = self.record
        if rec.stop_reason and not self.protocol.stop_at_flat and not rec.stop_reason.startswith("bad_view"):
            rec.success = is_flat(rec.relative_coverage[-1], self.protocol.flat_threshold)

    def stop(self, reason: str) -> None:
        """End the episode for a reason of the caller's (a method that found no cloth, a
        person who timed out): the record keeps it; on a fixed horizon it is judged by its
        last R, as any other end."""
        if not self.record.stop_reason:
            self.record.stop_reason = reason
            if not self.protocol.stop_at_flat:
                self.record.success = is_flat(self.record.relative_coverage[-1], self.protocol.flat_threshold)

    def _ended(self) -> tuple[bool, bool]:
        """(terminated, truncated): a max_steps end is the horizon, every other end the task's."""
        reason = self.record.stop_reason
        if not reason:
            return False, False
        return reason != "max_steps", reason == "max_steps"

    # --- what the caller gets -----------------------------------------------------------
    def _observation(self) -> dict[str, np.ndarray]:
        assert self._frame is not None and self._mask is not None
        # (new arrays every call: a refused drag returns the same view, and a caller may keep both)
        return {"rgb": self._frame.rgb.copy(), "mask": self._mask.astype(np.uint8)}

    def _info(self, refusal: str | None = None) -> dict[str, Any]:
        frame, mask, rec = self._frame, self._mask, self.record
        assert frame is not None and mask is not None
        privileged = None
        if self.privileged:
            cell = self.workcell
            mesh = cell.truth.ground_truth() if cell.truth is not None else {}
            privileged = Privileged(mesh, cell.table_z, cell.arm.press_refusal)
        info: dict[str, Any] = {
            "depth": None if frame.depth is None else frame.depth.copy(), "intrinsics": frame.intrinsics,
            "base_T_cam": frame.base_T_cam.copy(), "mask": mask.copy(),
            "R": rec.relative_coverage[-1],
            "cloth_R": rec.cloth_relative_coverage[-1] if rec.cloth_relative_coverage else None,
            "cloth_in_view": rec.cloth_in_view[-1] if rec.cloth_in_view else None,
            "coverage": rec.coverage[-1], "full_coverage": rec.full_coverage, "steps": rec.steps,
            "refused": tuple(self.refused), "refusal": refusal,
            "observation": Observation(rgb=frame.rgb, depth=frame.depth, intrinsics=frame.intrinsics,
                                       base_T_cam=frame.base_T_cam, mask=mask, refused=tuple(self.refused),
                                       privileged=privileged),
        }
        if rec.stop_reason:
            info |= {"stop_reason": rec.stop_reason, "success": rec.success}
        if privileged is not None:
            info["privileged"] = privileged
        return info

    def render(self) -> np.ndarray | None:
        return None if self._frame is None else self._frame.rgb

    def close(self) -> None:
        if self.owns_workcell:
            self.workcell.close()


def action_from_array(action: Any) -> Action:
    """(u, v, angle) -> an Action pressing at (u, v) and dragging along (cos, sin) of angle."""
    a = np.asarray(action, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all():
        raise ValueError(f"a FlattenEnv action is (u, v, angle) with finite numbers, got {action!r}")
    return Action(pixel=(a[0], a[1]), direction=(math.cos(a[2]), math.sin(a[2])), info={"source": "array"})


def make_env(backend: str = "sapien", overrides: list[str] | tuple[str, ...] = (),
             render_mode: str | None = None) -> FlattenEnv:
    """The environment of `python -m flatten.run backend=BACKEND OVERRIDES...`: the same
    config (conf/, with its checks: a bad key or value is one UsageError line), the
    workcell it builds (and owns) and the hand-eye calibration it uses."""
    from flatten.backends import make_workcell
    from flatten.config import check_choice, compose_trial

    check_choice("backend", backend)
    _, spec = compose_trial([f"backend={backend}", *overrides])

    def style_of(name: str) -> CrumpleStyle:
        check_choice("operator", name)
        return compose_trial([f"backend={backend}", *overrides, f"operator={name}"])[1].operator

    cell = make_workcell(spec.backend, spec.backend_config, spec.operator)
    if spec.hand_eye is not None:
        cell.tool_T_cam = spec.hand_eye
    return FlattenEnv(cell, spec.protocol, spec.segment, owns_workcell=True, render_mode=render_mode, styles=style_of)


def new_record() -> TrialResult:
    """An episode's record before its first capture."""
    return TrialResult(full_coverage=0.0, initial_coverage=0.0, coverage=[], relative_coverage=[], steps=0,
                       success=False, stop_reason="", wall_time_s=0.0)

__all__ = ["ENV_ID", "FlattenEnv", "action_from_array", "make_env", "new_record"]
