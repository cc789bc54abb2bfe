"""`sandbox play`: the live simulation in a window (ti.GUI, X11), shot at with the mouse.

Each frame: handle the input (controls.py), advance the simulation by as many substeps as fit the frame
budget (never faster than real time), render with the offscreen renderer, draw the HUD, show. When the
simulation cannot keep up, the window stays at its frame rate and the HUD shows the slowdown.
"""
from __future__ import annotations

import collections
import sys
import time
from pathlib import Path

import numpy as np

from .controls import HELP, Controls, OrbitCamera, launch_velocity, ray_hit
from .windows import GuiWindow
from .errors import BadInput, is_integer

PLAY_ELEMENTS = 1024      # default resolution: the largest that plays at 20 fps or more here (sandbox bench)
SHOTS = 32                # balls alive at once; the oldest is reused after that
TARGET_FPS = 24
IMPLICIT_BUDGET = 0.3     # of a frame's period, an implicit step's CG may take at most (converging over frames)
SHADOW_MAP = 512          # texels a side: 1/16 of the recordings' 2048^2, still soft-edged (3x3 PCF)
MIN_SIMULATE_S = 0.004    # the simulation budget's floor (before the late-frame share), so a slow render cannot stall it


_warm = set()                # archs whose kernels this process has compiled (see warm_up)


def warm_up(arch: str) -> None:
    """Compile the kernels a session meets only later (fracture, debris conversion, particle steps,
    shots): a tiny weak block thrown at the ground with a ball, once per process and arch. Behind the
    splash this takes a few seconds; met in play, each first use froze the window for 1 to 1.5 s."""
    if arch in _warm:
        return
    from . import materials, shapes
    from .scene import Impactor, Scene
    from .simulation import Simulation

    scene = Scene(name="warm_up", duration=0.01)
    scene.add_ground()
    weak = materials.Material(E=1e6, nu=0.25, density=1000.0, tensile_strength=2e3, compressive_strength=2e4,
                              name="warm_up")
    scene.add_body(shapes.Box(size=(0.2, 0.2, 0.2), center=(0.0, 0.0, 0.101)), material=weak, elements=64,
                   velocity=(0.0, 0.0, -5.0))
    sim = Simulation(scene, arch=arch, spare_impactors=1)
    sim.add_impactor(Impactor(shape=shapes.Sphere(radius=0.05), material=materials.STEEL,
                              position=(0.0, 0.0, 0.3), velocity=(0.0, 0.0, -5.0)))
    sim.advance(0.004)
    sim.advance(0.002)
    # The implicit step (the hybrid's quiet phases), with a contact pair (the weak material is brittle).
    still = Scene(name="warm_up", duration=0.1)
    still.add_ground()
    still.add_body(shapes.Box(size=(0.2, 0.2, 0.2), center=(0.0, 0.0, 0.1)), material=weak, elements=64)
    still.add_body(shapes.Box(size=(0.2, 0.2, 0.2), center=(0.0, 0.0, 0.3)), material=weak, elements=64)
    quiet = Simulation(still, arch=arch, integrator="implicit")
    quiet.advance(2 * quiet.dt)
    _warm.add(arch)


class Player:
    """One play session: a scene, its simulation, the controls and the window."""

    def __init__(self, scene="wall_impact", *, elements: int | None = None, size=(800, 450), arch: str = "cpu",
                 seed: int = 0, window=None, frames: int | None = None, out_dir="recordings",
                 fps: int = TARGET_FPS, echo=print, pace: bool = True, params: dict | None = None,
                 integrator: str = "hybrid"):
        from .scenes import load_scene

        if frames is not None and (not is_integer(frames) or frames < 1):
            raise BadInput(f"frames must be an integer >= 1, got {frames!r}")
        if not (is_integer(fps) and 1 <= fps <= 240):
            raise BadInput(f"fps must be an integer in [1, 240], got {fps!r}")
        self.module = load_scene(scene)
        self.elements = elements or min(getattr(self.module, "DEFAULT_ELEMENTS", PLAY_ELEMENTS), PLAY_ELEMENTS)
        from .simulation import check_integrator

        check_integrator(integrator)            # before the window opens
        self.size, self.arch, self.seed, self.fps = tuple(size), arch, seed, fps
        self.integrator = integrator
        self.params = dict(params or {})          # scene parameters (--param), the same at every rebuild
        self.frames_limit, self.out_dir, self.echo, self.pace = frames, Path(out_dir), echo, pace
        self.window = window
        self.controls = None
        self.sim = None
        self.saved: list[Path] = []
        self._writer = None
        self._message, self._message_until = "", 0.0
        self._failed = None
        self._last_image = None
        self.frame_seconds: list[float] = []       # wall time of each frame, pacing excluded
        self.simulated_seconds: list[float] = []   # simulated time advanced in each frame
        self._history = collections.deque(maxlen=4 * fps)     # (wall time, simulated seconds) per frame
        self.stats = {"frames": 0, "simulate_s": 0.0, "render_s": 0.0, "shots": 0}

    # ------------------------------------------------------------------------------------ building
    def _build(self, elements: int) -> None:
        from .render.draw import SceneDrawer
        from .render.renderer import Renderer
        from .scene import SceneParams
        from .scenes import build_scene
        from .simulation import Simulation

        scene = build_scene(self.module, SceneParams(elements=elements, seed=self.seed, values=self.params))
        sim = Simulation(scene, arch=self.arch, spare_impactors=SHOTS, integrator=self.integrator)
        if self.integrator != "explicit":
            sim.stepper.budget = IMPLICIT_BUDGET / self.fps    # an implicit step fits in a frame
        sim.particles.sleep = True       # resting debris piles stop creeping (debris/particles.py)
        self.sim, self.scene = sim, scene
        self.elements = elements
        self.drawer = SceneDrawer(sim, color=self.controls.color if self.controls else "material")
        if self.controls is None:
            from .render.camera import default_camera

            w, h = self.size
            rest = sim.model.rest_pos
            cam = scene.camera or default_camera(rest.min(axis=0), rest.max(axis=0))
            camera = OrbitCamera.looking(cam.eye, cam.target, fov=cam.fov)
            self.controls = Controls(camera, w / h, elements, ball_radius=_ball_radius(sim))
            self.renderer = Renderer(w, h, supersample=1, shadow_resolution=SHADOW_MAP)
        self._frame = None
        self._rate = {}              # simulated seconds per wall second, measured per integrator mode
        self._other_cost = None      # wall seconds per frame outside the simulation, measured
        self._share = 1.0            # of the budget the simulation may use: lowered while frames run late
        self._failed = None

    def _rebuild(self, elements: int, why: str) -> None:
        if self._last_image is not None:
            from .render.hud import text_panel

            self.window.show(text_panel(self._last_image.copy(), [f"{why}: building {elements} elements ..."]))
        try:
            self._build(elements)
        except ValueError as exc:
            self._say(f"could not build at {elements} elements: {exc}")
            self.controls.elements = self.elements
            return
        self._say(f"{why}: {self.sim.model.tet_count} tets")

    # ------------------------------------------------------------------------------------ the loop
    def run(self) -> dict:
        """Play until Esc, the window closes, or `frames` frames; returns the session's figures."""
        from .render.hud import text_panel

        w, h = self.size
        if self.window is None:
            self.window = GuiWindow(f"sandbox play: {getattr(self.module, '__name__', 'scene')}", self.size)
        splash = np.full((h, w, 3), 40, dtype=np.uint8)
        self.window.show(text_panel(splash, [f"loading at {self.elements} elements",
                                             "(the first start compiles the kernels)"]))
        warm_up(self.arch)
        self._build(self.elements)
        start = time.perf_counter()
        quit_ = False
        try:
            while not quit_ and self.window.running:
                frame_start = time.perf_counter()
                for event in self.window.events():
                    for action in self.controls.handle(event):
                        quit_ |= self._do(action)
                if quit_:
                    break
                simulated, sim_at_start, sim_before = 0.0, self.sim, self.sim.time
                if not self.controls.paused and self._failed is None:
                    simulated = self._simulate(1.0 / self.fps)
                self._show()
                spent = time.perf_counter() - frame_start
                self.frame_seconds.append(spent)
                self.simulated_seconds.append(self.sim.time - sim_before if self.sim is sim_at_start else 0.0)
                self._history.append((time.perf_counter(), self.simulated_seconds[-1]))
                # What the frame costs besides the simulation (input, render, HUD, display): the budget's rest.
                other = spent - simulated
                self._other_cost = other if self._other_cost is None else 0.7 * self._other_cost + 0.3 * other
                self._pace_share()
                if self.frames_limit is not None and self.stats["frames"] >= self.frames_limit:
                    break
                spare = 1.0 / self.fps - (time.perf_counter() - frame_start)
                if self.pace and spare > 0:
                    time.sleep(spare)
        except KeyboardInterrupt:
            self.echo("sandbox: interrupted")
        finally:
            self._stop_recording()
            self.window.close()
        wall = time.perf_counter() - start
        s = self.stats
        simulated = float(sum(self.simulated_seconds))
        s.update(wall_s=wall, fps=s["frames"] / wall if wall > 0 else 0.0, elements=self.sim.model.tet_count,
                 simulated_s=simulated, sim_wall_ratio=simulated / wall if wall > 0 else 0.0)
        return s

    def _pace_share(self) -> None:
        """Keep the frame rate: when the last frames ran late on average (debris and fracture passes come
        in bursts the per-substep cost cannot foresee), the simulation gets a smaller share of its
        budget; it wins it back while frames are on time."""
        recent = self.frame_seconds[-12:]
        late = sum(max(f, 1.0 / self.fps) for f in recent) / len(recent) > 1.03 / self.fps
        self._share = max(0.02, 0.8 * self._share) if late else min(1.0, 1.1 * self._share)

    def _simulate(self, period: float) -> float:
        """Advance by the substeps that fit this frame's budget, at most real time; returns the wall
        seconds spent."""
        from .errors import SimulationUnstable

        sim = self.sim
        budget = self._share * max(MIN_SIMULATE_S, period - (self._other_cost or period))
        t0 = time.perf_counter()
        start, deadline = sim.time, t0 + budget
        # In pieces sized by the rate measured per mode (a hybrid run's implicit steps simulate ~100x
        # faster than its explicit ones, and it may switch within a frame), until the budget is spent or
        # the frame's real time is simulated; at least one piece.
        while True:
            mode, before, t1 = sim.mode, sim.time, time.perf_counter()
            rate = self._rate.get(mode)
            left = start + period - before
            if not rate:
                piece = min(16 * sim.dt, left)      # measure on a few steps (the first compiles)
            else:
                piece = float(np.clip((deadline - t1) * rate, sim.dt, max(left, sim.dt)))
            try:
                sim.advance(piece)
            except SimulationUnstable as exc:
                self._failed = str(exc)
                print(f"sandbox: {exc}", file=sys.stderr)
                self._say("unstable: press r to reset")
                return time.perf_counter() - t0
            took = time.perf_counter() - t1
            if sim.mode == mode and sim.time > before:
                measured = (sim.time - before) / max(took, 1e-6)
                # The first piece of a mode compiles its kernels: it only marks the mode as met.
                self._rate[mode] = 0.0 if rate is None else measured if rate == 0.0 else 0.7 * rate + 0.3 * measured
            if rate is None or time.perf_counter() >= deadline or sim.time >= start + period - 0.5 * sim.dt:
                break
        spent = time.perf_counter() - t0
        self.stats["simulate_s"] += spent
        return spent

    def _show(self) -> None:
        from .render.hud import draw_hud, text_panel

        t0 = time.perf_counter()
        self.drawer.color = self.controls.color
        self._frame = self.drawer.frame(self.sim.snapshot(stress=self.controls.color == "stress"))
        image = self.renderer.render(self._frame, self.controls.camera.view(self.size[0] / self.size[1]))
        draw_hud(image, self._hud_lines(), stress_range=self.drawer.stress_range
                 if self.controls.color == "stress" else None)
        self.stats["render_s"] += time.perf_counter() - t0
        self._last_image = image
        if self._writer is not None:
            self._writer.write(image)
        shown = text_panel(image.copy(), list(HELP)) if self.controls.show_help else image
        self.window.show(shown)
        self.stats["frames"] += 1

    def _hud_lines(self) -> list[str]:
        sim, c = self.sim, self.controls
        if c.message:
            self._say(c.message)
            c.message = ""
        now = time.perf_counter()
        recent = [(t, s) for t, s in self._history if now - t <= 1.0]
        fps = len(recent) / max(now - recent[0][0], 1e-9) if len(recent) > 1 else 0.0
        ratio = sum(s for _, s in recent[1:]) / max(now - recent[0][0], 1e-9) if len(recent) > 1 else 0.0
        state = "PAUSED (space)" if c.paused else ("FAILED (r resets)" if self._failed else speed_text(ratio))
        lines = [f"{self.scene.name}   {sim.model.tet_count} tets   [{c.color}]",
                 f"t = {sim.time:6.3f} s   {state}   {sim.integrator_text}",
                 f"fragments {len(np.unique(sim.fracture.labels))}   debris {sim.particles.count}",
                 f"fps {fps:4.1f}   ball {c.ball_radius:.3g} m at {c.ball_speed:.3g} m/s",
                 "h: help"]
        if self._writer is not None:
            lines.append(f"REC {self._writer_frames / self.fps:5.1f} s")
        if self._message and now < self._message_until:
            lines.append(self._message)
        return lines

    # ------------------------------------------------------------------------------------ actions
    def _do(self, action: tuple) -> bool:
        """Carry out one action from the controls; True means quit."""
        kind = action[0]
        if kind == "quit":
            return True
        if kind == "shoot":
            self.shoot(action[1])
        elif kind == "reset":
            self._rebuild(self.elements, "reset")
        elif kind == "elements":
            self._rebuild(action[1], f"{action[1]} elements")
        elif kind == "screenshot":
            self._screenshot()
        elif kind == "record":
            if self._writer is None:
                self._start_recording()
            else:
                self._stop_recording()
        return False

    def shoot(self, pos) -> int:
        """A steel ball fired from the camera through the window point `pos` (x right, y down, in [0, 1]),
        aimed so that its ballistic path passes through the first surface the ray meets. It enters the
        simulation where it spans a quarter of the view's height (not beyond half way to the surface), so
        that it does not blind the view while the simulation runs slower than real time. Returns its row."""
        from .materials import STEEL
        from .scene import Impactor
        from .shapes import Sphere

        c = self.controls
        origin, direction = c.camera.ray(pos, c.aspect)
        r = c.ball_radius
        corners = self._frame.corners if self._frame is not None else np.zeros((0, 3, 3))
        ground = self.sim.model.ground
        hit = ray_hit(origin, direction, corners, None if ground is None else ground.height)
        enter = max(1.5 * r, r / (0.25 * c.camera.view(c.aspect).tan_half_fov))
        if hit is not None:
            enter = min(enter, 0.5 * hit)
        start = origin + enter * direction
        if hit is not None and hit - enter > r:
            velocity = launch_velocity(start, origin + hit * direction, c.ball_speed, self.sim.model.gravity)
        else:
            velocity = c.ball_speed * direction
        self.stats["shots"] += 1
        ball = Impactor(shape=Sphere(radius=r), material=STEEL, position=tuple(start), velocity=tuple(velocity),
                        name=f"shot{self.stats['shots']}")
        return self.sim.add_impactor(ball)

    def _stamp(self, suffix: str) -> Path:
        base = f"play_{self.scene.name}_{time.strftime('%Y%m%d-%H%M%S')}"
        path, n = self.out_dir / f"{base}{suffix}", 1
        while path.exists():
            n += 1
            path = self.out_dir / f"{base}_{n}{suffix}"
        return path

    def _screenshot(self) -> None:
        from .run import write_png

        if self._last_image is None:
            return
        path = self._stamp(".png")
        write_png(path, self._last_image)
        self.saved.append(path)
        self._say(f"saved {path}")

    def _start_recording(self) -> None:
        from .render.video import VideoWriter

        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._writer_path = self._stamp(".mp4")
        self._writer = VideoWriter(self._writer_path, self.fps, self.size)
        self._writer_start = self.stats["frames"]
        self._say(f"recording {self._writer_path}")

    @property
    def _writer_frames(self) -> int:
        return self.stats["frames"] - self._writer_start

    def _stop_recording(self) -> None:
        if self._writer is None:
            return
        self._writer.close()
        self._writer = None
        self.saved.append(self._writer_path)
        self._say(f"saved {self._writer_path}")

    def _say(self, text: str) -> None:
        self._message, self._message_until = text, time.perf_counter() + 3.0
        self.echo(f"sandbox play: {text}")


def speed_text(ratio: float) -> str:
    """Simulated over wall time, readable at any slowdown."""
    if ratio <= 0:
        return "starting"
    if ratio >= 0.1:
        return f"{ratio:.2g}x real time"
    return f"1/{1 / ratio:.0f} of real time"


def _ball_radius(sim) -> float:
    """A default shot: 5% of the scene's size, but no smaller than the mesh spacing (contact is per
    vertex: a smaller ball slips between vertices). Two significant digits."""
    rest, tets = sim.model.rest_pos, sim.model.tets
    extent = float(np.ptp(rest, axis=0).max())
    spacing = float(np.median(np.linalg.norm(rest[tets[:, 0]] - rest[tets[:, 1]], axis=1))) if len(tets) else 0.0
    r = max(0.05 * extent, spacing)
    return float(f"{r:.2g}")
