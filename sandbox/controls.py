"""Input handling of `sandbox play` as plain state: an orbit camera, the key and mouse bindings, aiming.

Nothing here opens a window: events come in as `Event`s (from ti.GUI in interactive.py, or from a test),
and `Controls.handle` turns them into state changes and actions for the player.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .render.camera import View
from .render.draw import COLOR_MODES
from .scene import LADDER
from .errors import BadInput

BALL_SPEEDS = (1.0, 200.0)      # [m/s] range of the shot speed
BALL_RADII = (0.005, 2.0)       # [m] range of the shot radius
STEP = 1.25                     # factor per key press for speed and radius
ZOOM = 0.85                     # distance factor per wheel notch or +
PITCH_LIMIT = math.radians(85.0)

HELP = (
    "left click   shoot a steel ball at the point",
    "right drag   orbit      middle drag  pan",
    "wheel, + -   zoom       0  reset the camera",
    "Up / Down    ball speed   Left / Right  ball size",
    "space  pause    r  reset the scene",
    "[ ]    resolution down / up (64 ... 16384)",
    "c  colour mode   s  screenshot   v  record MP4",
    "h  this help     Esc  quit",
)


@dataclass(frozen=True)
class Event:
    """One input event. `pos` is the cursor in [0, 1]^2, x to the right and y down (image rows);
    `delta` is wheel notches, positive away from the user (zoom in)."""

    kind: str                      # press | release | motion | wheel
    key: str = ""                  # LMB, RMB, MMB, Escape, " ", "r", "Up", ...
    pos: tuple[float, float] = (0.5, 0.5)
    delta: float = 0.0


@dataclass
class OrbitCamera:
    """A camera circling `target` at `distance`, `yaw` about z and `pitch` above the horizon [rad]."""

    target: np.ndarray
    distance: float
    yaw: float
    pitch: float
    fov: float = 40.0             # vertical [deg]
    home: tuple = field(default=None, repr=False)

    @classmethod
    def looking(cls, eye, target, fov: float = 40.0) -> "OrbitCamera":
        target = np.asarray(target, dtype=np.float64)
        offset = np.asarray(eye, dtype=np.float64) - target
        distance = float(np.linalg.norm(offset))
        if distance <= 0:
            raise BadInput("the camera's eye and target must differ")
        yaw = math.atan2(offset[1], offset[0])
        pitch = max(-PITCH_LIMIT, min(PITCH_LIMIT, math.asin(offset[2] / distance)))
        cam = cls(target.copy(), distance, yaw, pitch, float(fov))
        cam.home = (target.copy(), distance, yaw, pitch)
        return cam

    @property
    def eye(self) -> np.ndarray:
        c = math.cos(self.pitch)
        return self.target + self.distance * np.array([c * math.cos(self.yaw), c * math.sin(self.yaw),
                                                       math.sin(self.pitch)])

    def view(self, aspect: float) -> View:
        return View.look_at(self.eye, self.target, (0.0, 0.0, 1.0), self.fov, aspect=aspect)

    def orbit(self, dx: float, dy: float) -> None:
        """Drag by (dx, dy) of the window: a full width turns half round, a full height tilts 90 degrees."""
        self.yaw -= math.pi * dx
        self.pitch = max(-PITCH_LIMIT, min(PITCH_LIMIT, self.pitch + 0.5 * math.pi * dy))

    def pan(self, dx: float, dy: float, aspect: float) -> None:
        """Move the target with the cursor: the point under it stays under it at the target's depth."""
        v = self.view(aspect)
        half_h = self.distance * v.tan_half_fov
        self.target = self.target - 2 * half_h * aspect * dx * v.right + 2 * half_h * dy * v.up

    def zoom(self, notches: float) -> None:
        lo, hi = 0.05 * self.home[1], 20.0 * self.home[1]
        self.distance = max(lo, min(hi, self.distance * ZOOM ** notches))

    def reset(self) -> None:
        target, self.distance, self.yaw, self.pitch = self.home
        self.target = target.copy()

    def ray(self, pos, aspect: float) -> tuple[np.ndarray, np.ndarray]:
        """Origin and unit direction of the ray through the window point `pos` (x right, y down in [0, 1])."""
        v = self.view(aspect)
        sx, sy = 2.0 * pos[0] - 1.0, 1.0 - 2.0 * pos[1]
        d = v.forward + sx * v.tan_half_fov * aspect * v.right + sy * v.tan_half_fov * v.up
        return v.eye.copy(), d / np.linalg.norm(d)


def ray_hit(origin, direction, corners: np.ndarray, ground_height: float | None) -> float | None:
    """Distance along the unit ray to the nearest triangle of `corners` (F, 3, 3) or the ground plane
    (Moller & Trumbore 1997), or None when it hits nothing."""
    o, d = np.asarray(origin, dtype=np.float64), np.asarray(direction, dtype=np.float64)
    best = math.inf
    if len(corners):
        a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
        e1, e2 = b - a, c - a
        p = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = np.abs(det) > 1e-18
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = o - a
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        v = (q @ d) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
        if hit.any():
            best = float(t[hit].min())
    if ground_height is not None and d[2] < 0:
        t = (ground_height - o[2]) / d[2]
        if t > 0:
            best = min(best, float(t))
    return None if best == math.inf else best


def launch_velocity(origin, target, speed: float, gravity) -> np.ndarray:
    """Velocity that carries a ball from `origin` through `target` under `gravity`, arriving after the
    time a straight flight at `speed` would take: x(T) = x0 + v0 T + g T^2 / 2 with T = |target - x0| / speed."""
    o, p, g = (np.asarray(v, dtype=np.float64) for v in (origin, target, gravity))
    T = float(np.linalg.norm(p - o)) / speed
    if T == 0.0:
        return np.zeros(3)
    return (p - o) / T - 0.5 * g * T


class Controls:
    """The play window's state and bindings. `handle(event)` returns the actions the player must carry
    out, each a tuple: ("shoot", pos), ("reset",), ("elements", n), ("screenshot",), ("record",), ("quit",)."""

    def __init__(self, camera: OrbitCamera, aspect: float, elements: int, *, ball_radius: float = 0.1,
                 ball_speed: float = 20.0, color: str = "material"):
        self.camera = camera
        self.aspect = aspect
        self.elements = elements
        self.ball_radius = float(np.clip(ball_radius, *BALL_RADII))
        self.ball_speed = float(np.clip(ball_speed, *BALL_SPEEDS))
        self.color = color
        self.paused = False
        self.show_help = False
        self.message = ""              # one line for the HUD, e.g. "already at 16384 elements"
        self._drag = None              # (button, last position)

    def handle(self, event: Event) -> list[tuple]:
        kind, key = event.kind, event.key
        if kind == "press" and key == "LMB":
            return [("shoot", event.pos)]
        if kind == "press" and key in ("RMB", "MMB"):
            self._drag = (key, event.pos)
            return []
        if kind == "release" and self._drag is not None and key == self._drag[0]:
            self._drag = None
            return []
        if kind == "motion":
            if self._drag is not None:
                button, (x0, y0) = self._drag
                dx, dy = event.pos[0] - x0, event.pos[1] - y0
                if button == "RMB":
                    self.camera.orbit(dx, dy)
                else:
                    self.camera.pan(dx, dy, self.aspect)
                self._drag = (button, event.pos)
            return []
        if kind == "wheel":
            self.camera.zoom(np.sign(event.delta))
            return []
        if kind != "press":
            return []
        return self._key(key)

    def _key(self, key: str) -> list[tuple]:
        if key in ("Escape", "WMClose"):
            return [("quit",)]
        if key in ("=", "+", "KP_Add"):
            self.camera.zoom(1)
        elif key in ("-", "KP_Subtract"):
            self.camera.zoom(-1)
        elif key == "0":
            self.camera.reset()
        elif key == " ":
            self.paused = not self.paused
        elif key == "r":
            return [("reset",)]
        elif key in ("[", "]"):
            return self._ladder(-1 if key == "[" else 1)
        elif key == "c":
            self.color = COLOR_MODES[(COLOR_MODES.index(self.color) + 1) % len(COLOR_MODES)]
            self.message = f"colour: {self.color}"
        elif key == "s":
            return [("screenshot",)]
        elif key == "v":
            return [("record",)]
        elif key == "h":
            self.show_help = not self.show_help
        elif key in ("Up", "Down"):
            self.ball_speed = float(np.clip(self.ball_speed * (STEP if key == "Up" else 1 / STEP), *BALL_SPEEDS))
            self.message = f"ball speed {self.ball_speed:.3g} m/s"
        elif key in ("Left", "Right"):
            self.ball_radius = float(np.clip(self.ball_radius * (STEP if key == "Right" else 1 / STEP), *BALL_RADII))
            self.message = f"ball radius {self.ball_radius:.3g} m"
        return []

    def _ladder(self, step: int) -> list[tuple]:
        """The next rung of the resolution ladder below or above the current element count."""
        if step > 0:
            above = [n for n in LADDER if n > self.elements * 1.15]
            if not above:
                self.message = f"already at the finest resolution ({self.elements} elements)"
                return []
            self.elements = above[0]
        else:
            below = [n for n in LADDER if n < self.elements / 1.15]
            if not below:
                self.message = f"already at the coarsest resolution ({self.elements} elements)"
                return []
            self.elements = below[-1]
        return [("elements", self.elements)]
