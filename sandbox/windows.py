"""Windows for `sandbox play`: ti.GUI on an X11 display, or offscreen (the tests and `sandbox bench`)."""
from __future__ import annotations

import os

import numpy as np

from .controls import Event

from .errors import BadInput

NO_DISPLAY = "no display: use `sandbox render`, or run under xvfb-run"


class NoDisplay(BadInput):
    """No X11 display to open a window on."""


def pack_rgb(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (H * W,) uint32 0xRRGGBB, rows top first: ti.GUI's fast-mode buffer."""
    a = image.astype(np.uint32)
    return ((a[:, :, 0] << 16) | (a[:, :, 1] << 8) | a[:, :, 2]).ravel()


class GuiWindow:
    """A ti.GUI window in fast mode: the image goes straight into its pixel buffer."""

    def __init__(self, title: str, size: tuple[int, int]):
        if not os.environ.get("DISPLAY"):
            raise NoDisplay(NO_DISPLAY)
        import taichi as ti

        try:
            self.gui = ti.GUI(title, res=size, fast_gui=True)
        except RuntimeError as exc:
            raise NoDisplay(f"{NO_DISPLAY} (DISPLAY={os.environ.get('DISPLAY')}: {exc})") from None
        self.gui.fps_limit = None     # the player paces itself
        self._ti = ti

    @property
    def running(self) -> bool:
        return self.gui.running

    def events(self) -> list[Event]:
        GUI = self._ti.GUI
        out = []
        for e in self.gui.get_events():
            pos = (float(e.pos[0]), 1.0 - float(e.pos[1]))    # ti.GUI has y up; Event has y down
            if e.key == GUI.WHEEL:
                out.append(Event("wheel", pos=pos, delta=float(e.delta[1])))
            elif e.type == GUI.PRESS:
                out.append(Event("press", e.key, pos))
            elif e.type == GUI.RELEASE:
                out.append(Event("release", e.key, pos))
            elif e.type == GUI.MOTION:
                out.append(Event("motion", e.key, pos))
        return out

    def show(self, image: np.ndarray) -> None:
        self.gui.img[:] = pack_rgb(image)
        self.gui.show()

    def close(self) -> None:
        self.gui.close()


class OffscreenWindow:
    """A window without a screen, for `sandbox bench` and the tests. `script` maps a frame number (the
    count of earlier polls) to the events delivered at that frame's start. Images are packed as for
    ti.GUI, so a frame costs what it costs in a window, less the display."""

    def __init__(self, size: tuple[int, int], script: dict | None = None):
        self.buffer = np.zeros(size[0] * size[1], dtype=np.uint32)
        self.script = dict(script or {})
        self.polls = 0
        self.frames = 0       # images shown, splash and rebuild notices included
        self.running = True
        self.last = None

    def events(self) -> list[Event]:
        events = list(self.script.get(self.polls, []))
        self.polls += 1
        return events

    def show(self, image: np.ndarray) -> None:
        self.buffer[:] = pack_rgb(image)
        self.last = image
        self.frames += 1

    def close(self) -> None:
        self.running = False
