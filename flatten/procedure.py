"""The paper's 7-step procedure, one trial at a time.

1 flatten the cloth; 2 capture the flat image and its coverage C; 3 make wrinkles;
4 perceive and choose an operation point and direction; 5 press and drag; 6 return to the
observe pose and capture, coverage F; 7 repeat 4-6 until R = F / C > 0.99 or max_steps.
"""

from __future__ import annotations

import time

import numpy as np

from flatten.env import FlattenEnv
from flatten.hal import BackendError, Workcell
from flatten.perception import NoClothError
from flatten.perception.segmentation import SegmentParams
from flatten.policies.base import Policy, TrialStop
from flatten.timing import SEGMENTATION_AND_POLICY, NoTimer, StageTimer
from flatten.trial import ProtocolParams, TrialObserver, TrialResult, trial_streams

__all__ = ["run_trial"]


def run_trial(
    workcell: Workcell,
    policy: Policy,
    protocol: ProtocolParams,
    segment: SegmentParams,
    rng: np.random.Generator,
    observer: TrialObserver | None = None,
    timer: StageTimer | None = None,
) -> TrialResult:
    """One trial. `rng` drives the wrinkling and the policy (spawned into two streams so
    that every method meets the same wrinkled cloth for the same seed); `timer`
    (flatten/timing.py) is told where the time goes."""
    wrinkle_rng, policy_rng = trial_streams(rng)
    timer = timer or NoTimer()
    t0 = time.perf_counter()
    env = FlattenEnv(workcell, protocol, segment, observer, privileged=policy.needs_ground_truth, timer=timer)
    try:
        policy.begin_trial(workcell)
        _run_steps(env, policy, wrinkle_rng, policy_rng, timer)
    except BackendError as err:  # a lost connection, Ctrl-C at a prompt, ... mid-trial: keep the record
        env.record.stop_reason = f"{workcell.trouble_kind}: {err}"
    except KeyboardInterrupt:
        env.record.stop_reason = "interrupted: Ctrl-C"
    finally:
        policy.end_trial()
    env.record.wall_time_s = time.perf_counter() - t0
    return env.record


def _run_steps(env: FlattenEnv, policy: Policy, wrinkle_rng: np.random.Generator, policy_rng: np.random.Generator,
               timer: StageTimer) -> None:
    """Steps 1-7 as a loop over the environment, whose record keeps what the trial did (a
    trial that ends early keeps what it had)."""
    _, info = env.reset(options={"rng": wrinkle_rng})  # 1-3
    while not env.record.stop_reason:
        try:  # 4
            with timer.stage(SEGMENTATION_AND_POLICY):
                action = policy.act(info["observation"], policy_rng)
        except NoClothError as err:
            env.stop(f"no_cloth: {err}")
            break
        except TrialStop as err:  # the policy ends the trial (a person's timeout, a replay run out)
            env.stop(f"{err.kind}: {err}")
            break
        _, _, _, _, info = env.step(action)  # 5-6 (or a refusal: choose again); 7: loop
