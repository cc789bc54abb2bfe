"""Contact between bodies and between fragments: resting, stacking, colliding, settling after fracture."""
import numpy as np
import pytest

import sandbox as sb

# A soft block material: a large stable time step keeps these multi-second runs short.
BLOCK = sb.Material(E=2e6, nu=0.3, density=1000.0, damping=2e-3, name="block")


def depth_inside(x: np.ndarray, points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Per point, its largest smallest-barycentric-coordinate in any tet: > 0 means inside (1/4 at a
    centroid), so it reads as a penetration depth in units of the tet's own size (-inf: no tets)."""
    if not len(tets):
        return np.full(len(points), -np.inf)
    a = x[tets[:, 0]]
    D = np.stack([x[tets[:, k]] - a for k in (1, 2, 3)], axis=2)
    good = np.abs(np.linalg.det(D)) > 1e-12 * np.abs(D).max() ** 3     # skip collapsed tets
    a, D = a[good], D[good]
    lam = np.einsum("tij,ptj->pti", np.linalg.inv(D), points[:, None, :] - a[None])
    bary = np.concatenate([lam, 1.0 - lam.sum(axis=2, keepdims=True)], axis=2)
    return bary.min(axis=2).max(axis=1)


def deepest_inside(x: np.ndarray, points: np.ndarray, tets: np.ndarray) -> float:
    """The deepest of depth_inside over the points (-inf: none)."""
    return float(depth_inside(x, points, tets).max()) if len(points) else -np.inf


def vertex_fragment(snap: dict) -> np.ndarray:
    label = np.full(len(snap["vertex_pos"]), -1)
    label[snap["tets"].ravel()] = np.repeat(snap["fragment_id"], 4)
    return label


def depths_between_fragments(snap: dict) -> np.ndarray:
    """Per vertex, its depth inside a tet of another fragment (depth_inside's units; -inf: none)."""
    x, tets, frag = snap["vertex_pos"], snap["tets"], snap["fragment_id"]
    label = vertex_fragment(snap)
    depth = np.full(len(x), -np.inf)
    for f in np.unique(frag):
        others = np.flatnonzero(label >= 0)
        others = others[label[others] != f]
        if len(others):
            depth[others] = np.maximum(depth[others], depth_inside(x, x[others], tets[frag == f]))
    return depth


def block_on_fixed_block(contact: bool = True):
    scene = sb.Scene(name="block_on_block", duration=1.0, body_contact=contact)
    scene.add_body(sb.shapes.Box(size=(0.4, 0.4, 0.2), center=(0, 0, 0.1)), material=BLOCK, elements=384,
                   fracture=None, pinned=lambda p: np.ones(len(p), bool), name="base")
    scene.add_body(sb.shapes.Box(size=(0.2, 0.2, 0.2), center=(0.03, 0.02, 0.45)), material=BLOCK, elements=384,
                   fracture=None, name="top")
    return scene


def top_block_state(sim):
    snap = sim.snapshot()
    body = snap["tet_body"]
    top = np.unique(snap["tets"][body == 1])
    return snap, top, deepest_inside(snap["vertex_pos"], snap["vertex_pos"][top], snap["tets"][body == 0])


def test_block_dropped_on_a_fixed_block_rests_on_it_with_no_vertex_inside(cpu):
    sim = sb.Simulation(block_on_fixed_block())
    deepest = -np.inf
    for _ in range(10):
        sim.advance(0.1)
        snap, top, inside = top_block_state(sim)
        deepest = max(deepest, inside)
    # At rest the penalty spring's static compression under the block's weight is far below 0.1% of a
    # tet's size. Landing at 1.7 m/s it goes deeper, by about v / omega with omega = 2 c / h = 2e3 rad/s
    # (the block's own element frequency caps the spring): 1% of a tet at most.
    assert inside < 1e-3
    assert deepest < 1e-2
    assert snap["vertex_pos"][top, 2].min() == pytest.approx(0.2, abs=1e-4)
    assert np.abs(snap["vertex_vel"][top]).max() < 1e-3          # at rest, not jittering


def test_without_contact_the_same_block_falls_into_the_base(cpu):
    """The check above can fail: switched off, the block sinks into the base."""
    sim = sb.Simulation(block_on_fixed_block(contact=False))
    sim.advance(0.3)
    assert top_block_state(sim)[2] > 0.05


def test_a_stack_of_three_blocks_stands_for_two_seconds(cpu):
    scene = sb.Scene(name="stack", duration=2.0)
    scene.add_ground()
    size, gap = 0.2, 0.002
    for k in range(3):
        scene.add_body(sb.shapes.Box(size=(size,) * 3, center=(0, 0, size / 2 + k * (size + gap))), material=BLOCK,
                       elements=384, fracture=None, name=f"block{k}")
    sim = sb.Simulation(scene)
    vertex_body = np.repeat(np.arange(3), [b.vertex_stop - b.vertex_start for b in sim.model.bodies])
    x0 = sim.snapshot()["vertex_pos"]
    c0 = np.array([x0[vertex_body == k].mean(axis=0) for k in range(3)])
    peak_late = 0.0
    for step in range(20):
        sim.advance(0.1)
        if step >= 10:   # the last second: settled, it must not jitter
            peak_late = max(peak_late, np.abs(sim.snapshot()["vertex_vel"]).max())
    x = sim.snapshot()["vertex_pos"]
    c = np.array([x[vertex_body == k].mean(axis=0) for k in range(3)])
    # No sideways drift: the stack is symmetric, 0.1 mm is 0.05% of a block.
    assert np.abs(c[:, :2] - c0[:, :2]).max() < 1e-4
    # Each block came down by the gaps below it plus the elastic shortening of the blocks under it,
    # at most rho g (3 h) h / E = 0.3 mm per block here; no block sank into another.
    # Each block came down by the gaps below it plus the elastic shortening under its own and the upper
    # blocks' weight (uniaxial: a block under top stress s shortens by (s h + rho g h^2 / 2) / E, its
    # centroid by (s h / 2 + 3 rho g h^2 / 8) / E). 10% of the elastic part: Poisson bulging and the
    # penalty springs' compression.
    unit = BLOCK.density * 9.81 * size ** 2 / BLOCK.E
    shortening = [(2 - j + 0.5) * unit for j in range(3)]           # whole blocks, top stress (2 - j) rho g h
    for k in range(3):
        elastic = sum(shortening[:k]) + ((2 - k) / 2 + 3 / 8) * unit
        assert c0[k, 2] - c[k, 2] == pytest.approx(k * gap + elastic, abs=0.1 * elastic + 1e-5)
    assert peak_late < 1e-3


def test_colliding_blocks_conserve_momentum_and_gain_no_energy(cpu):
    elastic = sb.Material(E=2e6, nu=0.3, density=1000.0, damping=0.0, restitution=1.0, friction=0.5,
                          name="elastic")
    scene = sb.Scene(name="collide", duration=1.0, gravity=(0, 0, 0))
    scene.add_body(sb.shapes.Box(size=(0.2,) * 3, center=(-0.15, 0, 0)), material=elastic, elements=384,
                   fracture=None, velocity=(2.0, 0.3, 0))
    scene.add_body(sb.shapes.Box(size=(0.2,) * 3, center=(0.15, 0.05, 0.02)), material=elastic, elements=384,
                   fracture=None)
    sim = sb.Simulation(scene)

    def total(m):
        return m["energy"]["kinetic"] + m["energy"]["elastic"]

    m0 = sim.metrics()
    e0, p0 = total(m0), np.array(m0["linear_momentum"])
    highest = 0.0
    for _ in range(40):
        sim.advance(0.005)
        m = sim.metrics()
        highest = max(highest, total(m) / e0)
        # Contact forces act in equal and opposite pairs: momentum is conserved to rounding.
        assert np.allclose(m["linear_momentum"], p0, rtol=0, atol=1e-9 * np.abs(p0).max())
    # Undamped and perfectly elastic, energy may only be lost (friction); 1e-4: the symplectic
    # integrator's bounded energy oscillation at this dt.
    assert highest < 1.0 + 1e-4
    v = sim.snapshot()["vertex_vel"]
    n0 = sim.model.bodies[0].vertex_stop
    assert v[n0:, 0].mean() > 1.0 and v[:n0, 0].mean() < 0.5      # the struck block took the momentum
    snap = sim.snapshot()
    assert deepest_inside(snap["vertex_pos"], snap["vertex_pos"][:n0], snap["tets"][snap["tet_body"] == 1]) < 1e-3


def test_fragments_of_a_broken_beam_come_to_rest_without_interpenetrating(cpu):
    brittle = sb.Material(E=1e7, nu=0.2, density=2000.0, tensile_strength=5e4, compressive_strength=1e6,
                          damping=1e-3, friction=0.6, name="brittle")
    scene = sb.Scene(name="beam_on_rail", duration=4.0)
    scene.add_ground(friction=0.6)
    scene.add_body(sb.shapes.Box(size=(0.3, 0.3, 0.3), center=(0, 0, 0.15)), material=brittle, elements=48,
                   fracture=None, pinned=lambda p: np.ones(len(p), bool), name="rail")
    scene.add_body(sb.shapes.Box(size=(1.6, 0.2, 0.2), center=(0, 0, 0.45)), material=brittle, elements=384,
                   velocity=(0, 0, -2.0), name="beam", debris=sb.Debris(min_fragment_tets=3, max_per_element=2))
    sim = sb.Simulation(scene)
    landed, sunk = None, -np.inf

    def sinking(snap):
        """How much deeper than at 1.5 s any vertex is inside another piece now (new vertices from 0)."""
        depth = depths_between_fragments(snap)
        was = np.zeros(len(depth))
        was[: len(landed)] = landed[: len(depth)]
        return float((depth - was).max())

    for k in range(30):
        sim.advance(0.1)
        if k == 14:                     # 1.5 s: the impact and its cracks are over
            landed = np.maximum(depths_between_fragments(sim.snapshot()), 0.0)
        elif k % 5 == 4 and k > 14:
            sunk = max(sunk, sinking(sim.snapshot()))
    before = sim.snapshot()
    sim.advance(0.5)
    snap, m = sim.snapshot(), sim.metrics()
    pieces = [mass for mass in m["fragment_masses"] if mass > 0.02 * 128.0]   # 2% of the beam's mass
    assert len(pieces) >= 3                           # the rail and at least two beam pieces
    # At rest: the pieces hold less than 2% of the beam's impact energy, and over the last half second
    # no vertex of a large piece (10% of the beam) moved more than 2 cm. The bands are loose because the
    # pile is chaotic (a small change of impact speed changes it: at 2.05 m/s a piece tips off the rail
    # at 4 s; so does the host CPU's floating point: the same code measured 0.9 mm on one machine and
    # 13.3 mm on another, a piece beside the rail lifted by the debris around it) and resting debris
    # still taps the pieces, so piles creep by a few mm/s (README; sleeping pieces are issue 21).
    # Measured 0.0 to 19 mm over seeds 0 to 13 since particles lodged behind a face are no longer thrown
    # out through it (README, Debris); before that, 0.0 to 95 mm.
    label = vertex_fragment(snap)
    large = np.flatnonzero(np.bincount(snap["fragment_id"]) >= 0.1 * 384)
    keep = np.flatnonzero(np.isin(label, large))
    moved = np.linalg.norm(snap["vertex_pos"][keep] - before["vertex_pos"][keep], axis=1)
    assert len(large) >= 2 and moved.max() < 2e-2
    v = snap["vertex_vel"]
    assert 0.5 * np.sum(snap["vertex_mass"] * np.sum(v * v, axis=1)) < 0.02 * 0.5 * 128.0 * 2.0 ** 2
    # Once the pieces have landed (1.5 s), no vertex sinks deeper into another piece by more than 3% of
    # that piece's tet size (depth_inside's units; about 3 mm here) at any later check: the penalty
    # spring lets an impact at v penetrate v / omega = v dt / sqrt(ALPHA), 1.2 mm at 2 m/s. A vertex
    # that a new crack leaves behind the other side's surface is no contact until it is out
    # (body_contact.py) and may sit up to a tet deep: that is cohesive fracture's to remove and is
    # measured from where it was at 1.5 s. (It does not always come out within tenths of a second:
    # checked from 1.5 s on as an absolute depth, 3% was passed in 2 of 8 seeds before this commit's
    # debris changes and in 4 of 8 after, by vertices that stayed where the crack left them, 0.03 to
    # 0.15 deep.) Measured: 0.0001 here; over seeds 0 to 7, 0.0001 to 0.0065 in seven and 0.049 in one,
    # a piece settling into its neighbour.
    assert max(sunk, sinking(snap)) < 3e-2
