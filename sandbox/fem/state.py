"""State: what changes every substep (positions, velocities, rotation warm starts) and the one clock.

Device arrays (C = vertex capacity, E = tets):
    x         (C,) vec3 [m]    vertex positions
    v         (C,) vec3 [m/s]  vertex velocities
    rotation  (E,) vec4        per-tet rotation quaternion (w, x, y, z) of F = R S, the next step's warm start

The clock counts substeps: `time = origin_time + (step - origin_step) dt`, so a state at a given
number of substeps does not depend on how the substeps were grouped into launches or frames.
"""
from __future__ import annotations

import numpy as np

from . import arrays as A


class State:
    def __init__(self, model, dt: float):
        cap = model.vertex_capacity
        self.x = A.from_numpy(A.vec3, model.rest_pos, cap)
        self.v = A.from_numpy(A.vec3, model.vertex_vel0, cap)
        self.rotation = A.from_numpy(A.vec4, np.tile([1.0, 0.0, 0.0, 0.0], (model.tet_count, 1)))
        self.step = 0                  # substeps taken since the start
        self.version = 0               # bumped by every write from outside the step
        self._dt = float(dt)
        self._origin = (0, 0.0)        # (step, time) where dt last changed

    @property
    def dt(self) -> float:
        """The substep [s]."""
        return self._dt

    @dt.setter
    def dt(self, value: float) -> None:
        self._origin = (self.step, self.time)
        self._dt = float(value)

    @property
    def time(self) -> float:
        """Simulated time [s] of the state."""
        step0, t0 = self._origin
        return t0 + (self.step - step0) * self._dt

    def time_at(self, step: int) -> float:
        step0, t0 = self._origin
        return t0 + (step - step0) * self._dt

    def steps_until(self, t: float) -> int:
        """Substeps from now to the substep nearest to time t (0 if that is not ahead)."""
        step0, t0 = self._origin
        return max(0, int(np.floor((t - t0) / self._dt + 0.5)) + step0 - self.step)

    def rewind_clock(self, step: int) -> None:
        """Set the substep count back (pseudo-time steps, as in dynamic relaxation, do not count)."""
        self.step = int(step)
        self.version += 1

    def positions(self, n: int) -> np.ndarray:
        return A.read_rows(self.x, n)

    def velocities(self, n: int) -> np.ndarray:
        return A.read_rows(self.v, n)

    def set_positions(self, x: np.ndarray) -> None:
        """Overwrite the positions [m] with x (V, 3); the rest of the capacity is zeroed."""
        A.upload(self.x, x)
        self.version += 1

    def set_velocities(self, v: np.ndarray) -> None:
        """Overwrite the velocities [m/s] with v (V, 3); the rest of the capacity is zeroed."""
        A.upload(self.v, v)
        self.version += 1

    def set_rows(self, start: int, x: np.ndarray, v: np.ndarray) -> None:
        """Positions [m] and velocities [m/s] of vertices start.. (new ones), the others left as they are."""
        A.upload_rows(self.x, x, start)
        A.upload_rows(self.v, v, start)
        self.version += 1
