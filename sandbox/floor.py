"""This machine's floor for the explicit step (`sandbox bench`): the bytes and the floating-point operations
of one element-step, against a measured bandwidth and multiply-add rate (a roofline: the step can go no
faster than the larger of bytes / bandwidth and flops / rate).

The bandwidth is STREAM's triad `a = b + s c` over arrays of the step's own working set (which fits in
this machine's caches up to tens of thousands of tets); the rate is that of CHAINS independent
multiply-add chains per thread, scalar, as the step's code is, and 4 lanes wide, what one AVX2 register
holds in f64 and what the machine could do with the step vectorised across tets.
"""
import math
import time

import taichi as ti

from .fem import arrays as A
from .runtime import WORKER_SLOTS

# Floating-point operations of one tet's substep on the step's common path (fem/kernels.py: tet_corner_forces
# with the rotation corrected to first order, Kelvin-Voigt damping and the screen's bound below its threshold,
# and vertex_update with no ground, contact or impactor at the vertex), counted from the code: a multiply and
# an add count two whether or not they fuse, a division or a square root one, products with the constant
# zeros and ones of I and [d]x not at all.
STEP_FLOPS = {
    "deformation gradient": 54,       # Ds 9, Ds Dm^-1 45
    "rotation, first order": 256,     # R(q) 39, R^T F 45, a, tr S, d and the check's |E|^2 61, R (I + [d]x) and
                                      # (I - [d]x) S 72, q (1, d/2) and its norm 39
    "stress": 40,                     # sym(S) - I 21, Hooke 19
    "screen bound": 19,               # 2 sigma:sigma against the threshold squared
    "damping": 188,                   # the velocity gradient 54, R^T L 45, sym 21, beta Hooke 28, into sigma 9,
                                      # its work dt W (sigma_d + sigma_d') : eps' / 2 31
    "corner forces": 109,             # R sigma 45, -W P Dm^-T 55, corner 0's 9
    "gather": 12,                     # the four corner forces into their vertices
}
STEP_VERTEX_FLOPS = 44                # kick 18, drift 6, the contact and cohesive forces' work 20
CHAINS = 8                            # independent multiply-add chains: two pipes x 4 cycles of latency

F1 = ti.types.ndarray(ndim=1)


@ti.kernel
def triad(workers: ti.i32, repeats: ti.i32, a: F1, b: F1, c: F1, s: float):
    # Each worker sweeps its slice `repeats` times (a small working set's sweep is shorter than a launch).
    for slot in range(workers * WORKER_SLOTS):
        if slot % WORKER_SLOTS == 0:
            w = slot // WORKER_SLOTS
            n = a.shape[0]
            for _ in range(repeats):
                for i in range(w * n // workers, (w + 1) * n // workers):
                    a[i] = b[i] + s * c[i]


@ti.func
def _chains(n, b, c, lanes: ti.template()):
    acc = ti.Vector([1.0 + 1e-3 * k for k in range(CHAINS * lanes)], dt=ti.f64)
    for _ in range(n):
        acc = acc * b + c          # b and c are arguments: the recurrence cannot be folded
    return acc.sum()


@ti.kernel
def multiply_adds(n: ti.i32, workers: ti.i32, b: float, c: float, lanes: ti.template(), out: F1):
    # One worker per WORKER_SLOTS indices: Taichi hands a CPU loop out in blocks of that many.
    for slot in range(workers * WORKER_SLOTS):
        if slot % WORKER_SLOTS == 0:
            out[slot // WORKER_SLOTS] = _chains(n, b, c, lanes)


def _best_of(call, repeats: int) -> float:
    """The shortest of `repeats` timed calls [s], after one untimed; Taichi's queue drained around each."""
    call()
    ti.sync()
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        ti.sync()
        best = min(best, time.perf_counter() - start)
    return best


def triad_bandwidth(nbytes: int, threads: int) -> float:
    """Bandwidth [bytes/s] of the triad over three arrays of `nbytes` in all (STREAM's count: two reads and
    a write per element) on `threads` workers, each sweeping its slice about 2e8 bytes' worth."""
    n = max(3 * 1024, int(nbytes) // 24)
    a, b, c = (ti.ndarray(ti.f64, n) for _ in range(3))
    b.fill(1.0)
    c.fill(2.0)
    repeats = max(1, int(2e8 // (24 * n)))
    return 24.0 * n * repeats / _best_of(lambda: triad(threads, repeats, a, b, c, 3.0), repeats=5)


def multiply_add_rate(workers: int, lanes: int, iterations: int = 5_000_000) -> float:
    """f64 throughput [flop/s, a multiply-add counted as two] of CHAINS independent chains per worker,
    `lanes` wide (1: scalar), on `workers` threads."""
    out = ti.ndarray(ti.f64, workers)
    seconds = _best_of(lambda: multiply_adds(iterations, workers, 0.999999, 1e-7, lanes, out), repeats=3)
    return 2.0 * CHAINS * lanes * iterations * workers / seconds


def machine_rates(threads: int) -> dict:
    """multiply_add_rate scalar and 4 lanes wide [flop/s], on `threads` workers."""
    return {"scalar": multiply_add_rate(threads, 1), "vector": multiply_add_rate(threads, 4)}


def step_traffic(sim) -> int:
    """Bytes one substep of the step's common path moves per tet: every row it touches counted once per
    read and once per write, at the arrays' own row sizes (the positions and velocities a tet gathers
    once per vertex: its corners' other tets find them in cache)."""
    st, state = sim.stepper, sim.state
    m, t = st.tets, st.topology
    E, V = m.tet_count, t.vertex_count
    touched = [   # (array, rows, 1: read or written, 2: both)
        (t.tet, E, 1), (m.Dm_inv, E, 1), (t.tet_rest_volume, E, 1), (m.lame, E, 1), (m.damping, E, 1),
        (state.rotation, E, 2), (st.screen.threshold, E, 1), (st.damping_work, E, 2), (st.damping_stress, E, 2),
        (st.corner_force, 4 * E, 2), (t.adj_corner, 4 * E, 1),
        (state.x, V, 2), (state.v, V, 2), (t.vertex_mass, V, 1), (t.vertex_gravity, V, 1), (t.vertex_pinned, V, 1),
        (t.adj_offset, V, 1), (st.contact.contact_force, V, 2), (st.cohesive_force, V, 2), (st.ledger, V, 2)]
    return sum(A.row_bytes(a) * rows * k for a, rows, k in touched) // E
