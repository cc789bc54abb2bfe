"""Turning tets into debris particles and dust (host, numpy), many tets at once. Mass and momentum are
exact per tet."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .sizes import inverse_cdf, mean_particle_volume


@dataclass
class Pieces:
    pos: np.ndarray          # (N, 3) [m]
    vel: np.ndarray          # (N, 3) [m/s]
    radius: np.ndarray       # (N,) [m]
    mass: np.ndarray         # (N,) [kg]
    dust_mass: float         # [kg]
    dust_momentum: np.ndarray  # (3,) [kg m/s]


@dataclass
class Batch:
    """The particles of T tets, particle k belonging to tet owner[k] (owners ascending), and per tet
    its dust."""
    pos: np.ndarray          # (N, 3) [m]
    vel: np.ndarray          # (N, 3) [m/s]
    radius: np.ndarray       # (N,) [m]
    mass: np.ndarray         # (N,) [kg]
    owner: np.ndarray        # (N,) int64
    dust_mass: np.ndarray    # (T,) [kg]
    dust_momentum: np.ndarray  # (T, 3) [kg m/s]

    @property
    def tets(self) -> int:
        return len(self.dust_mass)

    def counts(self) -> np.ndarray:
        return np.bincount(self.owner, minlength=self.tets)

    def sum(self, values: np.ndarray) -> np.ndarray:
        """Per tet, the sum of a per-particle quantity (N,) or (N, 3), in particle order."""
        if values.ndim == 1:
            return np.bincount(self.owner, weights=values, minlength=self.tets)
        return np.stack([self.sum(values[:, j]) for j in range(values.shape[1])], axis=1)

    def kinetic(self, vel: np.ndarray | None = None) -> np.ndarray:
        """Per tet, the particles' kinetic energy [J] (at `vel`, default their own)."""
        vel = self.vel if vel is None else vel
        return 0.5 * self.sum(self.mass * np.einsum("ij,ij->i", vel, vel))

    def piece(self, i: int) -> Pieces:
        k = self.owner == i
        return Pieces(self.pos[k], self.vel[k], self.radius[k], self.mass[k], float(self.dust_mass[i]),
                      self.dust_momentum[i].copy())

    def take(self, keep: np.ndarray) -> "Batch":
        """The tets where `keep` (T,) holds, renumbered in order."""
        index = np.cumsum(keep) - 1
        k = keep[self.owner]
        return Batch(self.pos[k], self.vel[k], self.radius[k], self.mass[k], index[self.owner[k]],
                     self.dust_mass[keep], self.dust_momentum[keep])


def _equivalent_radius(rest_volume):
    return (3.0 * np.asarray(rest_volume, dtype=np.float64) / (4.0 * math.pi)) ** (1.0 / 3.0)


def particle_counts(debris, *, tet_mass, rest_volume, dust_ratio=None) -> np.ndarray:
    """Per tet, N = particle mass / the law's mean particle mass, at least 1, at most max_per_element
    (`dust_ratio` per tet overrides the debris' own)."""
    tet_mass = np.asarray(tet_mass, dtype=np.float64)
    rest_volume = np.asarray(rest_volume, dtype=np.float64)
    ratio = np.broadcast_to(debris.dust_ratio if dust_ratio is None else dust_ratio, tet_mass.shape)
    r_max = _equivalent_radius(rest_volume)
    # mean_particle_volume scales as r_max^3 at a fixed ratio: evaluated once per distinct ratio.
    out = np.empty(tet_mass.shape, dtype=np.int64)
    for value in np.unique(ratio):
        at = ratio == value
        mean = mean_particle_volume(r_max=1.0, r_dust=float(value), m=debris.m) * r_max[at] ** 3
        particle_mass = tet_mass[at] * (1.0 - value**debris.m)
        n = np.rint(particle_mass / (tet_mass[at] / rest_volume[at] * mean))
        out[at] = np.clip(n, 1, debris.max_per_element)
    return out


def particle_count(debris, *, tet_mass: float, rest_volume: float) -> int:
    return int(particle_counts(debris, tet_mass=np.array([tet_mass]), rest_volume=np.array([rest_volume]))[0])


def debris_from_tets(debris, *, tet_mass, rest_volume, x, v, rng: np.random.Generator, strain_energy=None,
                     count=None, dust_ratio=None, spread=None) -> Batch:
    """Particles sized by the Gaudin-Schuhmann law, placed uniformly in each tet (current corners x,
    (T, 4, 3)), moving with the tet's velocity field (corner velocities v) plus an outward spread of
    `spread` (default debris.spread) x `strain_energy`. R_max is the tet's equivalent-sphere radius and
    the mass below R_dust = dust_ratio R_max, dust_ratio^m of it, is dust. Each tet's lumped momentum
    (m / 4) sum v_k is carried exactly by its particles and dust (which moves with the tet's mean
    velocity). `count` (T,) gives the particle counts instead of the law's (0: everything to dust)."""
    tet_mass = np.asarray(tet_mass, dtype=np.float64)
    rest_volume = np.asarray(rest_volume, dtype=np.float64)
    T = len(tet_mass)
    ratio = np.broadcast_to(np.asarray(debris.dust_ratio if dust_ratio is None else dust_ratio, dtype=np.float64), (T,))
    spread = debris.spread if spread is None else spread
    energy = np.zeros(T) if strain_energy is None else np.asarray(strain_energy, dtype=np.float64)
    r_max = _equivalent_radius(rest_volume)
    n = particle_counts(debris, tet_mass=tet_mass, rest_volume=rest_volume, dust_ratio=ratio) \
        if count is None else np.asarray(count, dtype=np.int64)
    v_mean = v.sum(axis=1) / 4.0                       # = v.mean(axis=1), bitwise, at a third of the cost
    momentum = tet_mass[:, None] * v_mean              # (m / 4) sum_k v_k
    owner = np.repeat(np.arange(T), n)
    N = len(owner)
    start = np.cumsum(n) - n
    particle_mass = tet_mass * (1.0 - ratio**debris.m)
    # Stratified count quantiles, one uniform sample per stratum (sizes.gaudin_schuhmann_radii).
    u = (np.arange(N) - start[owner] + rng.random(N)) / np.maximum(n, 1)[owner]
    radius = inverse_cdf(u, r_max=r_max[owner], r_dust=ratio[owner] * r_max[owner], m=debris.m)
    cube = radius**3
    batch = Batch(np.zeros((N, 3)), np.zeros((N, 3)), radius, np.zeros(N), owner, tet_mass.copy(), momentum)
    batch.mass = particle_mass[owner] * cube / batch.sum(cube)[owner]
    bary = rng.dirichlet(np.ones(4), size=N)           # uniform in the tet
    batch.pos = np.einsum("nk,nkj->nj", bary, x[owner])
    vel = np.einsum("nk,nkj->nj", bary, v[owner])
    mass, total = batch.mass, batch.sum(batch.mass)
    if spread > 0.0:
        out = batch.pos - batch.sum(batch.pos)[owner] / np.maximum(n, 1)[owner, None]
        out /= np.maximum(np.sqrt(np.einsum("ij,ij->i", out, out)), 1e-30)[:, None]
        out -= (batch.sum(mass[:, None] * out) / np.where(total > 0, total, 1.0)[:, None])[owner]  # no net momentum
        e_out = batch.kinetic(out)
        gets = (n > 1) & (energy > 0.0) & (e_out > 0.0)
        scale = np.sqrt(spread * energy / np.where(gets, e_out, 1.0)) * gets
        vel = vel + out * scale[owner, None]
    # Exact momentum: whatever the samples miss goes to every particle of the tet alike.
    dust = tet_mass - particle_mass
    miss = momentum - dust[:, None] * v_mean - batch.sum(mass[:, None] * vel)
    batch.vel = vel + (miss / np.where(total > 0, total, 1.0)[:, None])[owner]
    batch.dust_mass = tet_mass - batch.sum(mass)       # exact to rounding
    batch.dust_momentum = batch.dust_mass[:, None] * v_mean
    return batch


def debris_from_tet(debris, *, tet_mass: float, rest_volume: float, x: np.ndarray, v: np.ndarray,
                    rng: np.random.Generator, strain_energy: float = 0.0, count: int | None = None) -> Pieces:
    """One tet's debris_from_tets (corners x and velocities v (4, 3))."""
    return debris_from_tets(debris, tet_mass=[tet_mass], rest_volume=[rest_volume], x=x[None], v=v[None], rng=rng,
                            strain_energy=[strain_energy], count=None if count is None else [count]).piece(0)


def kinetic(mass: np.ndarray, vel: np.ndarray) -> float:
    return float(0.5 * np.sum(mass * np.sum(vel * vel, axis=1)))


def corner_kinetic(tet_mass, v):
    """Per tet, the lumped corners' kinetic energy (m / 4 each) [J]."""
    return 0.125 * tet_mass * np.einsum("tkj,tkj->t", v, v)


def crushed_tets(debris, *, tet_mass, rest_volume, x, v, rng: np.random.Generator, strain_energy, fracture_energy,
                 free_surface=None):
    """Debris of crushed tets that pay for the surface they make (Rittinger: fracture_energy G_f times
    half the new surface, since each crack makes two faces; a tet's faces that are already free,
    `free_surface` [m^2], were paid for when they opened and are not paid again), out of each tet's
    strain energy plus its kinetic energy relative to its mean motion. Where that is not enough the
    debris comes out coarser (R_dust raised step by step, at last one particle of R_max and no dust);
    a tet that cannot pay even that stays. Of what is left, `debris.spread` goes to the particles'
    relative motion. Mass and momentum are exact.
    Returns (pieces of the tets that pay, renumbered; paid (T,) bool; per paying tet the energy the
    conversion took out of the bodies [J] and the surface energy paid [J])."""
    tet_mass = np.asarray(tet_mass, dtype=np.float64)
    rest_volume = np.asarray(rest_volume, dtype=np.float64)
    T = len(tet_mass)
    free = np.zeros(T) if free_surface is None else np.asarray(free_surface, dtype=np.float64)
    g_f = np.broadcast_to(np.asarray(fracture_energy, dtype=np.float64), (T,))
    strain = np.asarray(strain_energy, dtype=np.float64)
    density = tet_mass / rest_volume
    r_max = _equivalent_radius(rest_volume)
    v_mean = v.mean(axis=1)
    budget = strain + corner_kinetic(tet_mass, v - v_mean[:, None])
    # The coarsening ladder: each tet at the finest ratio it can pay for.
    ratio = np.full(T, float(debris.dust_ratio))
    parts = [None] * T           # (batch, index in it) per tet
    cost = np.zeros(T)
    todo = np.arange(T)
    while len(todo):
        b = debris_from_tets(debris, tet_mass=tet_mass[todo], rest_volume=rest_volume[todo], x=x[todo], v=v[todo],
                             rng=rng, dust_ratio=ratio[todo], spread=0.0)
        surface = b.sum(4.0 * math.pi * b.radius**2) + 3.0 * b.dust_mass / density[todo] / (ratio[todo] * r_max[todo])
        c = 0.5 * g_f[todo] * np.maximum(surface - free[todo], 0.0)
        ok = c <= budget[todo]
        for j in np.flatnonzero(ok):
            parts[todo[j]] = (b, j)
        cost[todo[ok]] = c[ok]
        last = ~ok & (ratio[todo] >= 0.9)
        for j in np.flatnonzero(last):     # one particle of the tet's volume, no dust
            t = todo[j]
            one = Batch(x[t].mean(axis=0)[None], v_mean[t][None].copy(), r_max[t:t + 1].copy(), tet_mass[t:t + 1].copy(),
                        np.zeros(1, dtype=np.int64), np.zeros(1), np.zeros((1, 3)))
            cost[t] = 0.5 * g_f[t] * max(4.0 * math.pi * r_max[t] ** 2 - free[t], 0.0)
            parts[t] = (one, 0) if cost[t] <= budget[t] else None
        todo = todo[~ok & ~last]
        ratio[todo] = np.minimum(0.9, 1.5 * ratio[todo])
    paid = np.array([p is not None for p in parts], dtype=bool)
    pieces = gather([parts[t] for t in np.flatnonzero(paid)])
    keep = np.flatnonzero(paid)
    # Relative motion of the particles: the sampled velocity field plus an outward part, scaled so that
    # it holds min(budget - cost, sampled + spread x the surplus).
    owner, m = pieces.owner, pieces.mass
    total = pieces.sum(m)
    centre = pieces.sum(m[:, None] * pieces.vel) / total[:, None]
    rel = pieces.vel - centre[owner]
    sampled = pieces.kinetic(rel)
    room = budget[keep] - cost[keep]
    over = sampled > room
    shrink = np.sqrt(np.maximum(room, 0.0) / np.where(over, sampled, 1.0))
    rel = rel * np.where(over, shrink, 1.0)[owner, None]
    n = pieces.counts()
    grow = ~over & (n > 1) & (debris.spread > 0.0)
    if grow.any():
        target = sampled + debris.spread * (room - sampled)
        out = pieces.pos - pieces.sum(pieces.pos)[owner] / np.maximum(n, 1)[owner, None]
        out /= np.maximum(np.sqrt(np.einsum("ij,ij->i", out, out)), 1e-30)[:, None]
        out -= (pieces.sum(m[:, None] * out) / total[:, None])[owner]          # no net momentum
        a = pieces.kinetic(out)
        bq = pieces.sum(m * np.einsum("ij,ij->i", rel, out))
        grow &= a > 0.0
        s = (-bq + np.sqrt(np.maximum(bq * bq + 4.0 * a * (target - sampled), 0.0))) / (2.0 * np.where(grow, a, 1.0))
        rel = rel + out * np.where(grow, s, 0.0)[owner, None]
    pieces.vel = centre[owner] + rel
    spent = corner_kinetic(tet_mass[keep], v[keep]) + strain[keep] - pieces.kinetic()
    return pieces, paid, spent, cost[keep]


def gather(parts) -> Batch:
    """One batch of the given (batch, index in it) tets, renumbered in the order given."""
    groups: dict[int, tuple[Batch, list, list]] = {}
    for rank, (b, j) in enumerate(parts):
        _, index, ranks = groups.setdefault(id(b), (b, [], []))
        index.append(j)
        ranks.append(rank)
    pieces = []
    for b, index, rank in groups.values():
        keep = np.zeros(b.tets, dtype=bool)
        keep[index] = True
        sub = b.take(keep)                        # index ascends with rank within a batch
        sub.owner = np.asarray(rank, dtype=np.int64)[sub.owner]
        pieces.append((sub, np.asarray(rank)))
    if not pieces:
        return Batch(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64),
                     np.zeros(0), np.zeros((0, 3)))
    owner = np.concatenate([sub.owner for sub, _ in pieces])
    order = np.argsort(owner, kind="stable")
    cat = lambda name: np.concatenate([getattr(sub, name) for sub, _ in pieces])[order]
    ranks = np.concatenate([rank for _, rank in pieces])
    dust, dust_p = np.zeros(len(parts)), np.zeros((len(parts), 3))
    dust[ranks] = np.concatenate([sub.dust_mass for sub, _ in pieces])
    dust_p[ranks] = np.concatenate([sub.dust_momentum for sub, _ in pieces])
    return Batch(cat("pos"), cat("vel"), cat("radius"), cat("mass"), owner[order], dust, dust_p)


def dust_of(tet_mass: np.ndarray, v: np.ndarray) -> Batch:
    """Tets turned wholly to dust (the particle budget is full), moving with their mean velocity."""
    tet_mass = np.asarray(tet_mass, dtype=np.float64)
    return Batch(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64),
                 tet_mass.copy(), tet_mass[:, None] * v.sum(axis=1) / 4.0)


def crushed_tet(debris, *, tet_mass: float, rest_volume: float, x: np.ndarray, v: np.ndarray,
                rng: np.random.Generator, strain_energy: float, fracture_energy: float,
                free_surface: float = 0.0) -> tuple[Pieces, float, float] | None:
    """One tet's crushed_tets: (pieces, energy taken out of the body [J], surface energy paid [J]), or
    None when it cannot pay."""
    pieces, paid, spent, cost = crushed_tets(debris, tet_mass=[tet_mass], rest_volume=[rest_volume], x=x[None],
                                             v=v[None], rng=rng, strain_energy=[strain_energy],
                                             fracture_energy=fracture_energy, free_surface=[free_surface])
    if not paid[0]:
        return None
    return pieces.piece(0), float(spent[0]), float(cost[0])
