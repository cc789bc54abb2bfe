"""Cohesive crack faces (host side): which interior faces may open, which have, and what they spent.

Every interior face of a body with FractureModel.COHESIVE is a candidate with a strength sigma_c (the
material's tensile strength with a seeded Weibull spread per face), a critical opening
delta_c = 2 G_f / sigma_c and a stiffness k = E / h (h the mean height of its two tets over it).
A fracture pass activates the faces whose effective traction from the mean stress of their two tets,
sqrt(<t_n>^2 + |t_s|^2 / beta^2) with t = sigma n, reaches sigma_c; under compression the shear
counts only past its friction, (|t_s| - mu |t_n|)+ (Camacho & Ortiz 1996, eq. 43; mu the material's
friction), so a crushed contact zone does not shatter in shear at the tensile strength. The
vertices along them split where their tets are no longer joined through a face that holds (Pandolfi &
Ortiz 2002). The step then applies the cohesive law of fem/interface.py to every active face. A face
whose opening has passed delta_c at all three corners is broken: only broken faces count as cracks
and separate fragments.

Per corner, the energy spent is path independent given the history delta_max (loading on the
envelope of fem/interface.py: T = k d up to sigma_c, then linearly down to 0 at delta_c; unloading on the
secant S = T(delta_max) / delta_max):
    D(delta_max) = integral_0^delta_max T - S delta_max^2 / 2,   D = G_f once delta_max >= delta_c.
Device arrays (K = candidate faces, the first `count` active, in activation order):
    vertex (K,) ivec6: side 0 then side 1 corner vertices;  param (K,) vec4: (area / 3 [m^2], peak traction [Pa],
    delta_c [m], k [Pa/m]);  history (K,) vec4: (delta_max per corner [m], broken mark)
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import BadInput
from ..fem import arrays as A
from ..fem.interface import BETA2, REACH
from ..mesh.tetmesh import TET_FACES, face_keys
from .criteria import FractureModel, weibull_shape

INTACT, ACTIVE, BROKEN = 0, 1, 2
STIFFNESS_ROOM = 0.5    # most dt^2 sum(k A / 3) / m of the cohesive springs on a vertex (see _limit_stiffness)
ivec6 = A.ti.types.vector(6, A.ti.i32)


def envelope_work(d, sigma_c, delta_c, k):
    """Integral of the envelope from 0 to d [J/m^2]: k d up to delta_0 = sigma_c / k, then the line from
    (delta_0, sigma_c) to (delta_c, 0); its whole area is G_f = sigma_c delta_c / 2 whatever k."""
    d0 = sigma_c / k
    d = np.minimum(d, delta_c)
    rising = 0.5 * k * np.minimum(d, d0) ** 2
    e = np.maximum(d - d0, 0.0)
    falling = sigma_c * (e - e * e / (2.0 * (delta_c - d0)))
    return rising + falling


def envelope(d, sigma_c, delta_c, k):
    """The envelope's traction at effective opening d [Pa]."""
    d0 = sigma_c / k
    return np.where(d <= d0, k * d, sigma_c * np.clip((delta_c - d) / (delta_c - d0), 0.0, 1.0))


def secant(dmax, sigma_c, delta_c, k):
    """Unloading stiffness at history dmax: T(dmax) / dmax, k on the rising branch [Pa/m]."""
    return np.where(dmax > sigma_c / k, envelope(dmax, sigma_c, delta_c, k) / np.maximum(dmax, 1e-300), k)


def corner_dissipation(dmax, sigma_c, delta_c, k):
    """Energy spent per unit area at history dmax [J/m^2]: G_f = sigma_c delta_c / 2 once broken."""
    spent = envelope_work(dmax, sigma_c, delta_c, k) - 0.5 * secant(dmax, sigma_c, delta_c, k) * dmax * dmax
    return np.where(dmax >= delta_c, 0.5 * sigma_c * delta_c, spent)


class CohesiveFaces:
    def __init__(self, model):
        self.model = model
        cohesive = np.array([kind is FractureModel.COHESIVE and math.isfinite(b.material.tensile_strength)
                             for kind, b in zip(model.body_model, model.bodies)], dtype=bool)
        for index in np.flatnonzero(cohesive):
            material = model.bodies[index].material
            if material.fracture_energy is None:
                raise BadInput(f"body {model.bodies[index].name!r}: FractureModel.COHESIVE needs the material's "
                               f"fracture_energy (material {material.name!r} has None); give it one [J/m^2] or "
                               "use sandbox.Fracture(model=sandbox.FractureModel.BRITTLE)")
        self.body_is_cohesive = cohesive
        self.tet_is_cohesive = cohesive[model.tet_body]
        tets = model.tets
        slots = tets[:, TET_FACES].reshape(-1, 3)
        keys = face_keys(slots)
        order = np.argsort(keys, kind="stable")
        same = keys[order][1:] == keys[order][:-1]
        a, b = order[:-1][same], order[1:][same]
        keep = self.tet_is_cohesive[a // 4]
        a, b = a[keep], b[keep]
        self.tet0, self.tet1 = (a // 4).astype(np.int64), (b // 4).astype(np.int64)
        self.local = (a % 4).astype(np.int64)               # face of tet0 (outward: towards tet1)
        # Per tet slot: the rest neighbour across it and the cohesive face there (-1: none).
        self.slot_neighbour = np.full(4 * len(tets), -1, dtype=np.int64)
        self.slot_face = np.full(4 * len(tets), -1, dtype=np.int64)
        self.slot_neighbour[a], self.slot_neighbour[b] = self.tet1, self.tet0
        self.slot_face[a] = self.slot_face[b] = np.arange(len(a))
        corners = model.rest_pos[slots].reshape(-1, 3, 3)
        self.slot_area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]),
                                              axis=1)
        self.rest_corners = tets[self.tet0[:, None], TET_FACES[self.local]]
        p = model.rest_pos[self.rest_corners]
        self.area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
        self.rest_keys = face_keys(self.rest_corners)
        n = len(self.tet0)
        body = model.tet_body[self.tet0]
        materials = [b.material for b in model.bodies]
        E = np.array([m.E for m in materials])[body]
        strength = np.array([m.tensile_strength for m in materials])[body]
        g_f = np.array([m.fracture_energy or 0.0 for m in materials])[body]
        self.friction = np.array([m.friction for m in materials])[body]
        for index in np.flatnonzero(cohesive):
            spread = model.body_fracture[index].strength_spread
            mine = np.flatnonzero(body == index)
            if spread > 0 and len(mine):
                k = weibull_shape(spread)
                rng = np.random.default_rng([int(model.seed), int(index), 7])
                strength[mine] *= rng.weibull(k, size=len(mine)) / math.gamma(1 + 1 / k)
        self.sigma_c = strength
        volume = model.tet_rest_volume
        height = 1.5 * (volume[self.tet0] + volume[self.tet1]) / np.maximum(self.area, 1e-300)  # mean 3V/A
        self.g_f = g_f
        self.stiffness = E / height
        self.peak, self.delta_c = np.empty(n), np.empty(n)
        self._shape_law(np.arange(n))
        self.state = np.zeros(n, dtype=np.int8)
        # The faces by the key lo x E + hi of their tets, sorted (cut looks pairs up in it).
        key = np.minimum(self.tet0, self.tet1) * model.tet_count + np.maximum(self.tet0, self.tet1)
        self.pair_face = np.argsort(key, kind="stable")
        self.pair_key = key[self.pair_face]
        self.active = np.zeros(0, dtype=np.int64)           # face ids in the device list, in order
        self.count = 0
        self.spent_removed = 0.0        # [J] by faces taken off the list (a tet became debris, or separated)
        self.vertex = A.new(ivec6, n)
        self.param = A.new(A.vec4, n)
        self.history = A.new(A.vec4, n, fill=0.0)

    def _shape_law(self, f: np.ndarray) -> None:
        """The law's peak and delta_c of faces f from their stiffness: the peak is sigma_c, or sqrt(k G_f)
        where the element is coarser than l_ch = E G_f / sigma_c^2 (glass), so that the rising branch
        (slope k) ends by delta_c / 2; the envelope's area stays G_f."""
        self.peak[f] = np.minimum(self.sigma_c[f], np.sqrt(self.stiffness[f] * self.g_f[f]))
        self.delta_c[f] = 2.0 * self.g_f[f] / np.maximum(self.peak[f], 1e-300)

    def _limit_stiffness(self, f: np.ndarray, ids: np.ndarray, mass: np.ndarray, dt: float) -> None:
        """Lower the stiffness of active faces f (corner vertices ids (F, 6)) where the springs on a
        vertex would outrun the explicit step: per vertex, dt^2 sum(k A / 3) / m <= STIFFNESS_ROOM. By
        Weyl's inequality the top eigenvalue of the tets and springs together is at most the tets' (at
        most (2 COHESIVE_CFL / dt)^2 with the element bound, fem/model.py) plus the springs' (about
        twice that per-vertex sum, by Gershgorin): 1.8 + 1 below the (omega dt)^2 = 4 of stability. A
        split vertex that keeps one tet has a fraction of an interior vertex's mass and would otherwise
        go unstable under the faces around it. Never raised again, so a face's law only ever softens."""
        spring = np.repeat((self.stiffness[f] * self.area[f] / 3.0)[:, None], 6, axis=1)
        load = np.bincount(ids.ravel(), weights=spring.ravel(), minlength=len(mass))
        room = STIFFNESS_ROOM * mass / np.maximum(load * dt * dt, 1e-300)
        scale = np.minimum(1.0, room[ids].min(axis=1))
        lowered = scale < 1.0
        if lowered.any():
            g = f[lowered]
            self.stiffness[g] *= scale[lowered]
            self._shape_law(g)

    @property
    def any(self) -> bool:
        return len(self.tet0) > 0

    # ------------------------------------------------------------------------------ screen, activation
    def tet_threshold(self, alive: np.ndarray) -> np.ndarray:
        """Per tet: the smallest sigma_c of its intact faces [Pa] (inf: none). The effective traction
        (beta >= 1) never exceeds the largest principal magnitude of either tet's stress."""
        threshold = np.full(self.model.tet_count, np.inf)
        intact = np.flatnonzero((self.state == INTACT) & alive[self.tet0] & alive[self.tet1])
        np.minimum.at(threshold, self.tet0[intact], self.sigma_c[intact])
        np.minimum.at(threshold, self.tet1[intact], self.sigma_c[intact])
        return threshold

    def activate(self, tet_sigma: np.ndarray, x: np.ndarray, tets: np.ndarray, alive: np.ndarray) -> np.ndarray:
        """Intact faces whose effective traction reached sigma_c: marked active and returned (ids)."""
        cand = np.flatnonzero((self.state == INTACT) & alive[self.tet0] & alive[self.tet1])
        # The effective traction (beta >= 1) is at most |sigma n| <= |sigma|_2 <= |sigma|_F of the mean
        # stress, itself at most the mean of the two tets' |sigma|_F: only the faces that bound lets
        # through are evaluated (1e-9: rounding), which is most of the cost where few are loaded.
        norm = np.sqrt(np.einsum("eij,eij->e", tet_sigma, tet_sigma))
        cand = cand[0.5 * (norm[self.tet0[cand]] + norm[self.tet1[cand]]) * (1.0 + 1e-9) >= self.sigma_c[cand]]
        if not len(cand):
            return cand
        sigma = 0.5 * (tet_sigma[self.tet0[cand]] + tet_sigma[self.tet1[cand]])
        c = x[tets[self.tet0[cand, None], TET_FACES[self.local[cand]]]]
        n = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        t = np.einsum("fij,fj->fi", sigma, n)
        tn = np.sum(t * n, axis=1)
        ts = t - tn[:, None] * n
        shear = np.linalg.norm(ts, axis=1)
        shear = np.where(tn < 0.0, np.maximum(shear + self.friction[cand] * tn, 0.0), shear)
        effective = np.sqrt(np.maximum(tn, 0.0) ** 2 + shear * shear / BETA2)
        new = cand[effective >= self.sigma_c[cand]]
        self.state[new] = ACTIVE
        return new

    def free_area(self, tet: int, alive: np.ndarray) -> float:
        """Rest area of tet's faces that are already free surface [m^2]: on the body's boundary, against
        a tet gone to debris, or across a broken face (whose G_f has been spent)."""
        return float(self.free_areas(np.array([tet]), alive)[0])

    def free_areas(self, tets: np.ndarray, alive: np.ndarray, gone_at: np.ndarray | None = None,
                   rank: np.ndarray | None = None) -> np.ndarray:
        """free_area of each of `tets`, a face against a tet that goes before it counted free as well:
        one whose `gone_at` (per tet) is below the tet's own `rank`."""
        slots = 4 * np.asarray(tets, dtype=np.int64)[:, None] + np.arange(4)
        neighbour, face = self.slot_neighbour[slots], self.slot_face[slots]
        other = np.maximum(neighbour, 0)
        gone = ~alive[other]
        if gone_at is not None:
            gone |= gone_at[other] < np.asarray(rank)[:, None]
        free = (neighbour < 0) | gone | ((face >= 0) & (self.state[np.maximum(face, 0)] == BROKEN))
        return (self.slot_area[slots] * free).sum(axis=1)

    def corners_now(self, faces: np.ndarray, tets: np.ndarray) -> np.ndarray:
        """Current vertex indices of side 0 of `faces` (F, 3)."""
        return tets[self.tet0[faces, None], TET_FACES[self.local[faces]]]

    def cut(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Per pair, do tets a[i] and b[i] meet across a face that has activated (so no longer joins
        them)?"""
        if not len(self.pair_key):
            return np.zeros(len(a), dtype=bool)
        key = np.minimum(a, b).astype(np.int64) * self.model.tet_count + np.maximum(a, b)
        at = np.minimum(np.searchsorted(self.pair_key, key), len(self.pair_key) - 1)
        return (self.pair_key[at] == key) & (self.state[self.pair_face[at]] != INTACT)

    # ----------------------------------------------------------------------------------- the list
    def _history(self) -> np.ndarray:
        return A.read(self.history, self.count) if self.count else np.zeros((0, 4))

    def poll_broken(self) -> np.ndarray:
        """Faces the step found broken since the last call (their mark is set): marked BROKEN."""
        if not self.count:
            return np.zeros(0, dtype=np.int64)
        h = self._history()
        faces = self.active[(h[:, 3] > 0.0) & (self.state[self.active] == ACTIVE)]
        self.state[faces] = BROKEN
        return faces

    def joined_pairs(self, alive: np.ndarray) -> np.ndarray:
        """(P, 2) tets held together by an active, unbroken face (both alive; activated this pass
        included)."""
        f = np.flatnonzero(self.state == ACTIVE)
        f = f[alive[self.tet0[f]] & alive[self.tet1[f]]]
        return np.stack([self.tet0[f], self.tet1[f]], axis=1)

    def sync(self, new: np.ndarray, tets: np.ndarray, origin: np.ndarray, alive: np.ndarray,
             tet_label: np.ndarray, mass: np.ndarray, dt: float) -> None:
        """Rebuild the device list after a pass: drop faces with a dead tet and broken faces between
        two fragments (body contact takes over), append the newly activated ones, point every face at
        its current vertices and keep its springs within the step (`_limit_stiffness`; mass: the
        vertices' lumped masses [kg], dt the substep [s]). `tet_label`: fragment per tet (dead: -1)."""
        h = self._history()
        old = self.active
        drop = ~(alive[self.tet0[old]] & alive[self.tet1[old]])
        drop |= (self.state[old] == BROKEN) & (tet_label[self.tet0[old]] != tet_label[self.tet1[old]])
        if drop.any():
            gone = old[drop]
            self.spent_removed += float(self.spent_per_face(gone, h[drop, :3]).sum())
        new = new[alive[self.tet0[new]] & alive[self.tet1[new]]]
        self.active = np.concatenate([old[~drop], new])
        history = np.concatenate([h[~drop], np.zeros((len(new), 4))])
        self.count = len(self.active)
        if not self.count:
            return
        f = self.active
        side0 = self.corners_now(f, tets)
        row1 = tets[self.tet1[f]]
        match = origin[row1][:, None, :] == origin[side0][:, :, None]          # (K, 3, 4)
        side1 = np.take_along_axis(row1, np.argmax(match, axis=2), axis=1)
        ids = np.concatenate([side0, side1], axis=1)
        self._limit_stiffness(f, ids, mass, dt)
        # The step reads the first `count` rows only.
        A.upload_rows(self.vertex, ids.astype(np.int32))
        A.upload_rows(self.param, np.stack([self.area[f] / 3.0, self.peak[f], self.delta_c[f], self.stiffness[f]],
                                           axis=1))
        A.upload_rows(self.history, history)

    # ----------------------------------------------------------------------------------- energy
    def spent_per_face(self, faces: np.ndarray, dmax: np.ndarray) -> np.ndarray:
        """Energy spent by each face [J] from its corner histories (F, 3)."""
        s, d, k = (a[faces][:, None] for a in (self.peak, self.delta_c, self.stiffness))
        return self.area[faces] / 3.0 * corner_dissipation(dmax, s, d, k).sum(axis=1)

    def dissipated(self) -> float:
        """Fracture energy spent so far by the faces' own account, from their histories [J] (the
        metrics book the cohesive forces' work instead; the two agree to the integrator's error)."""
        if not self.count:
            return self.spent_removed
        return self.spent_removed + float(self.spent_per_face(self.active, self._history()[:, :3]).sum())

    def stored(self, x: np.ndarray) -> float:
        """Recoverable energy in the active faces at positions x [J]: S delta^2 / 2 per corner and
        the closing penalty k <-d_n>^2 w / 2, w = (1 - |d|^2 / reach^2)^2 within its reach."""
        if not self.count:
            return 0.0
        ids = A.read(self.vertex, self.count)
        h = self._history()
        f = self.active
        a, b = x[ids[:, :3]], x[ids[:, 3:]]
        m = 0.5 * (a + b)
        n = np.cross(m[:, 1] - m[:, 0], m[:, 2] - m[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        d = b - a
        dn = np.einsum("fkj,fj->fk", d, n)
        ds2 = np.sum(d * d, axis=2) - dn * dn
        delta2 = np.maximum(dn, 0.0) ** 2 + BETA2 * np.maximum(ds2, 0.0)
        s, dc, k = (v[f][:, None] for v in (self.peak, self.delta_c, self.stiffness))
        dmax = np.maximum(h[:, :3], np.sqrt(delta2))
        fade = np.maximum(1.0 - np.sum(d * d, axis=2) / (REACH * REACH * 2.0 * self.area[f][:, None]), 0.0) ** 2
        energy = 0.5 * secant(dmax, s, dc, k) * delta2 + 0.5 * k * np.minimum(dn, 0.0) ** 2 * fade
        return float((self.area[f][:, None] / 3.0 * energy).sum())

    def broken(self) -> tuple[int, float]:
        """Broken faces and their rest area [m^2] (those taken off the list included)."""
        b = self.state == BROKEN
        return int(b.sum()), float(self.area[b].sum())
