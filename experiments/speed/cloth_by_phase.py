"""Where a SAPIEN trial's cloth time goes, by the arm's phase (one core):

    taskset -c 0 .venv/bin/python experiments/speed/cloth_by_phase.py [HYDRA OVERRIDES ...]

Runs one trial as `python -m flatten.run` does (the default: proposed, moderate, trial 0;
`protocol.stop_at_flat=false method=random` is the 20-drag trial of experiments/speed/README.md) and counts, for
each phase of the arm's press-and-drag (approach, descent and press, drag and hold, lift,
return; "outside" is the operator's wrinkling and the observe moves), the cloth hook's calls,
the calls that stepped the towel (it is skipped at rest with the finger away), the simulated
seconds they stepped and their wall time. Prints one JSON line a phase, then the trial's.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import backends.sapien.workcell as sapien_workcell  # noqa: E402
from flatten.config import compose_trial  # noqa: E402
from flatten.job import check_run_keys, run_job  # noqa: E402
from flatten.provenance import git_state  # noqa: E402

PHASES = {-1: "outside a press", 0: "approach", 1: "descent and press", 2: "drag and hold", 3: "lift", 4: "return"}


def main(argv: list[str]) -> None:
    counts: dict[int, list[float]] = defaultdict(lambda: [0, 0, 0.0, 0.0])  # calls, stepped, sim s, wall s
    step_cloth = sapien_workcell.SapienWorkcell._step_cloth

    def counted(self, t, ball, ball_velocity) -> None:
        arm = self.arm
        phase = arm._phase if getattr(arm, "_trace", None) is not None else -1  # a press is being traced
        before, start = self.cloth.sim_time, time.perf_counter()
        step_cloth(self, t, ball, ball_velocity)
        row = counts[phase]
        row[0] += 1
        row[1] += self.cloth.sim_time > before
        row[2] += self.cloth.sim_time - before
        row[3] += time.perf_counter() - start

    sapien_workcell.SapienWorkcell._step_cloth = counted
    cfg, spec = compose_trial(["backend=sapien", "verbose=false", *argv])
    check_run_keys(cfg)
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        record = run_job(cfg, Path(out))
        wall = time.perf_counter() - start
    drags = max(1, record["steps"])
    for phase in sorted(counts):
        calls, stepped, sim_s, wall_s = counts[phase]
        print(json.dumps({"phase": PHASES[phase], "hook_calls": calls, "cloth_steps": stepped,
                          "cloth_sim_s": round(sim_s, 2), "cloth_sim_s_a_drag": round(sim_s / drags, 2),
                          "cloth_wall_s": round(wall_s, 2)}))
    commit, dirty = git_state()
    print(json.dumps({"method": spec.method, "operator": spec.operator.name, "trial": spec.trial,
                      "drags": record["steps"], "final_R": round(record["relative_coverage"][-1], 4),
                      "wall_s": round(wall, 1), "commit": commit, "dirty": dirty}))


if __name__ == "__main__":
    main(sys.argv[1:])
