"""The real workcell: RealArm + RealSenseCamera + the person at the cell.

`calibration=file:PATH/hand_eye.yaml` is how this cell learns where its camera sits;
with calibration=ground_truth the trial is refused unless backend.robot.tool_T_cam gives
a nominal mounting. `health()` reports a lost connection, a refused command and Ctrl-C,
so the procedure ends the trial with what it recorded; `trouble_kind` names which. The
operator's steps are prompts to the person at the cell (`operator_steps`, console.py); a
real cell has no simulator's truth (`truth` is None), but for the camera's true mounting in
a dress rehearsal, which draws its frames (a calibration there is checked against it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from backends.panda import robot_model
from flatten.errors import UsageError
from flatten.hal import BackendError, Frame, SimulatorTruth, Workcell
from flatten.operators import CrumpleStyle

from .config import RealConfig
from .console import CellConsole, PersonAtTheCell

NO_CALIBRATION = ("the real cell has no hand-eye calibration: pass calibration=file:DIR/hand_eye.yaml "
                  "(python -m flatten.calibrate backend=real) or set backend.robot.tool_T_cam to a nominal mounting")


if TYPE_CHECKING:
    from .arm import RealArm
    from .camera import RealSenseCamera
    from .rehearsal import RehearsalCamera


class RealWorkcell(Workcell):
    # set in __init__ (the drivers are imported there, not with this module)
    arm: RealArm
    camera: RealSenseCamera | RehearsalCamera

    def __init__(self, config: RealConfig, operator: CrumpleStyle, console: CellConsole | None = None) -> None:
        from .arm import RealArm
        from .camera import RealSenseCamera
        from .drivers import make_driver
        from .safety import Envelope

        self.config = config
        self.operator = operator
        self.console = console or CellConsole(config.confirm)
        self.rehearsal: RehearsalCamera | None = None
        camera: RealSenseCamera | RehearsalCamera
        if config.camera.rehearsal:  # its frames are drawn from the arm's pose: the arm first
            from .rehearsal import RehearsalCamera

            driver = make_driver(config.robot.driver, config.robot.host, config.robot.realtime)
            try:
                arm = RealArm(driver, config, Envelope(config.safety, config.table_z))
                camera = self.rehearsal = RehearsalCamera(config.camera, arm.tool_pose, config.table_z,
                                                          config.camera.rehearsal_latency_s)
            except BaseException:
                driver.close()
                raise
        else:
            camera = RealSenseCamera(config.camera)
            try:
                driver = make_driver(config.robot.driver, config.robot.host, config.robot.realtime)
                arm = RealArm(driver, config, Envelope(config.safety, config.table_z))
            except BaseException:
                camera.close()
                raise
        nominal = config.robot.tool_T_cam
        tool_T_cam = np.asarray(nominal, dtype=float) if nominal is not None else np.full((4, 4), np.nan)
        super().__init__(camera=camera, arm=arm, tool_T_cam=tool_T_cam, table_z=config.table_z, name="real")
        # protocol.view=follow moves the observe pose through the calibration this cell holds
        arm.camera_mount = lambda: self.tool_T_cam
        if config.camera.playback is not None:
            arm.follow_refusal = ("a played-back recording (backend.camera.playback) does not move with the arm: "
                                  "the observe pose stays the taught one")
        self._person = PersonAtTheCell(self.console, operator, self.check_calibrated, self.rehearsal,
                                       arm.observe_tool_pose)

    @property
    def operator_steps(self) -> PersonAtTheCell:
        return self._person

    @property
    def truth(self) -> SimulatorTruth | None:
        return None if self.rehearsal is None else self.rehearsal.truth

    @property
    def trouble_kind(self) -> str:  # type: ignore[override]  # a ClassVar of Workcell; here it follows the trouble
        """The stop_reason prefix of the current trouble: hardware, safety or interrupted."""
        trouble = self.arm.trouble
        return trouble.kind if trouble is not None else "hardware"

    def check_calibrated(self) -> None:
        """A config mistake, not a trouble of the trial: a UsageError (no results.json)."""
        if not np.all(np.isfinite(self.tool_T_cam)):
            raise UsageError(NO_CALIBRATION)

    def observe(self) -> Frame:
        self.check_calibrated()
        if self.arm.trouble is not None:
            raise BackendError(f"{self.arm.trouble.kind}: {self.arm.trouble.message}")
        return super().observe()

    def show_chessboard(self, board: Any) -> None:
        if not np.all(np.isfinite(self.tool_T_cam)):
            # the views are aimed with the finger's CAD mounting (data/finger): only to aim,
            # the measured one comes out of the solve
            self.tool_T_cam = robot_model.tool_T_cam()
        self.console.confirm(f"Calibration: lay the printed chessboard ({board.inner_cols} x {board.inner_rows} inner "
                             f"corners, {1000 * board.square_m:.0f} mm squares) flat under the camera.")
        if self.rehearsal is not None:  # a person lays it roughly under the camera, roughly square
            centre = self.rehearsal.view_centre(self.arm.observe_tool_pose())
            self.rehearsal.lay_chessboard(board, centre + np.array([0.012, -0.008, 0.0]), np.radians(7.0))

    def health(self) -> str | None:
        trouble = self.arm.trouble
        return None if trouble is None else trouble.message

    def close(self) -> None:
        try:
            self.arm.close()
        finally:
            self.camera.close()
