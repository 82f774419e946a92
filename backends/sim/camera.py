"""The eye-in-hand camera of a simulated scene, as `flatten.hal.Camera`: each capture first
pushes the cloth into the renderer's proxy (`before_capture`), then renders, both inside the
camera's `timer` stage RENDER."""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Callable

from flatten.hal import Camera, Frame
from flatten.timing import RENDER, NoTimer, StageTimer


class SimulatedCamera(Camera):
    timer: StageTimer = NoTimer()  # the workcell's set_timer hands a bench's

    def __init__(self, before_capture: Callable[[], None] | None = None) -> None:
        self.before_capture = before_capture
        self.captures = 0  # (a renderer's own pictures, e.g. SAPIEN's segmentation, exist after the first)

    def capture(self) -> Frame:
        with self.timer.stage(RENDER):
            if self.before_capture is not None:
                self.before_capture()
            frame = self.render()
            self.captures += 1
            return frame

    @abstractmethod
    def render(self) -> Frame:
        """The scene's image as the camera sees it now."""
