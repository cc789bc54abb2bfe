"""Prescribed support motion: pinned vertices of a body following its `support_motion(t)`."""
from __future__ import annotations

import numpy as np
import taichi as ti

from ..impactors import PATH_SLOTS   # displacements uploaded per launch, like kinematic impactor paths
from ..errors import BadInput


class SupportMotion:
    """The displacement of each moving support after each substep of the next launch, on the device."""

    def __init__(self, motions: list, fp):
        self.motions = motions
        columns = max(len(motions), 1)
        self.path = ti.ndarray(ti.math.vec3, (PATH_SLOTS, columns))
        self._host = np.zeros((PATH_SLOTS, columns, 3), dtype=fp)
        self.path.from_numpy(self._host)

    def prepare(self, t0: float, dt: float, n: int) -> None:
        if not self.motions:
            return
        for k, motion in enumerate(self.motions):
            for s in range(min(n, PATH_SLOTS)):
                d = np.asarray(motion(t0 + (s + 1) * dt), dtype=np.float64)
                if d.shape != (3,) or not np.isfinite(d).all():
                    raise BadInput(f"support_motion({t0 + (s + 1) * dt:.6g}) must return three finite numbers [m], "
                                     f"got {d!r}")
                self._host[s, k] = d
        self.path.from_numpy(self._host)
