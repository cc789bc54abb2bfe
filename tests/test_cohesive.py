"""Cohesive crack faces: the law, the energy they spend, and a fragmentation that converges.

Concrete (E 33 GPa, f_t 2.9 MPa, G_f 140 J/m^2) throughout: its cohesive zone (l_ch = E G_f / f_t^2 =
0.55 m) is larger than every element here, which is why the results converge (FRACTURE.md).
"""
import dataclasses

import numpy as np
import pytest

import sandbox as sb
from sandbox.fracture.cohesive import corner_dissipation, envelope_work, secant
from structured import write_box

CONCRETE = sb.materials.CONCRETE
UNDAMPED = dataclasses.replace(CONCRETE, damping=0.0)


def test_the_law_spends_g_f_once_open_and_nothing_before():
    """Per unit area: 0 at no opening, G_f = sigma_c delta_c / 2 at delta_c and beyond, growing in
    between (the envelope lies above the unloading secant), and the secant never above the cap."""
    sigma_c, g_f, k = 2.9e6, 140.0, 1e12
    delta_c = 2 * g_f / sigma_c
    d = np.linspace(0.0, 1.5 * delta_c, 301)
    spent = corner_dissipation(d, sigma_c, delta_c, k)
    assert spent[0] == 0.0
    assert np.all(np.diff(spent) >= -1e-9 * g_f)
    assert spent[d >= delta_c] == pytest.approx(g_f, rel=1e-12)
    assert np.all(secant(d, sigma_c, delta_c, k) <= k)
    assert envelope_work(delta_c, sigma_c, delta_c) == pytest.approx(g_f, rel=1e-12)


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
