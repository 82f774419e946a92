"""The one test of a simulated cloth's state that every backend runs after its steps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def sink_limit(thickness: float) -> float:
    """How deep below the table top a vertex may lie before the cloth counts as sinking: one
    cloth thickness. A vertex lying on the table sits half a thickness above its top (the
    contact margin), so a vertex a thickness below the top has gone 1.5 thicknesses through the
    table, which no contact that holds the cloth lets it do; shallower dips are the contact's
    own give. An engine that cannot hold this names its own looser limit beside it (Bullet's:
    backends/pybullet/cloth_params.py BULLET_SINK_LIMIT) and reports the depth it reaches
    (`deepest_sink`, `SinkWatch`)."""
    return thickness


@dataclass(frozen=True)
class HealthLimits:
    blowup_distance: float  # m from the cloth's centre, or above (or below) the table
    sink_tolerance: float  # m below the table top, where there is table under the node (sink_limit)
    max_stretch_ratio: float  # edge length / rest length


def _on_table(x: np.ndarray, table_xy) -> np.ndarray:
    if table_xy is None:
        return np.ones(len(x), bool)
    (x0, x1), (y0, y1) = table_xy
    return (x[:, 0] >= x0) & (x[:, 0] <= x1) & (x[:, 1] >= y0) & (x[:, 1] <= y1)


def deepest_sink(x: np.ndarray, table_z: float,
                 table_xy: tuple[tuple[float, float], tuple[float, float]] | None = None) -> float:
    """How far (m) the deepest vertex with table under it lies below the table top; 0 when
    none does (NaN vertices count as none: `cloth_fault` reports them)."""
    finite = np.isfinite(x).all(axis=1)
    depth = table_z - x[finite & _on_table(x, table_xy), 2]
    return float(max(0.0, depth.max())) if depth.size else 0.0


class SinkWatch:
    """The deepest penetration of the table since it was last taken: an engine feeds it every
    step's positions (`see`), the workcell takes it per capture (`take_mm`), and the trial
    records it beside the health check's verdict, which only fails a trial past the limit."""

    def __init__(self, table_z: float,
                 table_xy: tuple[tuple[float, float], tuple[float, float]] | None = None) -> None:
        self.table_z, self.table_xy = table_z, table_xy
        self.deepest_m = 0.0

    def see(self, x: np.ndarray) -> None:
        self.deepest_m = max(self.deepest_m, deepest_sink(x, self.table_z, self.table_xy))

    def take_mm(self) -> float:
        """The deepest penetration (mm) since the last take, and start again from none."""
        deepest, self.deepest_m = self.deepest_m, 0.0
        return deepest * 1000.0


def cloth_fault(
    x: np.ndarray,
    center_xy: np.ndarray | tuple[float, float],
    table_z: float,
    edges: tuple[np.ndarray, np.ndarray],
    rest_length: np.ndarray | float,
    limits: HealthLimits,
    table_xy: tuple[tuple[float, float], tuple[float, float]] | None = None,
) -> str | None:
    """None for a sane cloth, else a one-line reason (NaN, flung away, sunk, torn).

    table_xy: the table top's (x0, x1), (y0, y1) where the table has edges (None: a table
    without edges). Past an edge nothing holds the cloth up, so cloth hanging over it is not
    sunk through the table; only a fall of blowup_distance below the top is a fault there."""
    bad = ~np.isfinite(x).all(axis=1)
    if bad.any():
        return f"cloth blew up: {int(bad.sum())} vertex positions are NaN/inf (first: vertex {int(np.argmax(bad))})"
    horiz = np.hypot(x[:, 0] - center_xy[0], x[:, 1] - center_xy[1])
    i = int(np.argmax(horiz))
    if horiz[i] > limits.blowup_distance:
        return f"cloth blew up: vertex {i} is {horiz[i]:.3g} m from the cloth centre (bound {limits.blowup_distance} m)"
    height = x[:, 2] - table_z
    i = int(np.argmax(height))
    if height[i] > limits.blowup_distance:
        return f"cloth blew up: vertex {i} is {height[i]:.3g} m above the table (bound {limits.blowup_distance} m)"
    over = _on_table(x, table_xy)
    if over.any():
        i = int(np.flatnonzero(over)[np.argmin(height[over])])
        if height[i] < -limits.sink_tolerance:
            return f"cloth sank through the table: vertex {i} is {-height[i] * 1000:.1f} mm below it"
    i = int(np.argmin(height))
    if height[i] < -limits.blowup_distance:
        return f"cloth fell off the table: vertex {i} is {-height[i]:.3g} m below its top (bound {limits.blowup_distance} m)"
    a, b = edges
    ratio = np.linalg.norm(x[a] - x[b], axis=1) / rest_length
    i = int(np.argmax(ratio))
    if ratio[i] > limits.max_stretch_ratio:
        return (f"cloth over-stretched: edge {int(a[i])}-{int(b[i])} is "
                f"{ratio[i]:.2f}x its rest length (bound {limits.max_stretch_ratio}x)")
    return None
