"""Turning one tet into debris particles and dust (host, numpy). Mass and momentum are exact."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .sizes import gaudin_schuhmann_radii, mean_particle_volume


@dataclass
class Pieces:
    pos: np.ndarray          # (N, 3) [m]
    vel: np.ndarray          # (N, 3) [m/s]
    radius: np.ndarray       # (N,) [m]
    mass: np.ndarray         # (N,) [kg]
    dust_mass: float         # [kg]
    dust_momentum: np.ndarray  # (3,) [kg m/s]


def particle_count(debris, *, tet_mass: float, rest_volume: float) -> int:
    """N = particle mass / the law's mean particle mass, at least 1, at most max_per_element."""
    r_max = (3.0 * rest_volume / (4.0 * math.pi)) ** (1.0 / 3.0)
    density = tet_mass / rest_volume
    particle_mass = tet_mass * (1.0 - debris.dust_ratio**debris.m)
    mean = density * mean_particle_volume(r_max=r_max, r_dust=debris.dust_ratio * r_max, m=debris.m)
    return int(min(max(round(particle_mass / mean), 1), debris.max_per_element))


def debris_from_tet(debris, *, tet_mass: float, rest_volume: float, x: np.ndarray, v: np.ndarray,
                    rng: np.random.Generator, strain_energy: float = 0.0, count: int | None = None) -> Pieces:
    """Particles sized by the Gaudin-Schuhmann law, placed uniformly in the tet (current corners x, (4, 3)),
    moving with the tet's velocity field (corner velocities v) plus an outward spread of
    `debris.spread` x `strain_energy`. R_max is the tet's equivalent-sphere radius and the mass below
    R_dust = dust_ratio R_max, dust_ratio^m of it, is dust. The tet's lumped momentum (m / 4) sum v_k
    is carried exactly by the particles and the dust (which moves with the tet's mean velocity).
    `count=0` sends everything to dust (the particle budget is full)."""
    r_max = (3.0 * rest_volume / (4.0 * math.pi)) ** (1.0 / 3.0)
    r_dust = debris.dust_ratio * r_max
    n = particle_count(debris, tet_mass=tet_mass, rest_volume=rest_volume) if count is None else count
    v_mean = v.sum(axis=0) / 4.0                         # = v.mean(axis=0), bitwise, at a third of the cost
    momentum = tet_mass * v_mean                         # (m / 4) sum_k v_k
    if n == 0:
        return Pieces(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0), tet_mass, momentum)
    particle_mass = tet_mass * (1.0 - debris.dust_ratio**debris.m)
    dust = tet_mass - particle_mass
    radius = gaudin_schuhmann_radii(n, r_max=r_max, r_dust=r_dust, m=debris.m, rng=rng)
    mass = particle_mass * radius**3 / np.sum(radius**3)
    bary = rng.dirichlet(np.ones(4), size=n)              # uniform in the tet
    pos = bary @ x
    vel = bary @ v
    if debris.spread > 0.0 and strain_energy > 0.0 and n > 1:
        out = pos - pos.sum(axis=0) / n
        out /= np.maximum(np.sqrt((out * out).sum(axis=1, keepdims=True)), 1e-30)
        out -= (mass[:, None] * out).sum(axis=0) / mass.sum()   # no net momentum
        energy = 0.5 * np.sum(mass * np.sum(out * out, axis=1))
        if energy > 0.0:
            vel = vel + out * math.sqrt(debris.spread * strain_energy / energy)
    # Exact momentum: whatever the samples miss goes to every particle alike.
    vel += (momentum - dust * v_mean - (mass[:, None] * vel).sum(axis=0)) / mass.sum()
    dust = tet_mass - float(mass.sum())                  # exact to rounding
    return Pieces(pos, vel, radius, mass, dust, dust * v_mean)


def kinetic(mass: np.ndarray, vel: np.ndarray) -> float:
    return float(0.5 * np.sum(mass * np.sum(vel * vel, axis=1)))


def new_surface(pieces: Pieces, r_dust: float, density: float) -> float:
    """Surface of the particles and of the dust counted as spheres of R_dust (3 V / R_dust) [m^2]."""
    return float(np.sum(4.0 * math.pi * pieces.radius**2) + 3.0 * pieces.dust_mass / density / max(r_dust, 1e-300))


def crushed_tet(debris, *, tet_mass: float, rest_volume: float, x: np.ndarray, v: np.ndarray,
                rng: np.random.Generator, strain_energy: float, fracture_energy: float,
                free_surface: float = 0.0) -> tuple[Pieces, float, float] | None:
    """Debris of a crushed tet that pays for the surface it makes (Rittinger: fracture_energy G_f times
    half the new surface, since each crack makes two faces; the tet's faces that are already free,
    `free_surface` [m^2], were paid for when they opened and are not paid again), out of the tet's
    strain energy plus its
    kinetic energy relative to its mean motion. Where that is not enough the debris comes out coarser
    (R_dust raised step by step, at last one particle of R_max and no dust); None when even that cannot be
    paid (the tet stays). Of what is left, `debris.spread` goes to the particles' relative motion. Mass
    and momentum are exact. Returns (pieces, energy the conversion took out of the bodies [J], the
    surface energy paid [J])."""
    density = tet_mass / rest_volume
    r_max = (3.0 * rest_volume / (4.0 * math.pi)) ** (1.0 / 3.0)
    v_mean = v.mean(axis=0)
    corner = np.full(4, tet_mass / 4.0)
    relative = kinetic(corner, v - v_mean)
    budget = strain_energy + relative
    ratio = debris.dust_ratio
    while True:
        coarse = replace(debris, dust_ratio=ratio, spread=0.0)
        pieces = debris_from_tet(coarse, tet_mass=tet_mass, rest_volume=rest_volume, x=x, v=v, rng=rng)
        cost = 0.5 * fracture_energy * max(new_surface(pieces, ratio * r_max, density) - free_surface, 0.0)
        if cost <= budget:
            break
        if ratio >= 0.9:
            pieces = Pieces(x.mean(axis=0)[None], v_mean[None].copy(), np.array([r_max]), np.array([tet_mass]),
                            0.0, np.zeros(3))
            cost = 0.5 * fracture_energy * max(4.0 * math.pi * r_max**2 - free_surface, 0.0)
            if cost > budget:
                return None
            break
        ratio = min(0.9, 1.5 * ratio)
    # Relative motion of the particles: the sampled velocity field plus an outward part, scaled so that
    # it holds min(budget - cost, sampled + spread x the surplus).
    m = pieces.mass
    centre = (m[:, None] * pieces.vel).sum(axis=0) / m.sum()
    rel = pieces.vel - centre
    sampled = kinetic(m, rel)
    room = budget - cost
    if sampled > room:
        rel *= math.sqrt(max(room, 0.0) / sampled)
    elif len(m) > 1 and debris.spread > 0.0:
        target = sampled + debris.spread * (room - sampled)
        out = pieces.pos - pieces.pos.mean(axis=0)
        out /= np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-30)
        out -= (m[:, None] * out).sum(axis=0) / m.sum()          # no net momentum
        a = kinetic(m, out)
        b = float(np.sum(m * np.sum(rel * out, axis=1)))
        if a > 0.0:
            s = (-b + math.sqrt(b * b + 4.0 * a * (target - sampled))) / (2.0 * a)
            rel = rel + s * out
    pieces.vel = centre + rel
    before = kinetic(corner, v) + strain_energy
    return pieces, before - kinetic(m, pieces.vel), cost
