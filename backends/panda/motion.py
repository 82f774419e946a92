"""The motion profile both arms follow, the simulated (backends/sim/arm.py) and the real one
(backends/real/arm.py), so a path takes the same shape in simulation and at the cell."""

from __future__ import annotations

__all__ = ["min_jerk"]


def min_jerk(tau: float) -> tuple[float, float, float]:
    """s, ds/dtau, d2s/dtau2 of the minimum-jerk profile on tau in [0, 1] (clamped)."""
    tau = min(max(tau, 0.0), 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2
    dds = 60 * tau * (1 - tau) * (1 - 2 * tau)
    return s, ds, dds
