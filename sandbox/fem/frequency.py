"""The top angular frequency that sets the explicit step: each tet's own, and each unbreakable body's.

Symplectic Euler is stable for dt <= 2 / omega_max, omega_max^2 the largest eigenvalue of M^-1 K (lumped
M). Two measures of it, both of the rest configuration (the corotated forces act through the rest
shape's gradients; deformation changes the stiffness by terms of the order of the strain):

- per tet, `element_omega`: omega_e^2 = lambda_max(K_e) / (rho V / 4), the tet alone on its own share
  of the mass. The element eigenvalue inequality (Irons & Treharne 1971; Hughes, "The Finite Element
  Method", 1987) bounds omega_max by max_e omega_e for any assembly of tets whose vertex masses are
  sums of those shares, so it holds in every state node splitting leaves (a split vertex that keeps
  one tet reaches it). Its largest is 1.2 to 1.36 times the largest 2 c / h_min (h_min a tet's smallest
  altitude) on the project's meshes.
- per body, `assembled_omega`: omega_max itself, by Lanczos (ARPACK through scipy's eigsh, from a fixed
  start vector) on M^-1/2 K M^-1/2: 1.03 to 1.05 times 2 c / h_min on the project's
  meshes, 0.77 to 0.87 of the element bound. 2 c / h_min, the estimate this replaced, was below it:
  not a bound. Used only for bodies that cannot break, whose topology never changes.
"""
from __future__ import annotations

import numpy as np

CHUNK = 16384            # tets per batched eigen solve (12 x 12 each)
LANCZOS_TOLERANCE = 1e-8  # relative; the Ritz value approaches omega_max^2 from below
LANCZOS_MARGIN = 1e-6     # relative margin added to the assembled omega^2 for that tolerance
DENSE_DOFS = 600          # bodies with at most this many degrees of freedom are solved densely


def shape_gradients(Dm_inv: np.ndarray) -> np.ndarray:
    """(E, 4, 3): the gradients of the four linear shape functions (F = Ds Dm^-1, so vertex j = 1..3 has
    row j - 1 of Dm^-1 and vertex 0 minus their sum) [1/m]."""
    g = np.empty((len(Dm_inv), 4, 3))
    g[:, 1:] = Dm_inv
    g[:, 0] = -Dm_inv.sum(axis=1)
    return g


def element_stiffness(g: np.ndarray, lam: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """(E, 12, 12): K_e / V of linear isotropic elasticity, rows (vertex, axis):
    K[ai, bk] = lam g_ai g_bk + mu g_ak g_bi + mu delta_ik g_a . g_b [Pa / m^2]."""
    gg = np.einsum("eai,ebi->eab", g, g)
    k = (lam[:, None, None, None, None] * np.einsum("eai,ebk->eaibk", g, g)
         + mu[:, None, None, None, None] * np.einsum("eak,ebi->eaibk", g, g)
         + mu[:, None, None, None, None] * gg[:, :, None, :, None] * np.eye(3)[None, None, :, None, :])
    return k.reshape(-1, 12, 12)


def element_omega(Dm_inv: np.ndarray, lam: np.ndarray, mu: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """(E,) each tet's top angular frequency alone, lumped: sqrt(lambda_max(K_e) / (rho V / 4)) [rad/s]
    (V cancels)."""
    out = np.empty(len(Dm_inv))
    for s in range(0, len(Dm_inv), CHUNK):
        e = slice(s, s + CHUNK)
        k = element_stiffness(shape_gradients(Dm_inv[e]), lam[e], mu[e])
        out[e] = np.sqrt(4.0 * np.linalg.eigvalsh(k)[:, -1] / rho[e])
    return out


def kuhn_omega(volume: np.ndarray, lam: np.ndarray, mu: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """The element_omega of a Kuhn tet (one of the six of a cube of side a, the lattice's tet) of each
    `volume` (a = (6 V)^(1/3)) [rad/s]: what a regular mesh of that tet volume has. One eigen solve per
    material: the frequency scales as 1 / a."""
    kuhn = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 1]])
    materials, which = np.unique(np.column_stack([lam, mu, rho]), axis=0, return_inverse=True)
    Dm_inv = np.broadcast_to(np.linalg.inv((kuhn[1:] - kuhn[0]).T), (len(materials), 3, 3))
    unit = element_omega(Dm_inv, materials[:, 0], materials[:, 1], materials[:, 2])
    return unit[which.ravel()] / (6.0 * volume) ** (1.0 / 3.0)


def assembled_omega(tets: np.ndarray, Dm_inv: np.ndarray, volume: np.ndarray, lam: np.ndarray,
                    mu: np.ndarray, mass: np.ndarray) -> float:
    """The largest angular frequency of one body, sqrt(lambda_max(M^-1 K)) [rad/s], K of its tets `tets`
    (indices into `mass`, its vertices' lumped masses) at rest, free (pinned vertices only lower it)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as sla

    n = len(mass)
    scale = 1.0 / np.sqrt(np.repeat(mass, 3))
    a = sp.csr_matrix((3 * n, 3 * n))
    for s in range(0, len(tets), CHUNK):
        e = slice(s, s + CHUNK)
        k = element_stiffness(shape_gradients(Dm_inv[e]), lam[e], mu[e]) * volume[e, None, None]
        dof = (3 * tets[e, :, None] + np.arange(3)).reshape(-1, 12).astype(np.int32)
        rows = np.repeat(dof, 12, axis=1).ravel()
        cols = np.tile(dof, (1, 12)).ravel()
        a = a + sp.csr_matrix(((k * scale[dof][:, :, None] * scale[dof][:, None, :]).ravel(), (rows, cols)),
                              shape=(3 * n, 3 * n))
    if 3 * n <= DENSE_DOFS:
        top = float(np.linalg.eigvalsh(a.toarray())[-1])
    else:
        start = np.random.default_rng(0).standard_normal(3 * n)      # fixed: the same mesh, the same step
        top = float(sla.eigsh(a, k=1, which="LA", tol=LANCZOS_TOLERANCE, v0=start,
                              return_eigenvectors=False)[0])
    return float(np.sqrt(max(top, 0.0) * (1.0 + LANCZOS_MARGIN)))
