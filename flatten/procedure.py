"""The paper's 7-step procedure, one trial at a time.

1 flatten the cloth; 2 capture the flat image and its coverage C; 3 make wrinkles;
4 perceive and choose an operation point and direction; 5 press and drag; 6 return to the
observe pose and capture, coverage F; 7 repeat 4-6 until R = F / C > 0.99 or max_steps.
"""

from __future__ import annotations

import time

import numpy as np

from flatten.env import FlattenEnv, observation_for_policy
from flatten.hal import BackendError, Workcell
from flatten.metrics import is_flat
from flatten.perception import NoClothError
from flatten.perception.segmentation import SegmentParams
from flatten.policies import Policy, TrialStop
from flatten.trial import ProtocolParams, StepRecord, TrialObserver, TrialResult

# (the trial's records live in flatten/trial.py; imported from here too by older callers)
__all__ = ["ProtocolParams", "StepRecord", "TrialObserver", "TrialResult", "run_trial"]


def run_trial(
    workcell: Workcell,
    policy: Policy,
    protocol: ProtocolParams,
    segment: SegmentParams,
    rng: np.random.Generator,
    observer: TrialObserver | None = None,
) -> TrialResult:
    """One trial. `rng` drives the wrinkling and the policy (spawned into two streams so
    that every method meets the same wrinkled cloth for the same seed)."""
    wrinkle_rng, policy_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(int(rng.integers(2**63))).spawn(2))
    t0 = time.perf_counter()
    env = FlattenEnv(workcell, protocol, segment, observer, privileged=policy.needs_ground_truth)
    result = TrialResult(full_coverage=0.0, initial_coverage=0.0, coverage=[], relative_coverage=[], steps=0,
                         success=False, stop_reason="", wall_time_s=0.0)
    try:
        policy.begin_trial(workcell)
        _run_steps(env, policy, wrinkle_rng, policy_rng, result)
    except BackendError as err:  # a lost connection, Ctrl-C at a prompt, ... mid-trial: keep the record
        result.stop_reason = f"{workcell.trouble_kind}: {err}"
    except KeyboardInterrupt:
        result.stop_reason = "interrupted: Ctrl-C"
    finally:
        policy.end_trial()
    result.wall_time_s = time.perf_counter() - t0
    return result


def _run_steps(env: FlattenEnv, policy: Policy, wrinkle_rng: np.random.Generator, policy_rng: np.random.Generator,
               result: TrialResult) -> None:
    """Steps 1-7 as a loop over the environment, filling `result` as they go (a trial that
    ends early keeps what it had)."""
    obs, info = env.reset(options={"rng": wrinkle_rng})  # 1-3
    result.full_coverage = env.full_coverage
    result.initial_coverage = env.coverages[0]
    _keep(env, result)
    while not env.stop_reason:
        try:  # 4
            action = policy.act(observation_for_policy(obs, info), policy_rng)
        except NoClothError as err:
            result.stop_reason = f"no_cloth: {err}"
            break
        except TrialStop as err:  # the policy ends the trial (a person's timeout, a replay run out)
            result.stop_reason = f"{err.kind}: {err}"
            break
        obs, _, _, _, info = env.step(action)  # 5-6 (or a refusal: choose again)
        if "record" in info:
            result.actions.append(info["record"])
        _keep(env, result)  # 7: loop
    if env.stop_reason:
        result.stop_reason, result.success = env.stop_reason, env.success
    elif not env.protocol.stop_at_flat:  # a method's own stop (no cloth, a timeout) on a fixed horizon
        result.success = is_flat(result.relative_coverage[-1], env.protocol.flat_threshold)


def _keep(env: FlattenEnv, result: TrialResult) -> None:
    result.steps = env.steps
    result.coverage, result.relative_coverage = list(env.coverages), list(env.relative_coverages)
    result.cloth_relative_coverage, result.cloth_in_view = list(env.cloth_coverages), list(env.cloth_in_view)
    result.view_centre = [list(c) for c in env.view_centres]
