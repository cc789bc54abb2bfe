"""Cohesive crack faces: the law, the energy they spend, and a fragmentation that converges.

Concrete (E 33 GPa, f_t 2.9 MPa, G_f 140 J/m^2) throughout: its cohesive zone (l_ch = E G_f / f_t^2 =
0.55 m) is larger than every element here, which is why the results converge (FRACTURE.md).
"""
import dataclasses

import numpy as np
import pytest

import sandbox as sb
from sandbox.fracture.cohesive import corner_dissipation, envelope, envelope_work, secant
from structured import write_box

CONCRETE = sb.materials.CONCRETE
UNDAMPED = dataclasses.replace(CONCRETE, damping=0.0)


def test_the_law_spends_g_f_once_open_and_nothing_before():
    """Per unit area: nothing on the elastic rising branch (slope k up to sigma_c), G_f = sigma_c delta_c / 2
    at delta_c and beyond, growing in between (the envelope lies above the unloading secant), and no
    secant above k (what keeps the explicit step stable)."""
    sigma_c, g_f, k = 2.9e6, 140.0, 1e12
    delta_c = 2 * g_f / sigma_c
    d = np.linspace(0.0, 1.5 * delta_c, 3001)
    spent = corner_dissipation(d, sigma_c, delta_c, k)
    assert np.all(np.abs(spent[d <= sigma_c / k]) < 1e-12 * g_f)
    assert np.all(np.diff(spent) >= -1e-9 * g_f)
    assert spent[d >= delta_c] == pytest.approx(g_f, rel=1e-12)
    assert np.all(secant(d, sigma_c, delta_c, k) <= k)
    assert envelope_work(delta_c, sigma_c, delta_c, k) == pytest.approx(g_f, rel=1e-12)
    # The envelope integrates to what envelope_work says (trapezoids, 3000 intervals: 1e-5).
    t = envelope(d, sigma_c, delta_c, k)
    assert t.max() == pytest.approx(sigma_c, rel=1e-3)
    trapezoid = np.concatenate([[0.0], np.cumsum(0.5 * (t[1:] + t[:-1]) * np.diff(d))])
    assert trapezoid == pytest.approx(envelope_work(d, sigma_c, delta_c, k), abs=1e-5 * g_f)


def notched_prism(tmp_path, cells, rate, notch_depth=0.08, seconds=1.0, material=UNDAMPED):
    """A free 1 x 0.1 x 0.1 m concrete prism with a sharp pre-crack of `notch_depth` at mid-length,
    given the expanding velocity v_x = rate x: only the ligament is stressed enough to open."""
    path = write_box(tmp_path / "prism.vtu", (1.0, 0.1, 0.1), cells, notch=(0.0, notch_depth))
    scene = sb.Scene(name="notched_prism", duration=seconds, gravity=(0.0, 0.0, 0.0))
    scene.add_body(sb.shapes.TetFile(path), material=material, elements=None,
                   velocity=lambda p: np.stack([rate * p[:, 0], 0 * p[:, 0], 0 * p[:, 0]], axis=1),
                   fracture=sb.Fracture(), debris=None)
    return scene


def test_a_notched_prism_pulled_apart_spends_g_f_per_broken_area_and_conserves_energy(tmp_path):
    """The ligament (0.1 x 0.02 m) breaks: fracture energy = G_f x broken area within 2% (faces near the
    crack that opened a little without breaking are the difference), and with damping off kinetic +
    elastic + dissipated stays constant within 1% (symplectic Euler's own error)."""
    sim = sb.Simulation(notched_prism(tmp_path, (20, 4, 10), rate=0.75))
    e0 = sim.metrics()["energy"]["balance"]
    sim.advance(0.003)
    m = sim.metrics()
    e = m["energy"]
    assert m["fragments"] == 2
    assert m["crack_area"] == pytest.approx(0.1 * 0.02, rel=0.05)
    assert e["dissipated"]["fracture"] == pytest.approx(CONCRETE.fracture_energy * m["crack_area"], rel=0.02)
    # The ledger books the cohesive forces' work; the faces' own account from their histories agrees.
    assert sim.fracture.cohesive.dissipated() == pytest.approx(e["dissipated"]["fracture"], rel=0.02)
    assert e["balance"] == pytest.approx(e0, rel=0.01)


def expanding_prism(elements, rate=20.0, seed=0, spread=0.2):
    """A free concrete prism 1 x 0.1 x 0.1 m with the expanding velocity field v_x = rate x (FRACTURE.md's
    fragmentation benchmark; Zhou & Molinari 2004 in 1D), damped as the preset, with the scenes' 20%
    Weibull spread of face strengths."""
    scene = sb.Scene(name="expanding_prism", duration=1.0, gravity=(0.0, 0.0, 0.0), seed=seed)
    scene.add_body(sb.shapes.Box(size=(1.0, 0.1, 0.1)), material=CONCRETE, elements=elements,
                   velocity=lambda p: np.stack([rate * p[:, 0], 0 * p[:, 0], 0 * p[:, 0]], axis=1),
                   fracture=sb.Fracture(strength_spread=spread), debris=None)
    return scene


def test_an_expanding_prism_breaks_alike_at_1k_and_4k_tets():
    """Strain rate 20/s (400 J of kinetic energy), after 0.5 ms: the fragments holding at least 0.5% of
    the mass (pieces below ~5 tets of the coarse mesh cannot be compared) agree within 15%, and the
    energy the cracks spent within 5%, between 1k and 4k tets (the brittle split's crack area grows as
    1/h instead: FRACTURE.md). The energy is of the order of the 1D cohesive result (3 kJ/m^2 x
    0.01 m^2 = 30 J): a band of 0.5x to 3x, since in 3D cracks also run obliquely and partly open faces
    spend energy too. Measured: 16 / 14 fragments, 40 / 41 J."""
    fragments, spent = [], []
    for elements in (1024, 4096):
        sim = sb.Simulation(expanding_prism(elements))
        sim.advance(0.0005)
        m = sim.metrics()
        share = np.array(m["fragment_masses"]) / m["total_mass"]
        fragments.append(int((share >= 0.005).sum()))
        spent.append(m["energy"]["dissipated"]["fracture"])
    assert fragments[0] >= 5
    assert fragments[1] == pytest.approx(fragments[0], rel=0.15)
    assert spent[1] == pytest.approx(spent[0], rel=0.05)
    assert 15.0 < spent[1] < 90.0


# The notched beam of the bending tests: 0.5 x 0.05 x 0.1 m, a sharp notch half the depth at midspan,
# on frictionless static rollers 0.4 m apart (r = 10 mm), 1920 tets, damping off.
BEAM = dict(cells=(20, 2, 8), length=0.5, width=0.05, depth=0.1, span=0.4, notch=0.05, radius=0.01)
BEAM_G_F_AREA = CONCRETE.fracture_energy * BEAM["width"] * (BEAM["depth"] - BEAM["notch"])


def push(t, v_max=0.02, ramp=0.005):
    """The loading's travel [m]: the speed ramps up to v_max as a half cosine over `ramp`."""
    if t < ramp:
        return v_max * (t / 2 - ramp / (2 * np.pi) * np.sin(np.pi * t / ramp))
    return v_max * (t - ramp / 2)


def bent_beam(load: str) -> sb.Simulation:
    """The beam loaded at midspan by `load`: "plate" (its top vertices within 25 mm of midspan pinned and
    pushed down by `push`) or "roller" (a frictionless, inelastic kinematic roller pushed down by it)."""
    import tempfile
    from pathlib import Path

    g = BEAM
    depth, radius = g["depth"], g["radius"]
    roller = dataclasses.replace(sb.materials.STEEL, friction=0.0,
                                 restitution=0.0 if load == "roller" else sb.materials.STEEL.restitution)
    with tempfile.TemporaryDirectory() as tmp:
        path = write_box(Path(tmp) / "beam.vtu", (g["length"], g["width"], depth), g["cells"],
                         center=(0, 0, depth / 2), notch=(0.0, g["notch"]))
        scene = sb.Scene(name="bend", duration=1.0, gravity=(0.0, 0.0, 0.0))
        held = {}
        if load == "plate":
            held = dict(pinned=lambda p: (np.abs(p[:, 0]) <= 0.025 + 1e-9) & (p[:, 2] >= depth - 1e-9),
                        support_motion=lambda t: (0.0, 0.0, -push(t)))
        scene.add_body(sb.shapes.TetFile(path), material=UNDAMPED, elements=None,
                       fracture=sb.Fracture(strength_spread=0.05), debris=None, **held)
        for x in (-g["span"] / 2, g["span"] / 2):
            scene.add_impactor(sb.shapes.Cylinder(radius=radius, height=0.1, axis="y"), material=roller,
                               kinematic=True, path=lambda t, x=x: (x, 0.0, -radius))
        if load == "roller":
            scene.add_impactor(sb.shapes.Cylinder(radius=radius, height=0.1, axis="y"), material=roller,
                               kinematic=True, path=lambda t: (0.0, 0.0, depth + radius - push(t)))
        return sb.Simulation(scene)


def energies(sim, step: float, count: int) -> list[dict]:
    """The energy ledger (metrics()["energy"]) at step, 2 step, ... count x step [s]."""
    out = []
    for k in range(1, count + 1):
        sim.advance_to(step * k)
        out.append(sim.metrics()["energy"])
    return out


def test_a_slowly_bent_notched_beam_stays_stable_and_its_faces_only_spend():
    """The notched beam bent by a rigid plate (its pinned top vertices) pushed down at up to 20 mm/s.
    Its faces sit at small openings for thousands of substeps, where the purely extrinsic law's tangent
    stiffness T / delta is unbounded: that once pumped the kinetic energy up a thousandfold within 10 ms.
    Now the kinetic energy stays below a fifth of G_f x ligament (the quasi-static run's ringing:
    measured 0.09 of it), the energy the faces spent never falls (at most by 1% of G_f x ligament, the
    integrator's error), it agrees with their own account from the histories within 10% (measured 6%:
    a face whose stiffness was lowered after it opened, as its vertices split, has its account redrawn
    on the new law), and the crack runs up the ligament."""
    sim = bent_beam("plate")
    ledger = energies(sim, 0.002, 12)
    spent = [0.0] + [e["dissipated"]["fracture"] for e in ledger]
    kinetic = [e["kinetic"] for e in ledger]
    m = sim.metrics()
    assert max(kinetic) < 0.2 * BEAM_G_F_AREA
    assert np.all(np.diff(spent) > -0.01 * BEAM_G_F_AREA)
    assert spent[-1] > 0.5 * BEAM_G_F_AREA
    assert sim.fracture.cohesive.dissipated() == pytest.approx(spent[-1], rel=0.10)
    assert m["crack_area"] > 0.1 * BEAM["width"] * (BEAM["depth"] - BEAM["notch"])
    print("kinetic", max(kinetic), "spent", spent[-1], "of G_f A", BEAM_G_F_AREA, "crack", m["crack_area"])


def test_a_notched_beam_bent_by_a_roller_to_failure_books_the_roller_s_work():
    """The notched beam loaded as in a three-point bend test, by a kinematic roller (r = 10 mm,
    frictionless, inelastic) pushed down at up to 20 mm/s, until it has broken through (40 ms,
    0.75 mm). The roller's work W is all booked: held + dissipated stays within 5% of W (measured 3.2%;
    the faces' work taken at the kicked velocity of the vertices the roller held read -1 J). The load,
    dW / dd, has fallen below 5% of its peak. The work of fracture W / (G_f x ligament) lies in [1, 2]
    (measured 1.60; 1.44 at 4320 and 1.22 at 18000 tets: the faces under the roller break around its
    compression zone too; RILEM's 10% is not met yet, see README)."""
    sim = bent_beam("roller")
    ledger = energies(sim, 0.0005, 80)
    e = ledger[-1]
    work = [0.0] + [x["work"]["impactors"] for x in ledger]
    loads = [(work[k] - work[k - 1]) / (push(0.0005 * k) - push(0.0005 * (k - 1))) for k in range(1, 81)]
    w = work[-1]
    assert abs(e["balance"]) < 0.05 * w
    assert max(loads[-4:]) < 0.05 * max(loads)
    assert 1.0 < w / BEAM_G_F_AREA < 2.0
    print("W / G_f A", w / BEAM_G_F_AREA, "peak load", max(loads), "balance", e["balance"])


def test_the_closing_penalty_fades_in_so_a_returning_corner_gets_no_kick(cpu):
    """A fully softened face (every corner past delta_c: no cohesive traction left) whose corner 1 sits
    7 mm into the other side, torn sideways beyond the penalty's reach, is drawn back inside it: the
    step's force on it is the gradient of the penalty's potential k A d_n^2 w / 2, which rises from
    zero at the reach (w = (1 - |d|^2 / r^2)^2), so the work it does along the way is the potential's
    change (within 2%: the face's normal turns a little as the corner moves, which the force leaves
    out) and no substep meets a jump. Before, the penalty switched on at full strength at the reach:
    6.6 kJ into a dropped beam in one substep."""
    from sandbox.fem import arrays as A
    from sandbox.fem import interface, kernels

    area3, k = 1.8e-3, 1.5e11
    reach2 = interface.REACH ** 2 * 6.0 * area3
    a = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]])

    def positions(s):
        """Side 1 as side 0, corner 1 moved 7 mm down (into side 0) and s x reach sideways."""
        b = a.copy()
        b[1] += [0.0, s * np.sqrt(reach2), -0.007]
        return np.concatenate([a, b])

    def energy(x):
        m = 0.5 * (x[:3] + x[3:])
        n = np.cross(m[1] - m[0], m[2] - m[0])
        n /= np.linalg.norm(n)
        d = x[3:] - x[:3]
        dn = np.minimum(d @ n, 0.0)
        w = np.maximum(1.0 - np.sum(d * d, axis=1) / reach2, 0.0) ** 2
        return float(np.sum(0.5 * k * area3 * dn * dn * w))

    from sandbox.fracture.cohesive import ivec6

    x_nd = A.new(A.vec3, 6)
    vertex = A.from_numpy(ivec6, np.arange(6, dtype=np.int32)[None])
    delta_c = 1e-4
    param = A.from_numpy(A.vec4, np.array([[area3, 3e6, delta_c, k]]))
    history = A.from_numpy(A.vec4, np.array([[1.0, 1.0, 1.0, 1.0]]))       # all corners far past delta_c
    force = A.new(A.vec3, 6, fill=0.0)
    flag = A.from_numpy(A.ti.i32, np.zeros(1, dtype=np.int32))

    def corner_force(x):
        x_nd.from_numpy(x)
        force.fill(0.0)
        kernels.compute_cohesive_forces(True, 1, x_nd, vertex, param, history, force, flag)
        return A.read(force)[4]

    path = np.linspace(1.3, 0.3, 401)
    work, forces = 0.0, []
    for s0, s1 in zip(path[:-1], path[1:]):
        x0, x1 = positions(s0), positions(s1)
        f = 0.5 * (corner_force(x0) + corner_force(x1))
        work += float(f @ (x1[4] - x0[4]))
        forces.append(np.linalg.norm(corner_force(x1)))
    assert energy(positions(0.3)) > 1e3                   # the potential at the end: kJ
    assert -work == pytest.approx(energy(positions(0.3)) - energy(positions(1.3)), rel=0.02)
    assert np.max(np.diff(forces)) < 0.02 * np.max(forces)   # no jump from one step to the next
