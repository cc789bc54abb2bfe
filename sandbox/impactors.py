"""Rigid impactors of a Simulation: their table on the device, kinematic paths, state and meshes."""
from __future__ import annotations

import math

import numpy as np

from .fem import contact as C
from .shapes import Box, Sphere
from .errors import BadInput, is_integer



def _quat_from_z(axis) -> np.ndarray:
    """Quaternion (w, x, y, z) turning the local z axis onto `axis`."""
    a = np.asarray(axis, dtype=float)
    a /= np.linalg.norm(a)
    z = np.array([0.0, 0.0, 1.0])
    d = float(z @ a)
    if d > 1 - 1e-12:
        return np.array([1.0, 0, 0, 0])
    if d < -1 + 1e-12:
        return np.array([0.0, 1.0, 0, 0])
    axis = np.cross(z, a)
    q = np.array([1.0 + d, *axis])
    return q / np.linalg.norm(q)


def shape_properties(shape, density: float):
    """(shape code, size row, mass [kg], principal inertia (3,) [kg m^2], base quaternion)."""
    if isinstance(shape, Sphere):
        m = density * 4.0 / 3.0 * math.pi * shape.radius**3
        i = 0.4 * m * shape.radius**2
        return C.SPHERE, (shape.radius, 0, 0), m, np.full(3, i), np.array([1.0, 0, 0, 0])
    if isinstance(shape, Box):
        h = np.array(shape.size) / 2
        m = density * 8 * h.prod()
        inertia = m / 3.0 * np.array([h[1]**2 + h[2]**2, h[0]**2 + h[2]**2, h[0]**2 + h[1]**2])
        return C.BOX, tuple(h), m, inertia, np.array([1.0, 0, 0, 0])
    r, hh = shape.radius, shape.height / 2
    m = density * math.pi * r * r * 2 * hh
    ix = m / 12.0 * (3 * r * r + (2 * hh) ** 2)
    return C.CYLINDER, (r, hh, 0), m, np.array([ix, ix, 0.5 * m * r * r]), _quat_from_z(shape.axis)


class ImpactorSet:
    """All impactors of a scene in one table (see fem/contact.py for the columns).

    `spare` rows are reserved for impactors added while running (`spawn`, e.g. shots in `sandbox play`);
    the kernels read the first `count` rows, so adding one needs no recompilation.
    """

    def __init__(self, impactors, spare: int = 0):
        from .fem import arrays as A

        if not is_integer(spare) or not 0 <= spare <= 1024:
            raise BadInput(f"spare must be an integer in [0, 1024], got {spare!r}")
        self.specs = []
        self.count = 0
        self.capacity = max(len(impactors) + spare, 1)
        self.fixed = len(impactors)          # rows of the scene's own impactors; spawned ones follow
        self._next_recycled = self.fixed
        self.mass = np.zeros(self.capacity)
        self.inertia = np.zeros((self.capacity, 3))
        table = np.zeros((self.capacity, C.COLUMNS))
        for spec in impactors:
            table[self.count] = self._row(spec, self.count)
            self.specs.append(spec)
            self.count += 1
        self.table = A.new(None, (self.capacity, C.COLUMNS))
        A.upload(self.table, table)
        self.impulse = A.new(None, (self.capacity, C.ACC_COLUMNS), fill=0.0)
        self.path = A.new(A.vec3, (A.PATH_SLOTS, self.capacity), fill=0.0)
        self.kinematic = [k for k, s in enumerate(self.specs) if s.kinematic]
        self._path_host = np.zeros((A.PATH_SLOTS, self.capacity, 3))

    def _row(self, spec, k: int) -> np.ndarray:
        """The table row of `spec` at its start; records its mass and inertia as row k."""
        code, size, mass, inertia, q = shape_properties(spec.shape, spec.material.density)
        self.mass[k], self.inertia[k] = mass, inertia
        row = np.zeros(C.COLUMNS)
        row[C.POS:C.POS + 3] = spec.start
        row[C.QUAT:C.QUAT + 4] = q
        v0 = np.array(spec.velocity)
        if spec.kinematic:
            dt = 1e-4
            v0 = (np.array(spec.path(dt)) - np.array(spec.path(0.0))) / dt
        row[C.VEL:C.VEL + 3] = v0
        row[C.OMEGA:C.OMEGA + 3] = spec.angular_velocity
        row[C.INV_MASS] = 0.0 if spec.kinematic else 1.0 / mass
        row[C.INV_INERTIA:C.INV_INERTIA + 3] = 0.0 if spec.kinematic else 1.0 / np.maximum(inertia, 1e-300)
        row[C.SHAPE] = code
        row[C.SIZE:C.SIZE + 3] = size
        row[C.RESTITUTION] = spec.material.restitution
        row[C.FRICTION] = spec.material.friction
        row[C.KINEMATIC] = float(spec.kinematic)
        if spec.pivot is not None:
            row[C.HAS_PIVOT] = 1.0
            row[C.PIVOT:C.PIVOT + 3] = spec.pivot
            row[C.ROD] = float(np.linalg.norm(np.array(spec.start) - np.array(spec.pivot)))
        return row

    def spawn(self, spec) -> int:
        """Add a dynamic impactor at its start state; returns its row. When the spare rows are used up,
        the oldest spawned impactor is replaced (its momentum leaves the scene with it)."""
        from .scene import Impactor

        if not isinstance(spec, Impactor):
            raise BadInput(f"spawn takes a sandbox Impactor, got {spec!r}")
        if spec.kinematic:
            raise BadInput("only dynamic impactors can be spawned (kinematic paths are uploaded per chunk)")
        if self.capacity == self.fixed:
            raise BadInput("this impactor set has no spare rows: build the Simulation with spare_impactors > 0")
        if self.count < self.capacity:
            k = self.count
            self.count += 1
            self.specs.append(spec)
        else:
            k = self._next_recycled
            self._next_recycled = self.fixed + (k + 1 - self.fixed) % (self.capacity - self.fixed)
            self.specs[k] = spec
        from .fem import arrays as A

        table = A.read(self.table)
        table[k] = self._row(spec, k)
        A.upload(self.table, table)
        return k

    def prepare_path(self, t0: float, dt: float, n: int) -> None:
        """Positions of the kinematic impactors after each of the next n substeps."""
        if not self.kinematic:
            return
        from .fem import arrays as A

        for k in self.kinematic:
            path = self.specs[k].path
            for s in range(min(n, A.PATH_SLOTS)):
                t = t0 + (s + 1) * dt
                try:
                    p = np.asarray(path(t), dtype=np.float64)
                except (TypeError, ValueError) as exc:
                    raise BadInput(f"path of kinematic impactor {self.specs[k].name!r} at t={t:.6g} s: {exc}") from None
                if p.shape != (3,) or not np.isfinite(p).all():
                    raise BadInput(f"path of kinematic impactor {self.specs[k].name!r} must return three finite "
                                   f"numbers [m]; at t={t:.6g} s it returned {path(t)!r}")
                self._path_host[s, k] = p
        A.upload(self.path, self._path_host)

    def state(self) -> dict[str, np.ndarray]:
        t = self.table.to_numpy().astype(np.float64)[: self.count]
        return {"pos": t[:, C.POS:C.POS + 3], "quat": t[:, C.QUAT:C.QUAT + 4], "vel": t[:, C.VEL:C.VEL + 3],
                "omega": t[:, C.OMEGA:C.OMEGA + 3], "size": t[:, C.SIZE:C.SIZE + 3]}

    def max_speed(self, box=None, within: float = 0.0, slack: float = 0.0) -> float:
        """Fastest speed of any point of any impactor [m/s] (|v| + |omega| x its bounding radius). With
        `box` = (lo, hi) [m]: of those that can reach the box within `within` seconds, the box's points
        moving up to `slack` m/s (an impactor farther away cannot touch a body in that time; 0 if none can)."""
        if self.count == 0:
            return 0.0
        t = self.table.to_numpy().astype(np.float64)[: self.count]
        reach = np.linalg.norm(t[:, C.SIZE:C.SIZE + 3], axis=1)
        speed = np.linalg.norm(t[:, C.VEL:C.VEL + 3], axis=1) + np.linalg.norm(t[:, C.OMEGA:C.OMEGA + 3], axis=1) * reach
        if box is not None:
            lo, hi = box
            pos = t[:, C.POS:C.POS + 3]
            gap = np.linalg.norm(np.maximum(np.maximum(lo - pos, pos - hi), 0.0), axis=1) - reach
            speed = speed[gap <= (speed + slack) * within]
        return float(speed.max(initial=0.0))

    def energy_momentum(self, gravity) -> tuple[float, float, np.ndarray, np.ndarray]:
        """Kinetic and gravitational energy [J], linear and angular momentum of the impactors."""
        if self.count == 0:
            return 0.0, 0.0, np.zeros(3), np.zeros(3)
        s = self.state()
        kinetic, potential, p, L = 0.0, 0.0, np.zeros(3), np.zeros(3)
        for k in range(self.count):
            if self.specs[k].kinematic:
                continue
            R = quaternion_matrix(s["quat"][k])
            I = R @ np.diag(self.inertia[k]) @ R.T
            w, v, c = s["omega"][k], s["vel"][k], s["pos"][k]
            kinetic += 0.5 * self.mass[k] * v @ v + 0.5 * w @ I @ w
            potential += -self.mass[k] * c @ np.asarray(gravity)
            p += self.mass[k] * v
            L += np.cross(c, self.mass[k] * v) + I @ w
        return kinetic, potential, p, L

    def contact_energy(self) -> tuple[float, float]:
        """Energy the contact impulses gave all impactors so far, and the part kinematic ones received
        (their path drives them: minus that is the work they did on the scene) [J]."""
        from .fem import arrays as A

        if self.count == 0:
            return 0.0, 0.0
        acc = A.read(self.impulse)[: self.count]
        return float(acc[:, C.GAINED].sum()), float(acc[:, C.DRIVEN].sum())

    def sphere_radius(self) -> np.ndarray:
        return np.array([s.shape.radius if isinstance(s.shape, Sphere) else 0.0 for s in self.specs])


def quaternion_matrix(q) -> np.ndarray:
    """Rotation matrix (3, 3) of the unit quaternion q = (w, x, y, z); (n, 3, 3) of quaternions (n, 4)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    rows = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)
