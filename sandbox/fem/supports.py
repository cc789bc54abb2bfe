"""Prescribed support motion: pinned vertices of a body following its `support_motion(t)`."""
from __future__ import annotations

import numpy as np

from . import arrays as A
from ..errors import BadInput


class SupportMotion:
    """The displacement of each moving support after each substep of the next launch, on the device."""

    def __init__(self, motions: list):
        self.motions = motions
        columns = max(len(motions), 1)
        self.path = A.new(A.vec3, (A.PATH_SLOTS, columns), fill=0.0)   # (slots, motions) displacement [m]
        self._host = np.zeros((A.PATH_SLOTS, columns, 3))

    def prepare(self, t0: float, dt: float, n: int) -> None:
        if not self.motions:
            return
        for k, motion in enumerate(self.motions):
            for s in range(min(n, A.PATH_SLOTS)):
                d = np.asarray(motion(t0 + (s + 1) * dt), dtype=np.float64)
                if d.shape != (3,) or not np.isfinite(d).all():
                    raise BadInput(f"support_motion({t0 + (s + 1) * dt:.6g}) must return three finite numbers [m], "
                                     f"got {d!r}")
                self._host[s, k] = d
        A.upload(self.path, self._host)
