"""The cloth health check every simulated backend runs after its steps (backends/sim/cloth_health.py)."""

from __future__ import annotations

import numpy as np

from backends.sim.cloth_health import HealthLimits, cloth_fault

LIMITS = HealthLimits(blowup_distance=1.0, sink_tolerance=0.01, max_stretch_ratio=3.0)
TABLE = ((0.15, 0.95), (-0.5, 0.5))


def sheet(n: int = 11, size: float = 0.35, centre=(0.5, 0.0)) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray], float]:
    """A flat n x n grid on the table top (z = 0), its grid edges and their rest length."""
    h = size / (n - 1)
    u, v = np.meshgrid(np.arange(n) * h - size / 2, np.arange(n) * h - size / 2)
    x = np.stack([u.ravel() + centre[0], v.ravel() + centre[1], np.zeros(n * n)], 1)
    ids = np.arange(n * n).reshape(n, n)
    a = np.concatenate([ids[:, :-1].ravel(), ids[:-1].ravel()])
    b = np.concatenate([ids[:, 1:].ravel(), ids[1:].ravel()])
    return x, (a, b), h


def test_a_node_below_the_table_top_is_sunk_only_where_there_is_table_under_it():
    x, edges, h = sheet(centre=(0.25, 0.0))  # spans x 0.075 .. 0.425: its first 7.5 cm past the edge at 0.15
    assert cloth_fault(x, (0.25, 0.0), 0.0, edges, h, LIMITS, TABLE) is None
    beyond = x[:, 0] < TABLE[0][0]
    hanging = x.copy()  # what lies past the edge turned 45 degrees down about it (lengths kept)
    past = TABLE[0][0] - x[beyond, 0]
    hanging[beyond, 0], hanging[beyond, 2] = TABLE[0][0] - past * np.cos(np.pi / 4), -past * np.sin(np.pi / 4)
    assert cloth_fault(hanging, (0.25, 0.0), 0.0, edges, h, LIMITS, TABLE) is None
    # a table without edges (the Warp cloth's plane) holds it up everywhere: the same cloth is sunk
    assert cloth_fault(hanging, (0.25, 0.0), 0.0, edges, h, LIMITS).startswith("cloth sank through the table")
    sunk = x.copy()
    sunk[60, 2] = -0.02  # mid-table, 2 cm under its top
    assert cloth_fault(sunk, (0.25, 0.0), 0.0, edges, h, LIMITS, TABLE) == \
        "cloth sank through the table: vertex 60 is 20.0 mm below it"
    fallen = hanging.copy()
    fallen[0, 2] = -1.5
    assert cloth_fault(fallen, (0.25, 0.0), 0.0, edges, 100.0, LIMITS, TABLE).startswith(  # (rest length: no tear)
        "cloth fell off the table: vertex 0 is 1.5 m below its top")
