"""The cell console: the protocol's steps 1 and 3 on the real cell (lay the cloth flat, wrinkle
it in the `operator=` style), as prompts in the terminal to the person at the cell
(`PersonAtTheCell`, the cell's `operator_steps`). `backend.confirm=auto` answers them
(unattended runs, recordings, tests)."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, TextIO

import numpy as np

from flatten.hal import BackendError, OperatorSteps
from flatten.operators import CrumpleStyle, PalmGesture, plan_wrinkles

from .drivers import Interrupted

if TYPE_CHECKING:
    from .rehearsal import RehearsalCamera


class CellConsole:
    def __init__(self, mode: str = "ask", stdin: TextIO | None = None, stdout: TextIO | None = None) -> None:
        self.mode = mode
        self.stdin = stdin or sys.stdin
        self.stdout = stdout or sys.stderr
        self.prompts: list[str] = []

    def confirm(self, message: str) -> None:
        """Show `message`; wait for Enter (ask) or go on at once (auto). The arm sends no
        motion while a prompt waits. Ctrl-C or the end of input at a prompt ends the trial."""
        self.prompts.append(message)
        print(f"\n[operator] {message}", file=self.stdout, flush=True)
        if self.mode == "auto":
            print("[operator] (backend.confirm=auto: going on)", file=self.stdout, flush=True)
            return
        print("[operator] press Enter when done (Ctrl-C stops the trial) ", end="", file=self.stdout, flush=True)
        try:
            line = self.stdin.readline()
        except KeyboardInterrupt:
            raise Interrupted("Ctrl-C at an operator prompt") from None
        if line == "":
            raise BackendError("the operator prompt needs a terminal (standard input ended); "
                               "run unattended with backend.confirm=auto")


def _where(grasp: tuple[float, float]) -> str:
    s, t = grasp
    return f"{100 * t:.0f}% of the way from the near edge to the far edge and {100 * s:.0f}% from its right edge to its left edge"


def _heading(xy: tuple[float, float]) -> str:
    return (f"{100 * math.hypot(*xy):.0f} cm towards {math.degrees(math.atan2(xy[1], xy[0])) % 360:.0f} deg "
            "(0 = away from the robot, 90 = its left)")


def wrinkle_instructions(style: CrumpleStyle, rng: np.random.Generator) -> str:
    """The operator's style as instructions: the same seeded plan the simulators run."""
    moves = plan_wrinkles(style, rng)
    lines = [f"Step 3 ({style.name}): wrinkle the cloth with {len(moves)} move(s), the cloth seen from the "
             "robot's base (x away from the robot, y to its left):"]
    for i, m in enumerate(moves, 1):
        if isinstance(m, PalmGesture):
            hands = []
            for palm in m.palms:
                what = ("hold it still" if not any(palm.shift_xy) and not palm.turn_rad else
                        f"turn it {math.degrees(palm.turn_rad):+.0f} deg" if palm.turn_rad else
                        f"slide it {_heading(palm.shift_xy)}")
                hands.append(f"a flat palm on the cloth {_where(palm.grasp)}: {what}")
            then = ("; then, both palms still down, lay the ruck's ridge over the way you pushed and press "
                    "the layers flat with the heel of your hand" if m.kind == "tuck" else "")
            lines.append(f"  {i}. {m.kind}, palms on the table: " + "; ".join(hands) + then)
        else:
            lines.append(f"  {i}. grab it {_where(m.grasp)}; lift {100 * m.lift_m:.0f} cm, carry {_heading(m.carry_xy)}, "
                         "drop it")
    if style.until_coverage is not None:
        lines.append(f"  Then, while the towel still looks nearly flat (more than {100 * style.until_coverage:.0f} % of "
                     f"its flat area covered), add moves of this kind, {style.more_moves} at most.")
    return "\n".join(lines)


class PersonAtTheCell(OperatorSteps):
    """Steps 1 and 3 as prompts to the person at the cell, each waiting for them
    (backend.confirm=ask). In a dress rehearsal (`rehearsal`, its camera) the rehearsal's person
    lays the towel too, in the middle of the true camera's view from the taught observe pose."""

    def __init__(self, console: CellConsole, style: CrumpleStyle, check_calibrated: Callable[[], None],
                 rehearsal: RehearsalCamera | None, observe_tool_pose: Callable[[], np.ndarray]) -> None:
        self.console, self.style = console, style
        self.check_calibrated = check_calibrated  # a cell without a hand-eye calibration refuses step 1
        self.rehearsal, self.observe_tool_pose = rehearsal, observe_tool_pose

    def make_flat(self) -> None:
        self.check_calibrated()
        self.console.confirm("Step 1: lay the cloth flat on the table, under the camera, inside the marked area.")
        self._lay_towel(wrinkled=False, seed=0)

    def make_wrinkles(self, rng: np.random.Generator) -> None:
        self.console.confirm(wrinkle_instructions(self.style, rng))
        self._lay_towel(wrinkled=True, seed=1)

    def _lay_towel(self, wrinkled: bool, seed: int) -> None:
        if self.rehearsal is not None:  # the rehearsal's person does it
            self.rehearsal.lay_towel(self.rehearsal.view_centre(self.observe_tool_pose()), wrinkled, seed=seed)
