"""`python -m flatten.bench reach [backend=sapien] [HYDRA OVERRIDES ...]`

Where the arm can press and drag: around where the flat cloth is laid, the largest disc in
which a press anywhere, dragged `protocol.drag_distance_m` outward (away from the cloth's
start, the way the methods drag), is accepted by the arm (`press_refusal`: on the table and
within reach with one finger orientation). A towel that slides wanders under outward drags
in changing directions by about d sqrt(n) after n drags of length d: the disc says how many
drags of wandering a trial can take before a press is refused. Prints one JSON line a radius
ring (how many of 24 directions are refused) and one with the disc's radius.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np

RINGS_M = tuple(round(0.02 * k, 2) for k in range(0, 26))  # 0 to 0.5 m
DIRECTIONS = 24


def bench_reach(argv: list[str]) -> Iterator[dict[str, Any]]:
    from flatten.backends import backend_spec, make_workcell, simulated_backends
    from flatten.config import compose_trial
    from flatten.errors import UsageError

    _, spec = compose_trial(list(argv))
    if not backend_spec(spec.backend).simulated:
        raise UsageError(f"the reach bench needs a simulated backend ({' or '.join(simulated_backends())})")
    d = spec.protocol.drag_distance_m
    disc = None
    with make_workcell(spec.backend, spec.backend_config, spec.operator) as cell:
        # where the simulated cell lays the flat towel (its typed config says)
        centre = np.array([*spec.backend_config.cloth_center_xy, cell.table_z])
        for r in RINGS_M:
            refused = []  # directions (deg, 0 = +x away from the robot, 90 = its left)
            for k in range(DIRECTIONS):
                a = 2 * math.pi * k / DIRECTIONS
                u = np.array([math.cos(a), math.sin(a), 0.0])
                if cell.arm.press_refusal(centre + r * u, u, d):
                    refused.append(round(math.degrees(a)))
            yield {"bench": "reach", "backend": spec.backend, "radius_m": r, "refused": len(refused), "of": DIRECTIONS,
                   "refused_deg": refused}
            if refused and disc is None:
                disc = r
    bound = (disc - 0.02) if disc is not None else RINGS_M[-1]
    half = spec.cloth.size_m / 2
    yield {"bench": "reach", "backend": spec.backend, "cloth_centre_xy": list(map(float, centre[:2])),
           "drag_m": d, "reachable_disc_m": round(bound, 2),
           # the cloth's own half-diagonal is the farthest a press on the flat cloth lies
           "wander_allowed_m": round(bound - half * math.sqrt(2), 3),
           "drags_of_wander": round(max(0.0, bound - half * math.sqrt(2)) ** 2 / d ** 2, 1)}
