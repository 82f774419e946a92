"""What a simulated press-and-drag did: `hal.DragResult` and what the simulation can tell
besides (the requested and the achieved displacement, filtered and mean forces, the per-step
log), summed up from the log the arm keeps while it presses and drags."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flatten import hal

# The phases of a press-and-drag, as its log numbers them: the touch-down and the press are
# one phase, the force on the table from the first touch to the lift-off is phases 1 to 3.
APPROACH, DESCEND_AND_PRESS, DRAG, LIFT, RETURN = range(5)
# the window of the filtered force: a load cell's view of the contact
LOAD_CELL_WINDOW_S = 0.02


@dataclass(frozen=True)
class SimulatedDragResult(hal.DragResult):
    """`hal.DragResult` (start/end: the ball's lowest point when it touched down and when
    the drag ended, base frame; max_normal_force: largest per-step contact force, N) plus
    what the simulation can tell."""

    requested: np.ndarray = field(default_factory=lambda: np.zeros(3))  # direction * distance
    displacement: np.ndarray = field(default_factory=lambda: np.zeros(3))  # end - start
    max_normal_force_filtered: float = 0.0  # 20 ms moving average (a load cell's view)
    mean_normal_force: float = 0.0  # mean over the drag
    duration: float = 0.0  # simulated seconds, approach to return
    log: dict = field(default_factory=dict)  # per physics step: t, ball (centre, world),
    # force_z (N), phase (0 approach, 1 descend + press, 2 drag, 3 lift, 4 return)

    @property
    def contact(self) -> bool:
        return self.completed

    @property
    def error(self) -> float:
        """Horizontal distance between the achieved and the requested displacement (m)."""
        return float(np.linalg.norm((self.displacement - self.requested)[:2]))

    @classmethod
    def from_trace(cls, trace: dict[str, list], dt: float, ball_radius: float, ball0: np.ndarray, ball1: np.ndarray,
                   contact: bool, message: str, requested: np.ndarray, duration: float) -> SimulatedDragResult:
        """The result of the drag whose per-step `trace` (t, ball, force_z, phase) the arm kept:
        the ball's centre at `ball0` when the drag began and `ball1` when it ended."""
        log = {k: np.asarray(v) for k, v in trace.items()}
        phase, force = log["phase"], log["force_z"]
        in_contact = force[(phase >= DESCEND_AND_PRESS) & (phase <= LIFT)]
        kernel = max(1, round(LOAD_CELL_WINDOW_S / dt))
        filtered = np.convolve(in_contact, np.ones(kernel) / kernel, mode="valid") \
            if len(in_contact) >= kernel else in_contact
        drag_forces = force[phase == DRAG]
        ball_to_contact = np.array([0.0, 0.0, ball_radius])
        return cls(
            start=ball0 - ball_to_contact,
            end=ball1 - ball_to_contact,
            max_normal_force=float(in_contact.max(initial=0.0)),
            completed=bool(contact),
            message=message,
            requested=requested,
            displacement=ball1 - ball0,
            max_normal_force_filtered=float(filtered.max(initial=0.0)),
            mean_normal_force=float(drag_forces.mean()) if len(drag_forces) else 0.0,
            duration=duration,
            log=log,
        )
