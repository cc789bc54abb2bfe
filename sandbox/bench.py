"""Benchmarks behind `sandbox bench`: throughput of the explicit step, per launch policy.

Each size is measured with both launch policies in the same run, so the figures compare against a
baseline taken on the same machine at the same time.
"""
from __future__ import annotations

import json
import platform
import time
from pathlib import Path

DEFAULT_ELEMENTS = (1024, 4096, 16384, 65536)
IMPLICIT_UP_TO = 16384      # the implicit step is measured at the sizes asked up to this (65k: seconds a step)


# The turning wall's spin [rad/s]: every tet's rotation moves by 1.4e-5 to 5.5e-5 rad a substep (65k to 1k
# tets), ten to a hundred times the ringing wall's, most of it still taken to first order (kernels.STEP_FIRST_ORDER).
TURNING = 5.0


def _wall_scene(elements: int, fracture="default", turning: bool = False):
    from . import materials, shapes
    from .fracture import Fracture
    from .scene import Scene

    scene = Scene(name="bench_wall", duration=1.0)
    box = shapes.Box(size=(2.0, 0.25, 1.5), center=(0.0, 0.0, 0.75))
    fracture = Fracture() if fracture == "default" else fracture
    if turning:
        scene.add_body(box, material=materials.CONCRETE, elements=elements, angular_velocity=(0.0, 0.0, TURNING),
                       fracture=fracture)
        return scene
    scene.add_ground()
    scene.add_body(box, material=materials.CONCRETE, elements=elements, pinned=lambda p: p[:, 2] < 1e-6,
                   velocity=(0.0, 0.1, 0.0), fracture=fracture)
    return scene


def bench_fracture(elements: int = 16384, arch: str = "cpu", seconds: float = 1.0) -> dict:
    """Fracture cost: the screen inside the step (breakable vs unbreakable wall, same run), a full
    detection pass, and one split pass on a wall made weak enough that many nodes fail at once."""
    import numpy as np
    import taichi as ti

    from .fracture import Fracture, FractureModel
    from .simulation import Simulation

    breakable = bench_step(elements, "auto", arch, seconds)
    sim = Simulation(_wall_scene(elements, fracture=None), arch=arch)
    wall, steps = _time_steps(sim, seconds)
    plain = 1e3 * wall / steps
    sim = Simulation(_wall_scene(elements), arch=arch)
    sim.stepper.step(sim.state, 50)
    sim.fracture.detect()
    ti.sync()
    start, n = time.perf_counter(), 0
    while time.perf_counter() - start < seconds / 2 or n < 3:
        sim.fracture.detect()
        n += 1
    ti.sync()
    detect_ms = 1e3 * (time.perf_counter() - start) / n
    # Weak brittle wall: the top 10% of the nodes by stress fail in the first pass. The first wall
    # compiles the kernels a pass needs (debris upload, energies); the next three are timed (the median
    # is the figure: one pass is a few tens of ms, where this shared machine's noise is several).
    split_ms = []
    for attempt in range(4):
        weak = Simulation(_wall_scene(elements, fracture=Fracture(model=FractureModel.BRITTLE)), arch=arch)
        weak.stepper.step(weak.state, 50)
        weak.fracture.detect()
        severity, _ = weak.fracture.severities()
        weak.model.tet_strength[:] = np.quantile(severity[severity > 0], 0.9) * 2.9e6
        weak.fracture._refresh()
        ti.sync()
        start = time.perf_counter()
        created = weak.fracture.process(weak.time)
        ti.sync()
        split_ms.append(1e3 * (time.perf_counter() - start))
    return {"elements": breakable["elements"], "step_ms": breakable["ms_per_step"],
            "step_unbreakable_ms": plain, "screen_overhead": breakable["ms_per_step"] / plain - 1.0,
            "detect_ms": detect_ms, "detect_fraction_of_step": detect_ms / breakable["ms_per_step"],
            "split_pass_ms": float(np.median(split_ms[1:])), "split_pass_runs_ms": split_ms[1:],
            "split_pass_new_vertices": created}


def bench_cohesive(elements: int = 16384, arch: str = "cpu", seconds: float = 1.0, share: float = 0.01) -> dict:
    """The cohesive faces' cost: the same wall stepped with no active face and with `share` of its
    candidate faces active (activated and split as a fracture pass would), timed alternately."""
    import numpy as np

    from .fracture.cohesive import ACTIVE
    from .simulation import Simulation

    sim = Simulation(_wall_scene(elements), arch=arch)
    plain = _time_steps(sim, seconds / 2)
    co, topo = sim.fracture.cohesive, sim.topology
    faces = np.random.default_rng(0).choice(len(co.tet0), size=max(1, int(share * len(co.tet0))), replace=False)
    faces = np.sort(faces)
    co.state[faces] = ACTIVE
    tet_label = np.zeros(topo.tet_count, dtype=np.int64)
    co.sync(faces, topo.tets, topo.origin, topo.alive, tet_label, topo.mass, sim.dt)
    sim.fracture.screen.set(np.full(topo.tet_count, np.inf))        # time the forces, not passes
    with_faces = _time_steps(sim, seconds / 2)
    plain_ms, faces_ms = 1e3 * plain[0] / plain[1], 1e3 * with_faces[0] / with_faces[1]
    return {"elements": sim.model.tet_count, "candidate_faces": len(co.tet0), "active_faces": co.count,
            "step_ms": plain_ms, "step_active_ms": faces_ms, "overhead": faces_ms / plain_ms - 1.0}


def _time_steps(sim, seconds: float) -> tuple[float, int]:
    """Wall seconds and substeps of stepping `sim` for about `seconds` (fracture passes included)."""
    import taichi as ti

    sim._step(4)   # compile and warm up, the fracture detection kernel included
    sim.fracture.detect()
    sim.fracture.screen.clear()
    ti.sync()
    steps, start, batch = 0, time.perf_counter(), 8
    while time.perf_counter() - start < seconds:
        steps += sim._step(batch)
        ti.sync()
        batch = min(batch * 2, 4096)
    return time.perf_counter() - start, steps


def previous_dt(model) -> float:
    """The substep the rule before the element bound gave (fem/frequency.py): 0.5 x the Kelvin-Voigt
    limit per tet at omega = 2 c / h_min (h_min its smallest altitude), for the benchmark's before /
    after (the wall has no slivers, so no relaxed damping)."""
    from .fem.model import kelvin_voigt_limit
    from .simulation import substep

    omega = 2.0 * model.tet_wave_speed / model.tet_altitude
    return substep(0.5 * float(kelvin_voigt_limit(omega, model.tet_beta).min()))


def bench_step(elements: int, policy: str, arch: str, seconds: float = 1.0, turning: bool = False) -> dict:
    """Time the explicit step on a concrete wall of about `elements` tets: pinned at its base and ringing
    (its tets' rotations move by 1e-7 to 4e-6 rad a substep), or free and `turning` at TURNING."""
    from .floor import step_traffic
    from .simulation import Simulation

    sim = Simulation(_wall_scene(elements, turning=turning), arch=arch, policy=policy)
    wall, steps = _time_steps(sim, seconds)
    return {
        "elements": sim.model.tet_count,
        "vertices": sim.model.vertex_count,
        "policy": sim.stepper.policy,
        "motion": "turning" if turning else "ringing",
        "workers": sim.stepper.workers if sim.stepper.policy != "parallel" else None,
        "dt": sim.dt,
        "dt_before": previous_dt(sim.model),
        "substeps_per_simulated_s": 1.0 / sim.dt,
        "steps": steps,
        "ms_per_step": 1e3 * wall / steps,
        "million_element_steps_per_s": sim.model.tet_count * steps / wall / 1e6,
        "realtime_factor": sim.dt * steps / wall,
        "bytes_per_element_step": step_traffic(sim),   # floor.step_traffic
    }


class NumpyReference:
    """The same model's explicit step in plain NumPy (vectorised over tets): corotated Hooke stress with the
    rotation of an SVD polar decomposition, relaxed stiffness damping, lumped masses, symplectic Euler,
    pinned vertices held. No ground, contact or fracture: the element work only, what a user writing
    the step in NumPy would get. `sandbox bench` times it beside the Taichi step on the same mesh, and
    tests/test_fem_single_tet.py checks its forces against the step's."""

    def __init__(self, model):
        import numpy as np

        self.tets = model.tets
        self.Dm_inv = model.tet_Dm_inv
        self.volume = model.tet_rest_volume
        self.lam, self.mu = model.tet_lame[:, 0], model.tet_lame[:, 1]
        self.beta = model.tet_beta
        self.tau = model.relaxation_times()
        self.mass = model.vertex_mass
        self.gravity = np.asarray(model.gravity, dtype=np.float64)
        self.free = ~np.asarray(model.vertex_pinned, dtype=bool)
        self.damping_stress = np.zeros((len(model.tets), 3, 3))

    def forces(self, x, v, dt, store=False):
        """Elastic + damping force per vertex (V, 3) [N] over a substep dt [s] (`store`: keep the damping
        stress for the next, as the step does)."""
        import numpy as np

        t = self.tets
        F = np.einsum("eij,ejk->eik", np.stack([x[t[:, j]] - x[t[:, 0]] for j in (1, 2, 3)], axis=2), self.Dm_inv)
        U, _, Vt = np.linalg.svd(F)
        flip = np.linalg.det(U) * np.linalg.det(Vt) < 0.0
        U[flip, :, 2] *= -1.0
        R = U @ Vt
        S = np.swapaxes(R, 1, 2) @ F
        eye = np.eye(3)
        eps = 0.5 * (S + np.swapaxes(S, 1, 2)) - eye
        L = np.einsum("eij,ejk->eik", np.stack([v[t[:, j]] - v[t[:, 0]] for j in (1, 2, 3)], axis=2), self.Dm_inv)
        rate = np.swapaxes(R, 1, 2) @ L

        def hooke(e):
            return (self.lam * np.trace(e, axis1=1, axis2=2))[:, None, None] * eye + 2.0 * self.mu[:, None, None] * e

        sigma = hooke(eps)
        damped = self.beta > 0.0
        if damped.any():
            # Kelvin-Voigt, or relaxed over tau where tau > 0 (fem/model.py: relaxation_times), exactly over dt.
            keep = np.exp(-dt / np.where(self.tau > 0.0, self.tau, 1e-300))[:, None, None]
            target = self.beta[:, None, None] * hooke(0.5 * (rate + np.swapaxes(rate, 1, 2)))
            damping = np.where(damped[:, None, None], keep * self.damping_stress + (1.0 - keep) * target, 0.0)
            sigma = sigma + damping
            if store:
                self.damping_stress = damping
        H = -self.volume[:, None, None] * (R @ sigma) @ np.swapaxes(self.Dm_inv, 1, 2)
        corner = np.concatenate([-H.sum(axis=2), H[:, :, 0], H[:, :, 1], H[:, :, 2]])   # (4E, 3)
        index = t.T.ravel()
        return np.stack([np.bincount(index, weights=corner[:, k], minlength=len(x)) for k in range(3)], axis=1)

    def step(self, x, v, dt):
        f = self.forces(x, v, dt, store=True)
        v = v + dt * (f / self.mass[:, None] + self.gravity)
        v[~self.free] = 0.0
        return x + dt * v, v


def bench_numpy_reference(elements: int, seconds: float = 1.0) -> dict:
    """Time NumpyReference on the benchmark wall of about `elements` tets."""
    import numpy as np

    from .fem.model import Model

    model = Model.build(_wall_scene(elements))
    ref = NumpyReference(model)
    state = [model.rest_pos.copy(), np.zeros_like(model.rest_pos)]

    def step():
        state[:] = ref.step(*state, 1e-6)

    wall, steps = _repeat(step, seconds)
    return {"elements": model.tet_count, "steps": steps, "ms_per_step": 1e3 * wall / steps,
            "million_element_steps_per_s": model.tet_count * steps / wall / 1e6}


def bench_floor(row: dict, threads: int, rates: dict) -> dict:
    """The step's floor on this machine for a bench_step `row` run on `threads`: its bytes and flops per
    element-step against the triad's bandwidth at the step's working set and the multiply-add rates
    (`rates`: floor.machine_rates on as many threads), and the step's time as a multiple of each."""
    from . import floor

    E, nbytes = row["elements"], row["bytes_per_element_step"]
    flops = sum(floor.STEP_FLOPS.values()) + floor.STEP_VERTEX_FLOPS * row["vertices"] / E
    step_ns = 1e3 / row["million_element_steps_per_s"]
    bandwidth = floor.triad_bandwidth(nbytes * E, threads)
    memory_ns = 1e9 * nbytes / bandwidth
    scalar_ns = 1e9 * flops / rates["scalar"]
    vector_ns = 1e9 * flops / rates["vector"]
    return {"elements": E, "policy": row["policy"], "threads": threads, "bytes_per_element_step": nbytes,
            "flops_per_element_step": flops, "working_set_bytes": nbytes * E, "bandwidth_gb_s": bandwidth / 1e9,
            "memory_floor_ns": memory_ns, "scalar_gflop_s": rates["scalar"] / 1e9,
            "vector_gflop_s": rates["vector"] / 1e9, "scalar_floor_ns": scalar_ns, "vector_floor_ns": vector_ns,
            "step_ns": step_ns, "step_gflop_s": flops / step_ns,
            "times_scalar_floor": step_ns / max(memory_ns, scalar_ns),
            "times_machine_floor": step_ns / max(memory_ns, vector_ns)}


def _repeat(call, seconds: float, warm_up: int = 1, at_least: int = 3) -> tuple[float, int]:
    """Wall seconds and count of calling `call()` for about `seconds` (at least `at_least` times), after
    `warm_up` untimed calls; Taichi's queue is drained before and after."""
    import taichi as ti

    from . import interrupt

    for _ in range(warm_up):
        call()
    ti.sync()
    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or count < at_least:
        interrupt.check()
        call()
        count += 1
    ti.sync()
    return time.perf_counter() - start, count


def bench_implicit(elements: int, arch: str = "cpu", steps: int = 4) -> dict:
    """The implicit step (backward Euler at 1/120 s) on the concrete wall: ms per step, CG iterations,
    simulated seconds per wall second, beside the explicit step's (same wall, same run)."""
    import taichi as ti

    from .fracture import Fracture, FractureModel
    from .simulation import Simulation

    # Brittle, as first measured (the implicit step did not carry cohesive faces then): a wall at rest
    # activates none, so its cost is the same either way.
    sim = Simulation(_wall_scene(elements, fracture=Fracture(model=FractureModel.BRITTLE)), arch=arch,
                     integrator="implicit")
    sim._step(1)        # compile, warm up
    ti.sync()
    start, its = time.perf_counter(), sim.stepper.iterations_total
    sim._step(steps)
    ti.sync()
    wall = time.perf_counter() - start
    return {"elements": sim.model.tet_count, "dt": sim.dt, "steps": steps, "ms_per_step": 1e3 * wall / steps,
            "cg_iterations_per_step": (sim.stepper.iterations_total - its) / steps,
            "realtime_factor": sim.dt * steps / wall}


def bench_particles(count: int = 100_000, seconds: float = 1.0) -> dict:
    """One debris step (gravity, the particle hash, particle collisions, the ground) for `count` particles
    of 5 mm radius in a loose block (12 mm apart, jittered) above the ground, moving at random."""
    import numpy as np

    from .debris.system import ParticleSystem
    from .scene import Ground

    rng = np.random.default_rng(0)
    ps = ParticleSystem(count, 1)
    side = int(np.ceil(count ** (1 / 3)))
    grid = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)[:count] * 0.012
    ps.add(grid + 0.01 + 0.001 * rng.random((count, 3)), 0.1 * rng.normal(size=(count, 3)), np.full(count, 0.005),
           np.full(count, 1e-3), np.ones((count, 3)))
    ground = Ground()
    wall, steps = _repeat(lambda: ps.step(1e-4, (0.0, 0.0, -9.81), ground, False), seconds, warm_up=3)
    return {"particles": count, "steps": steps, "ms_per_step": 1e3 * wall / steps}


def _stack_scene(elements: int, contact: bool):
    """Two concrete blocks of elements / 2 tets each, the upper resting on the lower (on the ground)."""
    from . import materials, shapes
    from .scene import Scene

    scene = Scene(name="bench_contact", duration=1.0, body_contact=contact)
    scene.add_ground()
    for k in range(2):
        scene.add_body(shapes.Box(size=(1.0, 1.0, 0.5), center=(0.0, 0.0, 0.25 + 0.5 * k)),
                       material=materials.CONCRETE, elements=elements // 2, fracture=None, name=f"block{k}")
    return scene


def bench_contact(elements: int = 16384, arch: str = "cpu", seconds: float = 1.0) -> dict:
    """Cost of body-body contact: two stacked blocks stepped with contact on and off (same run), and
    the broad-phase rebuild of the pair lists on its own."""
    import taichi as ti

    from .simulation import Simulation

    timing = {}
    for contact in (False, True):
        sim = Simulation(_stack_scene(elements, contact), arch=arch)
        sim.advance(20 * sim.dt)        # settle into contact, list the pairs
        c = sim.contact
        rebuilds = c.rebuilds
        wall, steps = _time_steps(sim, seconds)
        timing[contact] = 1e3 * wall / steps
    steps_per_rebuild = steps / max(c.rebuilds - rebuilds, 1)
    n_v = sim.topology.vertex_count
    x, v = sim.state.positions(n_v), sim.state.velocities(n_v)
    ti.sync()
    start, n = time.perf_counter(), 0
    while time.perf_counter() - start < seconds / 4 or n < 3:
        c.refresh(x, v)
        n += 1
    rebuild_ms = 1e3 * (time.perf_counter() - start) / n
    return {"elements": sim.model.tet_count, "contact_vertices": c.count, "pairs": c.pairs,
            "step_ms": timing[True], "step_no_contact_ms": timing[False],
            "contact_ms_per_step": timing[True] - timing[False], "rebuild_ms": rebuild_ms,
            "steps_per_rebuild": steps_per_rebuild}


def bench_render(elements: int = 16384, particles: int = 100_000, size=(1280, 720), frames: int = 5,
                 arch: str = "cpu", seed: int = 0) -> dict:
    """Milliseconds per frame for a body of `elements` tets plus `particles` spheres, by stage (the
    median of `frames`): as recorded (2x2 samples, a 2048^2 shadow map, H.264 encoding) and as the play
    window draws it (one sample, 512^2, no encoding)."""
    import tempfile

    import numpy as np

    from .render.draw import SceneDrawer
    from .render.renderer import Renderer
    from .render.video import VideoWriter
    from .simulation import Simulation

    sim = Simulation(_wall_scene(elements), arch=arch)
    drawer = SceneDrawer(sim)
    width, height = size
    view = drawer.view(width, height)
    rng = np.random.default_rng(seed)
    frame = drawer.frame(sim.snapshot())
    frame.sphere_center = rng.uniform([-1.5, -1.5, 0.0], [1.5, -0.3, 1.0], size=(particles, 3))
    frame.sphere_radius = rng.uniform(0.004, 0.02, size=particles)
    frame.sphere_color = np.tile([0.5, 0.48, 0.45], (particles, 1))
    stages = ("shadow_ms", "visibility_ms", "shade_ms")
    out = {"elements": sim.model.tet_count, "triangles": len(frame.corners), "particles": particles,
           "size": list(size)}
    for label, samples, shadow in (("", 2, 2048), ("one_sample_", 1, 512)):
        renderer = Renderer(width, height, supersample=samples, shadow_resolution=shadow)
        renderer.render(frame, view)   # compile
        times = {k: [] for k in stages + (() if label else ("encode_ms",))}    # the play window encodes nothing
        with tempfile.TemporaryDirectory() as tmp, VideoWriter(Path(tmp) / "bench.mp4", 30, size) as writer:
            for _ in range(frames):
                image = renderer.render(frame, view)
                for k in stages:
                    times[k].append(renderer.timing[k])
                if "encode_ms" in times:
                    t = time.perf_counter()
                    writer.write(image)
                    times["encode_ms"].append(1e3 * (time.perf_counter() - t))
        total = np.sum(list(times.values()), axis=0)
        out.update({label + k: float(np.median(v)) for k, v in times.items()})
        out[label + "rasterize_ms"] = float(np.median(np.add(times["shadow_ms"], times["visibility_ms"])))
        out[label + "total_ms"] = float(np.median(total))
    return out


def bench_pieces(elements: int = 256, pieces: int = 4000, size=(1280, 720), seconds: float = 1.0,
                 arch: str = "cpu", seed: int = 0) -> dict:
    """Milliseconds per frame (the snapshot's poses, the frame's triangles, rasterize and shade; no
    encoding) of the wall at `elements` tets drawn plain, with `pieces` render pieces intact, and with
    every tet's pieces apart from its neighbours' (each vertex moved by up to 1 cm: the cut faces
    between tets all show, the worst case of a shattered wall)."""
    import numpy as np

    from .render.draw import SceneDrawer
    from .render.renderer import Renderer
    from .scene import with_pieces
    from .simulation import Simulation

    width, height = size
    renderer = Renderer(width, height)
    out = {"elements": None, "pieces": None, "size": list(size)}
    for label, count, jitter in (("plain", 0, 0.0), ("intact", pieces, 0.0), ("apart", pieces, 0.01)):
        scene = with_pieces(_wall_scene(elements), count)
        scene.add_camera(eye=(3.5, -4.5, 2.2), target=(0.0, 0.0, 0.7), fov=40)
        sim = Simulation(scene, arch=arch)
        if jitter:
            x = sim.model.rest_pos + np.random.default_rng(seed).uniform(-jitter, jitter, sim.model.rest_pos.shape)
            sim.state.set_positions(x)
        drawer = SceneDrawer(sim)
        view = drawer.view(width, height)
        triangles = []

        def frame():
            f = drawer.frame(sim.snapshot(stress=False))
            triangles.append(len(f.corners))
            renderer.render(f, view)

        wall, count_ = _repeat(frame, seconds)
        out["elements"], out["pieces"] = sim.model.tet_count, sim.metrics()["pieces"] or out["pieces"]
        out[f"{label}_ms"] = 1e3 * wall / count_
        out[f"{label}_triangles"] = triangles[-1]
    out["intact_ratio"] = out["intact_ms"] / out["plain_ms"]
    out["apart_ratio"] = out["apart_ms"] / out["plain_ms"]
    return out


def bench_play(elements=(256, 1024), scene: str = "wall_impact", frames: int = 240, size=(800, 450),
               arch: str = "cpu", integrators=("explicit", "hybrid"), params: dict | None = None) -> list[dict]:
    """The `sandbox play` loop without a screen (the image is still packed for the window): frames per
    second and the simulated-to-wall time ratio, with one shot fired at the wall one second in. The
    first second (kernel compilation, splash) is left out of the figures."""
    import numpy as np

    from .controls import Event
    from .interactive import TARGET_FPS, Player
    from .windows import OffscreenWindow

    out = []
    warm = TARGET_FPS
    for n, integrator in ((n, i) for n in elements for i in integrators):
        window = OffscreenWindow(size, {warm: [Event("press", "LMB", (0.5, 0.5))]})
        player = Player(scene, elements=n, size=size, arch=arch, window=window, frames=frames + warm,
                        echo=lambda s: None, integrator=integrator, params=params)
        player.run()
        f = np.array(player.frame_seconds[warm:])
        paced = np.maximum(f, 1.0 / player.fps)      # a frame shorter than the period waits for it
        sim = player.simulated_seconds[warm:]
        s = player.sim
        out.append({"scene": scene, "params": dict(params or {}), "elements": s.model.tet_count,
                    "integrator": integrator, "size": list(size),
                    "frames": len(f), "target_fps": player.fps, "fps": float(len(f) / paced.sum()),
                    "frame_ms_median": float(1e3 * np.median(f)), "frame_ms_p90": float(1e3 * np.percentile(f, 90)),
                    "frames_over_50ms": int((f > 0.05).sum()),
                    "sim_wall_ratio": float(np.sum(sim) / paced.sum()), "debris": s.particles.count,
                    "implicit_share": s.stepper.implicit_steps * s._implicit_dt / max(s.time, 1e-12)
                    if integrator != "explicit" else 0.0,
                    "cg_iterations_per_step": s.stepper.iterations_total / max(s.stepper.implicit_steps, 1)
                    if integrator != "explicit" else None})
    return out


def run(elements=DEFAULT_ELEMENTS, arch: str = "cpu", json_path=None, seconds: float = 1.0, echo=print,
        render: bool = True, fracture: bool = True, contact: bool = True, play: bool = True) -> dict:
    from . import runtime
    from .run import check_output

    check_output(json_path, "--json")
    rt = runtime.ensure(arch)
    results, references = [], []
    echo(f"explicit step, concrete wall, arch={rt.actual}, precision={rt.precision}"
         + ("" if rt.is_gpu else f", {rt.threads} CPU thread(s)"))
    echo(f"{'tets':>8} {'policy':>9} {'dt [s]':>10} {'ms/step':>9} {'M el-steps/s':>13} {'sim s / wall s':>15} "
         f"{'dt before':>10}")
    one = "parallel" if rt.is_gpu else "serial"
    cases = ([] if rt.is_gpu else [("serial", False), ("threads", False)]) + [("parallel", False), (one, True)]
    for n in elements:
        for policy, turning in cases:
            r = bench_step(n, policy, arch, seconds, turning)
            results.append(r)
            echo(f"{r['elements']:>8} {'turning' if turning else r['policy']:>9} {r['dt']:>10.3g} "
                 f"{r['ms_per_step']:>9.3f} {r['million_element_steps_per_s']:>13.2f} {r['realtime_factor']:>15.2e} "
                 f"{r['dt_before']:>10.3g}")
        if not rt.is_gpu:
            r = bench_numpy_reference(n, seconds)
            best = max(x["million_element_steps_per_s"] for x in results if x["elements"] == r["elements"])
            r["sandbox_speedup"] = best / r["million_element_steps_per_s"]
            references.append(r)
            echo(f"{r['elements']:>8} {'numpy':>9} {'':>10} {r['ms_per_step']:>9.3f} "
                 f"{r['million_element_steps_per_s']:>13.2f}   (the same step in NumPy: sandbox {r['sandbox_speedup']:.1f}x)")
    floors = [] if rt.is_gpu or rt.precision != "f64" else step_floors(results, echo)
    report = {
        "benchmark": "explicit_step",
        "arch": rt.actual,
        "precision": rt.precision,
        "threads": rt.threads,
        "machine": _machine(),
        "results": results,
        "numpy_reference": references,    # bench.NumpyReference: the same step in NumPy, same meshes
        "floor": floors,                  # bench_floor: the step's bytes and flops against this machine's rates
    }
    if fracture:
        f = bench_fracture(arch=arch, seconds=seconds)
        report["fracture"] = f
        echo(f"fracture, {f['elements']} tets: step {f['step_ms']:.3f} ms (unbreakable "
             f"{f['step_unbreakable_ms']:.3f} ms: screen overhead {100 * f['screen_overhead']:.1f}%); full "
             f"detection {f['detect_ms']:.3f} ms = {100 * f['detect_fraction_of_step']:.0f}% of a step, run only "
             f"when the screen fires; split pass {f['split_pass_ms']:.0f} ms for "
             f"{f['split_pass_new_vertices']} new vertices")
    if fracture:
        c = bench_cohesive(arch=arch, seconds=seconds)
        report["cohesive"] = c
        echo(f"cohesive faces, {c['elements']} tets: step {c['step_ms']:.3f} ms with none active, "
             f"{c['step_active_ms']:.3f} ms with {c['active_faces']} of {c['candidate_faces']} active "
             f"({100 * c['overhead']:+.0f}%)")
    report["implicit"] = []
    for n in (n for n in elements if n <= IMPLICIT_UP_TO):
        r = bench_implicit(n, arch=arch)
        explicit = [x["realtime_factor"] for x in results if x["elements"] == r["elements"]]
        r["explicit_realtime_factor"] = max(explicit) if explicit else None
        report["implicit"].append(r)
        versus = f" (explicit {r['explicit_realtime_factor']:.2e}: {r['realtime_factor'] / r['explicit_realtime_factor']:.0f}x)" \
            if explicit else ""
        echo(f"implicit step, concrete wall, {r['elements']} tets, h={r['dt']:.4g} s: {r['ms_per_step']:.1f} ms/step, "
             f"{r['cg_iterations_per_step']:.0f} CG iterations, sim s / wall s {r['realtime_factor']:.3g}{versus}")
    p = bench_particles(seconds=seconds)
    report["particles"] = p
    echo(f"debris particles, {p['particles']}: {p['ms_per_step']:.1f} ms per particle step")
    if contact:
        c = bench_contact(arch=arch, seconds=seconds)
        report["contact"] = c
        echo(f"contact, two stacked blocks, {c['elements']} tets: step {c['step_ms']:.3f} ms (contact off "
             f"{c['step_no_contact_ms']:.3f} ms: contact {c['contact_ms_per_step']:.3f} ms/step for "
             f"{c['contact_vertices']} vertices, {c['pairs']} pairs); pair-list rebuild {c['rebuild_ms']:.1f} ms, "
             f"every {c['steps_per_rebuild']:.0f} steps at rest")
    if render:
        r = bench_render(arch=arch)
        report["render"] = r
        echo(f"render {r['size'][0]}x{r['size'][1]}, {r['elements']} tets ({r['triangles']} triangles) + "
             f"{r['particles']} particles, 2x2 samples: shadow {r['shadow_ms']:.1f} ms, visibility "
             f"{r['visibility_ms']:.1f} ms, shade {r['shade_ms']:.1f} ms, encode {r['encode_ms']:.1f} ms, total "
             f"{r['total_ms']:.1f} ms/frame; 1 sample (play): shadow {r['one_sample_shadow_ms']:.1f} ms, "
             f"visibility {r['one_sample_visibility_ms']:.1f} ms, shade {r['one_sample_shade_ms']:.1f} ms, total "
             f"{r['one_sample_total_ms']:.1f} ms")
        r = bench_pieces(arch=arch, seconds=seconds)
        report["pieces"] = r
        echo(f"render pieces {r['size'][0]}x{r['size'][1]}, {r['elements']} tets: plain {r['plain_ms']:.0f} ms "
             f"({r['plain_triangles']} triangles); {r['pieces']} pieces intact {r['intact_ms']:.0f} ms "
             f"({r['intact_triangles']} triangles, {r['intact_ratio']:.2f}x), every tet apart {r['apart_ms']:.0f} ms "
             f"({r['apart_triangles']} triangles, {r['apart_ratio']:.2f}x)")
    if play:
        # The scene as it is (its ball flies in at once), and waiting for the player's shot (speed=0).
        report["play"] = bench_play(arch=arch) + bench_play(elements=(1024,), arch=arch, params={"speed": 0.0})
        for p in report["play"]:
            what = "".join(f" {k}={v:g}" for k, v in p["params"].items())
            echo(f"play {p['scene']}{what} {p['integrator']} {p['size'][0]}x{p['size'][1]}, {p['elements']} tets: {p['fps']:.1f} fps "
                 f"(aim {p['target_fps']}; frame median {p['frame_ms_median']:.0f} ms, p90 {p['frame_ms_p90']:.0f} ms, "
                 f"{p['frames_over_50ms']} of {p['frames']} over 50 ms), simulated/wall {p['sim_wall_ratio']:.3g}, "
                 f"{p['debris']} debris" + (f", implicit {100 * p['implicit_share']:.0f}% of the time"
                                             if p["integrator"] != "explicit" else ""))
    _write(report, json_path, echo)
    return report


def step_floors(results: list, echo=print) -> list:
    """bench_floor for the ringing wall's serial and threads rows of `results` (bench_step's), each against
    the multiply-add rates measured once on as many threads as it ran on."""
    from . import floor

    rates, floors = {}, []
    for row in results:
        if row["motion"] != "ringing" or row["policy"] not in ("serial", "threads"):
            continue
        n = 1 if row["policy"] == "serial" else row["workers"]
        if n not in rates:
            r = rates[n] = floor.machine_rates(n)
            echo(f"f64 multiply-add on {n} thread(s): {r['scalar'] / 1e9:.1f} GFLOP/s scalar, "
                 f"{r['vector'] / 1e9:.1f} 4 lanes wide ({floor.CHAINS} independent chains each)")
        f = bench_floor(row, n, rates[n])
        floors.append(f)
        echo(f"{f['elements']:>8} {row['policy']:>9} floor: {f['bytes_per_element_step']} B and "
             f"{f['flops_per_element_step']:.0f} flop per element-step; triad {f['bandwidth_gb_s']:.1f} GB/s at its "
             f"{f['working_set_bytes'] / 2**20:.1f} MiB -> {f['memory_floor_ns']:.0f} ns, multiply-adds "
             f"{f['scalar_floor_ns']:.0f} ns scalar / {f['vector_floor_ns']:.0f} ns 4 wide; the step "
             f"{f['step_ns']:.0f} ns ({f['step_gflop_s']:.1f} GFLOP/s): {f['times_scalar_floor']:.1f}x the scalar "
             f"floor, {f['times_machine_floor']:.1f}x the machine's")
    return floors


# -------------------------------------------------------------------------------- a render, by part
RENDER_PARTS = (   # part -> (module, class, method): timed exclusively (a part inside another is its own)
    ("step", "sandbox.fem.explicit", "ExplicitStepper", "_launch_threads"),
    ("step", "sandbox.fem.explicit", "ExplicitStepper", "_launch_parallel"),
    ("step", "sandbox.fem.implicit", "ImplicitStepper", "_solve"),
    ("particles", "sandbox.debris.system", "ParticleSystem", "step"),
    ("contact_lists", "sandbox.fem.body_contact", "BodyContact", "refresh"),
    ("fracture_passes", "sandbox.fracture.process", "Fracturing", "process"),
    ("frames", "sandbox.render.renderer", "Renderer", "render"),
    ("frames", "sandbox.render.video", "VideoWriter", "write"),
    ("kernel_compile", "taichi.lang.kernel_impl", "Kernel", "materialize"),
)


class _PartTimer:
    """Wall time per part, exclusive of the timed parts called inside it."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[float] = []
        self._patched = []

    def wrap(self, part: str, owner, name: str) -> None:
        import functools

        original = owner.__dict__[name]
        timer = self

        @functools.wraps(original)
        def timed(*args, **kwargs):
            timer._stack.append(0.0)
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                took = time.perf_counter() - start
                inner = timer._stack.pop()
                timer.seconds[part] = timer.seconds.get(part, 0.0) + took - inner
                timer.calls[part] = timer.calls.get(part, 0) + 1
                if timer._stack:
                    timer._stack[-1] += took

        setattr(owner, name, timed)
        self._patched.append((owner, name, original))

    def restore(self) -> None:
        for owner, name, original in reversed(self._patched):
            setattr(owner, name, original)
        self._patched.clear()


def bench_render_run(scene: str = "wall_impact", elements: int | None = None, seconds: float | None = None,
                     arch: str = "cpu", size=(1280, 720)) -> dict:
    """`sandbox render` of `scene` (its defaults unless given), timed end to end and by part (RENDER_PARTS:
    the step's launches, debris particle steps, contact-list rebuilds, fracture passes, frames, Taichi's
    kernel front end; `other`: the rest, meshing and building included). The video goes to a temporary
    folder."""
    import importlib
    import tempfile

    from .run import run as render
    from .scenes import build_scene, load_scene
    from .scene import SceneParams

    module = load_scene(scene)
    built = build_scene(module, SceneParams(elements=elements) if elements else SceneParams())
    timer = _PartTimer()
    for part, module_name, cls, method in RENDER_PARTS:
        timer.wrap(part, getattr(importlib.import_module(module_name), cls), method)
    try:
        with tempfile.TemporaryDirectory() as folder:
            start = time.perf_counter()
            result = render(built, video=f"{folder}/{scene}.mp4", seconds=seconds, arch=arch, progress=False,
                            size=size)
            wall = time.perf_counter() - start
    finally:
        timer.restore()
    sim = result.simulation
    parts = {part: timer.seconds.get(part, 0.0) for part, *_ in RENDER_PARTS}
    # Taichi looks every launch up through `materialize`: its count would be the launches, not compilations.
    return {"scene": scene, "elements": sim.model.tet_count, "seconds": sim.time, "frames": result.frames,
            "substeps": sim.steps, "wall_s": wall, "parts_s": parts,
            "calls": {part: timer.calls.get(part, 0) for part in parts if part != "kernel_compile"},
            "other_s": wall - sum(parts.values()), "status": result.metrics.get("status")}


def run_render_run(json_path=None, scene: str = "wall_impact", elements: int | None = None, arch: str = "cpu",
                   echo=print) -> dict:
    """bench_render_run, printed as a table and written as JSON."""
    from .run import check_output

    check_output(json_path, "--json")
    r = bench_render_run(scene, elements, arch=arch)
    echo(f"sandbox render {r['scene']}: {r['elements']} tets, {r['seconds']:.3g} s simulated, {r['substeps']} "
         f"substeps, {r['frames']} frames: {r['wall_s']:.1f} s")
    for part, took in list(r["parts_s"].items()) + [("other", r["other_s"])]:
        calls = f"{r['calls'][part]:>8}" if part in r["calls"] else f"{'':>8}"
        echo(f"  {part:<16} {took:>8.1f} s {100 * took / r['wall_s']:>5.1f}% {calls} calls")
    _write({"benchmark": "render_run", "machine": _machine(), **r}, json_path, echo)
    return r


# ------------------------------------------------------------------------------------------- meshing
MESHING_COUNTS = (512, 2048, 8192)


def meshing_surfaces() -> dict:
    """The meshing benchmark's surfaces, generated (no files fetched), each about 1 m across: closed
    primitives, CAD-like parts made by booleans (manifold3d), a thin bracket, a lumpy blob with an open
    base, overlapping shells and the vase of `statue_shatter`. name -> trimesh.Trimesh."""
    import numpy as np
    import trimesh

    def difference(a, *cutters):
        return trimesh.boolean.difference([a, *cutters], engine="manifold")

    def union(*parts):
        return trimesh.boolean.union(list(parts), engine="manifold")

    def moved(mesh, offset):
        mesh = mesh.copy()
        mesh.apply_translation(offset)
        return mesh

    box = trimesh.creation.box
    notch = difference(box((1.0, 1.0, 1.0)), moved(box((0.5, 0.5, 0.5)), (0.25, 0.25, 0.25)))
    holes = [moved(trimesh.creation.cylinder(radius=0.08, height=0.3, sections=64), (x, y, 0.0))
             for x in (-0.3, 0.3) for y in (-0.15, 0.15)]
    plate = difference(box((1.0, 0.6, 0.1)), *holes)
    bracket = union(box((1.0, 0.4, 0.04)), moved(box((0.04, 0.4, 0.6)), (-0.48, 0.0, 0.32)))
    ring = difference(trimesh.creation.cylinder(radius=0.5, height=0.3, sections=128),
                      trimesh.creation.cylinder(radius=0.3, height=0.4, sections=128))
    blob = trimesh.creation.icosphere(subdivisions=5, radius=0.5)
    d = blob.vertices / np.linalg.norm(blob.vertices, axis=1, keepdims=True)
    blob.vertices *= (1.0 + 0.12 * np.sin(3 * d[:, 0]) * np.cos(2 * d[:, 1]) + 0.08 * np.sin(4 * d[:, 2]))[:, None]
    open_blob = trimesh.Trimesh(blob.vertices, blob.faces[blob.triangles_center[:, 2] > -0.4 * 0.5])
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.35)
    overlap = trimesh.util.concatenate([moved(ball, (-0.2, 0.0, 0.0)), moved(ball, (0.2, 0.0, 0.0))])
    from .scenes import load_scene

    vase = trimesh.creation.revolve(load_scene("statue_shatter").vase_profile(), sections=48)
    return {"sphere": trimesh.creation.icosphere(subdivisions=5, radius=0.5),
            "torus": trimesh.creation.torus(major_radius=0.35, minor_radius=0.15, major_sections=128,
                                            minor_sections=48),
            "capsule": trimesh.creation.capsule(height=0.6, radius=0.2, count=[64, 64]),
            "cone": trimesh.creation.cone(radius=0.4, height=0.8, sections=128),
            "notched cube": notch, "plate with holes": plate, "ring": ring, "thin bracket": bracket,
            "lumpy blob": blob, "blob, open base": open_blob, "overlapping balls": overlap,
            "vase": vase}


def bench_meshing(surfaces: dict | None = None, counts=MESHING_COUNTS, echo=print, ftetwild: bool = True) -> list[dict]:
    """Mesh each surface at each count: tets against the count asked, min and mean quality, volume error
    (against the surface's own volume, or the winding-number estimate for an open or overlapping one),
    concrete's stable step, and the time (reading included). fTetWild's meshes of the same surfaces
    (pytetwild, at the edge length of the count asked) are measured beside them where it is installed."""
    import tempfile
    import warnings

    from . import shapes
    from .mesh import io
    from .mesh.generate import tetrahedralize

    pytetwild = None
    if ftetwild:
        try:
            import pytetwild
        except Exception as exc:          # pytetwild imports pyvista, which sandbox does not depend on
            echo(f"fTetWild (pytetwild) not available here ({type(exc).__name__}: {exc}); sandbox's mesher only")
    surfaces = meshing_surfaces() if surfaces is None else surfaces
    out = []
    echo(f"{'surface':>18} {'faces':>6} {'asked':>6} {'tets':>6} {'min q':>6} {'mean q':>6} {'volume':>8} "
         f"{'dt [s]':>9} {'time [s]':>8}")
    with tempfile.TemporaryDirectory() as folder:
        for name, surface in surfaces.items():
            path = Path(folder) / (name.replace(" ", "_").replace(",", "") + ".obj")
            surface.export(path)
            for n in counts:
                io._LOADED.clear()           # each count reads the file anew: the time includes reading
                start = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    mesh = tetrahedralize(shapes.MeshFile(path), n)
                    seconds = time.perf_counter() - start
                    solid = io.SurfaceSolid.load(path)       # the one tetrahedralize read (cached)
                    dt = _concrete_dt(mesh)
                q = mesh.quality()
                r = {"surface": name, "faces": int(len(surface.faces)), "asked": n, "tets": mesh.tet_count,
                     "min_quality": float(q.min()), "mean_quality": float(q.mean()),
                     "volume_error": float(mesh.volumes().sum() / solid.volume - 1.0), "stable_dt": float(dt),
                     "seconds": seconds, "winding": solid.winding is not None}
                if pytetwild is not None:
                    r["ftetwild"] = _ftetwild(pytetwild, surface, n, solid.volume)
                out.append(r)
                echo(f"{name:>18} {r['faces']:>6} {n:>6} {r['tets']:>6} {r['min_quality']:>6.3f} "
                     f"{r['mean_quality']:>6.3f} {100 * r['volume_error']:>+7.2f}% {dt:>9.2e} {seconds:>8.2f}")
                if "ftetwild" in r:
                    f = r["ftetwild"]
                    echo(f"{'  fTetWild':>18} {'':>6} {'':>6} {f['tets']:>6} {f['min_quality']:>6.3f} "
                         f"{f['mean_quality']:>6.3f} {100 * f['volume_error']:>+7.2f}% {f['stable_dt']:>9.2e} "
                         f"{f['seconds']:>8.2f}")
    return out


def _ftetwild(pytetwild, surface, elements: int, true: float) -> dict:
    """fTetWild's mesh of `surface` at the edge length of a regular tet of volume / elements."""
    import os
    import tempfile

    import numpy as np

    from .mesh.tetmesh import TetMesh

    edge = (6.0 * np.sqrt(2.0) * true / elements) ** (1.0 / 3.0)
    here = os.getcwd()
    with tempfile.TemporaryDirectory() as folder:
        os.chdir(folder)             # fTetWild writes __tracked_surface.stl into the working folder
        try:
            start = time.perf_counter()
            v, t = pytetwild.tetrahedralize(np.asarray(surface.vertices, dtype=np.float64),
                                            np.asarray(surface.faces, dtype=np.int32), edge_length_abs=edge,
                                            num_threads=1)
            seconds = time.perf_counter() - start
        finally:
            os.chdir(here)
    mesh = TetMesh(np.asarray(v), np.asarray(t), allow_pieces=True)
    q = mesh.quality()
    return {"tets": mesh.tet_count, "min_quality": float(q.min()), "mean_quality": float(q.mean()),
            "volume_error": float(mesh.volumes().sum() / true - 1.0), "stable_dt": _concrete_dt(mesh),
            "seconds": seconds}


def _concrete_dt(mesh) -> float:
    """Concrete's stable explicit step [s] on `mesh` (the default CFL share of its bound, as the scenes
    run; breakable, the default, so the bound of its tets' own frequencies)."""
    from . import materials
    from .fem.model import Model
    from .scene import Scene
    from .simulation import CFL

    scene = Scene(name="bench", duration=0.1)
    scene.add_body(mesh, material=materials.CONCRETE, elements=None, name="b")
    return float(Model.build(scene).stable_dt(CFL))


def run_meshing(json_path=None, surfaces: dict | None = None, counts=None, echo=print, ftetwild: bool = True) -> dict:
    """`sandbox bench --meshing`: bench_meshing (at MESHING_COUNTS unless `counts`), printed and written
    as JSON."""
    from .run import check_output

    check_output(json_path, "--json")
    counts = MESHING_COUNTS if counts is None else counts
    results = bench_meshing(surfaces, counts, echo=echo, ftetwild=ftetwild)
    report = {"benchmark": "meshing", "counts": list(counts), "results": results,
              "ftetwild": any("ftetwild" in r for r in results),
              "machine": _machine()}
    _write(report, json_path, echo)
    return report


def _machine() -> dict:
    return {"platform": platform.platform(), "processor": platform.processor(), "python": platform.python_version()}


def _write(report: dict, json_path, echo) -> None:
    """Write a benchmark's report as JSON to `json_path` (if given), saying where."""
    if json_path is not None:
        path = Path(json_path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(report, indent=2))
        echo(f"wrote {path}")
