"""Turning one tet into debris particles and dust (host, numpy). Mass and momentum are exact."""
from __future__ import annotations

import math
from dataclasses import dataclass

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
    return int(np.clip(round(particle_mass / mean), 1, debris.max_per_element))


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
    v_mean = v.mean(axis=0)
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
        out = pos - pos.mean(axis=0)
        out /= np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-30)
        out -= (mass[:, None] * out).sum(axis=0) / mass.sum()   # no net momentum
        energy = 0.5 * np.sum(mass * np.sum(out * out, axis=1))
        if energy > 0.0:
            vel = vel + out * math.sqrt(debris.spread * strain_energy / energy)
    # Exact momentum: whatever the samples miss goes to every particle alike.
    vel += (momentum - dust * v_mean - (mass[:, None] * vel).sum(axis=0)) / mass.sum()
    dust = tet_mass - float(mass.sum())                  # exact to rounding
    return Pieces(pos, vel, radius, mass, dust, dust * v_mean)
