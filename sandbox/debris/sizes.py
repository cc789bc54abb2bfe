"""Gaudin-Schuhmann fragment sizes (SEED.md section 6), pure numpy.

Mass passing (cumulative mass fraction finer than x): U(x) = (x / R_e)^m, R_e the size modulus (here
the largest size R_max), m the uniformity exponent. The number density is D(x) = m / (rho R_e^m)
x^-(4-m); with k = 3 - m, the count finer than x from R_dust is N(x) ~ (R_dust^-k - x^-k) / k, and the
i-th of n radii solves (u_i) N(R_max) = N(r_i):
    r_i = R_max R_dust / [R_max^k - u_i (R_max^k - R_dust^k)]^(1/k)
(the talk's formula; r = R_dust at u = 0, R_max at u = 1). For m = 3 (k = 0) the law is log-uniform.
"""
from __future__ import annotations

import math

import numpy as np
from ..errors import BadInput, is_integer, is_real


def _check(r_max, r_dust, m: float) -> None:
    if not (is_real(m) and 0.0 < m <= 3.0):
        raise BadInput(f"m must be in (0, 3], got {m!r}")
    if not (np.all(np.asarray(r_dust) > 0) and np.all(np.asarray(r_max) > 0)):
        raise BadInput(f"r_dust and r_max must be > 0 [m], got r_dust={r_dust!r}, r_max={r_max!r}")
    if np.any(np.asarray(r_dust) >= np.asarray(r_max)):
        raise BadInput(f"r_dust must be < r_max, got r_dust={r_dust!r} >= r_max={r_max!r}")


def inverse_cdf(u: np.ndarray, *, r_max, r_dust, m: float) -> np.ndarray:
    """Radius at count quantile u in [0, 1] of the law's number distribution on [r_dust, r_max] (r_max and
    r_dust may be arrays like u: one law per sample)."""
    _check(r_max, r_dust, m)
    u = np.asarray(u, dtype=np.float64)
    k = 3.0 - m
    if abs(k) < 1e-12:
        return r_dust * (r_max / r_dust) ** u
    return r_max * r_dust / (r_max**k - u * (r_max**k - r_dust**k)) ** (1.0 / k)


def gaudin_schuhmann_radii(n: int, *, r_max: float, r_dust: float, m: float,
                           rng: np.random.Generator | None = None) -> np.ndarray:
    """n radii [m] following the law: stratified quantiles u_i = (i + 1/2) / n, or one uniform sample
    per stratum when `rng` is given. A few are large, most are small."""
    if not (is_integer(n) and n >= 0):
        raise BadInput(f"n must be an integer >= 0, got {n!r}")
    i = np.arange(n)
    u = (i + (rng.random(n) if rng is not None else 0.5)) / max(n, 1)
    return inverse_cdf(u, r_max=r_max, r_dust=r_dust, m=m)


def mass_passing(x, *, r_max: float, r_dust: float, m: float) -> np.ndarray:
    """Cumulative mass fraction finer than x: (x / R_max)^m, clipped to [0, 1]. The fraction below
    r_dust, (r_dust / r_max)^m, is the dust."""
    _check(r_max, r_dust, m)
    return np.clip((np.asarray(x, dtype=np.float64) / r_max) ** m, 0.0, 1.0)


def mean_particle_volume(*, r_max: float, r_dust: float, m: float) -> float:
    """Mean of 4/3 pi r^3 over the law's number distribution on [r_dust, r_max] [m^3]:
    E[r^3] = ((r_max^m - r_dust^m) / m) / ((r_dust^-k - r_max^-k) / k), k = 3 - m."""
    _check(r_max, r_dust, m)
    k = 3.0 - m
    moment = (r_max**m - r_dust**m) / m
    count = math.log(r_max / r_dust) if abs(k) < 1e-12 else (r_dust**-k - r_max**-k) / k
    return 4.0 / 3.0 * math.pi * moment / count


def fit_gaudin_schuhmann(radii, masses, finer_mass: float = 0.0) -> tuple[float, float]:
    """(m, R_e) of the law fitted to pieces of the given sizes and masses, by least squares on
    log U = m log x - m log R_e over the mass-passing curve (each piece at the midpoint of its step).
    `finer_mass` is mass finer than every piece (the dust): it counts in the curve, not as a point."""
    radii = np.asarray(radii, dtype=np.float64)
    masses = np.asarray(masses, dtype=np.float64)
    keep = (radii > 0) & (masses > 0)
    radii, masses = radii[keep], masses[keep]
    if len(radii) < 2 or np.ptp(radii) <= 0:
        return math.nan, math.nan
    order = np.argsort(radii)
    radii, masses = radii[order], masses[order]
    passing = (finer_mass + np.cumsum(masses) - 0.5 * masses) / (finer_mass + masses.sum())
    slope, intercept = np.polyfit(np.log(radii), np.log(passing), 1)
    return float(slope), float(math.exp(-intercept / slope)) if slope != 0 else math.nan
