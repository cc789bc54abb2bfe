"""run(): the one simulate-render-record loop shared by the CLI, tests and notebooks."""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import SimulationUnstable, is_integer, is_real
from .simulation import Simulation
from .errors import BadInput


@dataclass
class RunResult:
    """What a run produced: the summary metrics (as written to JSON) and the paths it wrote."""

    metrics: dict
    video: Path | None = None
    metrics_path: Path | None = None
    still: Path | None = None
    frames: int = 0
    simulation: Simulation | None = field(default=None, repr=False)

    @property
    def status(self) -> str:
        return self.metrics["status"]


def summary(sim: Simulation, *, status: str, wall_seconds: float, timeline: list, duration: float) -> dict:
    """The metrics JSON of DESIGN.md section 7, with the keys that exist so far."""
    m = sim.metrics()
    return {
        "scene": m["scene"], "elements": m["elements"], "vertices": m["vertices"], "seed": m["seed"],
        "arch": m["arch"], "duration": duration, "simulated_time": sim.time, "dt": m["dt"], "steps": m["steps"],
        "integrator": m["integrator"],
        **{k: m[k] for k in ("implicit_steps", "cg_iterations_per_step") if k in m},
        "wall_seconds": wall_seconds, "status": status, "fragments": m["fragments"],
        "largest_fragment_fraction": m["largest_fragment_fraction"], "broken_faces": m["broken_faces"],
        "crack_area": m["crack_area"], "first_fracture_time": m["first_fracture_time"],
        "debris_particles": m["debris_particles"], "debris_sleeping": m["debris_sleeping"],
        "debris_mass": m["debris_mass"], "dust_mass": m["dust_mass"],
        "debris_dropped": m["debris_dropped"], "converted_tets": m["converted_tets"],
        "pieces": m["pieces"], "pieces_drawn": m["pieces_drawn"],
        "total_mass": m["total_mass"], "mass_error": m["mass_error"], "energy": m["energy"],
        "linear_momentum": m["linear_momentum"], "angular_momentum": m["angular_momentum"],
        "impactor_momentum": m["impactor_momentum"],
        "fragment_masses": m["fragment_masses"], "min_tet_quality": m["min_tet_quality"],
        "volume_error": m["volume_error"],
        **size_distribution(sim),
        "params": {k: _param_value(v) for k, v in getattr(sim.scene, "params", {}).items()},
        "provenance": provenance(sim),
        "timeline": timeline,
    }


def _param_value(value):
    """A scene parameter as JSON: numbers and text as they are, a material by its name, vectors as lists."""
    from .materials import Material

    if isinstance(value, Material):
        return value.name
    return list(value) if isinstance(value, tuple) else value


def provenance(sim: Simulation) -> dict:
    """Where a result came from: sandbox's version and git commit (in a checkout; `dirty` if it has
    uncommitted changes), Taichi's version, the arch, precision, CPU threads and launch policy actually
    used, the command line and the scene file with its SHA-256."""
    import hashlib
    import subprocess

    from . import __version__

    out = {"sandbox": __version__, "git_commit": None, "git_dirty": None, "taichi": None,
           "arch": sim.runtime.actual, "precision": sim.runtime.precision, "threads": sim.runtime.threads,
           "policy": sim.stepper.policy, "command": list(sys.argv),
           "scene_file": getattr(sim.scene, "source", None) or None, "scene_sha256": None}
    try:
        import taichi

        out["taichi"] = ".".join(map(str, taichi.__version__))
    except Exception:   # the version is for the record only
        pass
    root = Path(__file__).resolve().parent.parent
    if (root / ".git").exists():
        try:
            git = ["git", "-C", str(root)]
            out["git_commit"] = subprocess.run(git + ["rev-parse", "HEAD"], capture_output=True, text=True,
                                               timeout=5, check=True).stdout.strip() or None
            out["git_dirty"] = bool(subprocess.run(git + ["status", "--porcelain", "--untracked-files=no"],
                                                   capture_output=True, text=True, timeout=5).stdout.strip())
        except (OSError, subprocess.SubprocessError):
            pass
    if out["scene_file"]:
        try:
            out["scene_sha256"] = hashlib.sha256(Path(out["scene_file"]).read_bytes()).hexdigest()
        except OSError:
            pass
    return out


def size_distribution(sim: Simulation) -> dict:
    """Radius histogram of the debris and the Gaudin-Schuhmann fit to fragments plus debris by mass."""
    from .debris.sizes import fit_gaudin_schuhmann

    ps, fr, model = sim.particles, sim.fracture, sim.model
    radii = ps.host_radius
    hist = {"edges": [], "counts": []}
    if len(radii):
        edges = np.geomspace(radii.min(), radii.max() * (1 + 1e-9), 13)
        counts, edges = np.histogram(radii, bins=edges)
        hist = {"edges": edges.tolist(), "counts": counts.tolist()}
    # Fragments as spheres of their volume (rest volume of their tets).
    alive = fr.alive
    volumes = np.bincount(fr.labels, weights=model.tet_rest_volume[alive]) if len(fr.labels) else np.zeros(0)
    masses = np.bincount(fr.labels, weights=model.tet_mass[alive]) if len(fr.labels) else np.zeros(0)
    frag_r = np.cbrt(3.0 * volumes / (4.0 * np.pi))
    m, r_e = fit_gaudin_schuhmann(np.concatenate([frag_r, radii]), np.concatenate([masses, ps.host_mass]),
                                  finer_mass=fr.dust_mass)
    return {"particle_radius_histogram": hist, "gs_fit": {"m": m, "R_e": r_e}}


def run(scene, *, video=None, metrics=None, size=(1280, 720), fps: int = 30, seconds: float | None = None,
        arch: str = "cpu", progress: bool = True, color: str = "material", frames_dir=None, still=None,
        hud: bool = True, simulation: Simulation | None = None, export=None,
        integrator: str = "explicit") -> RunResult:
    """Simulate `scene`, render every frame offscreen and stream it to `video` (MP4), write `metrics` (JSON).

    Frames are taken at t = k / fps for k = 0 .. floor(seconds * fps), whatever the substep: the last one
    at `seconds` when it falls on a frame time; the JSON's `duration` is the time simulated (the last
    frame's), `requested_seconds` what was asked for.
    `still=T` renders one PNG at simulated time T (to `video`'s path with .png, or `still_path`) instead.
    Ctrl-C or SIGTERM stop the run with status "interrupted", an unstable run with "unstable"; either
    way the video is closed (playable) and the metrics are written. `export` (a path or a list of them)
    also writes the run at the frame times as a USD stage (.usd, .usda, .usdc) or a ParaView series
    (.pvd); an interrupted or unstable run keeps what it exported so far. `integrator` is Simulation's
    (explicit | implicit), when `simulation` is not given.

    >>> import sandbox as sb
    >>> scene = sb.load_scene("wall_impact").build(sb.SceneParams(elements=256))
    >>> result = sb.run(scene, video=None, metrics=None, seconds=0.1, progress=False)
    >>> result.status
    'ok'
    """
    seconds = scene.duration if seconds is None else seconds
    if not (is_real(seconds) and 0 < seconds <= 3600):
        raise BadInput(f"seconds must be in (0, 3600], got {seconds!r}")
    if not (is_integer(fps) and 1 <= fps <= 240):
        raise BadInput(f"fps must be an integer in [1, 240], got {fps!r}")
    if not (isinstance(size, (tuple, list)) and len(size) == 2):
        raise BadInput(f"size must be (width, height) in pixels, got {size!r}")
    width, height = size
    wall_start = time.perf_counter()
    if still is not None and not (is_real(still) and 0 <= still <= 3600):
        raise BadInput(f"still must be a time in [0, 3600] s, got {still!r}")
    if still is not None and frames_dir is not None:
        raise BadInput("frames and still do not go together: a still is one PNG (at the video's path with .png)")
    if still is not None:
        check_output(still_path(video, scene), "still")
    else:
        check_output(video, "video")
        check_output(frames_dir, "frames", folder=True)
    check_output(metrics, "metrics")
    from .export import check_export

    exports = [] if export is None else [export] if isinstance(export, (str, Path)) else list(export)
    for path in exports:
        check_output(check_export(path), "export")
    # Until the run ends, the JSON says so: a killed run leaves no earlier run's "ok" beside a new video.
    _write_json(metrics, {"scene": scene.name, "status": "running"})
    from . import interrupt

    mine = interrupt.install()          # the CLI installed it already; an API call installs it here
    try:
        return _run(scene, sim=simulation, video=video, metrics=metrics, width=width, height=height, fps=fps,
                    seconds=seconds, arch=arch, progress=progress, color=color, frames_dir=frames_dir, still=still,
                    hud=hud, exports=exports, wall_start=wall_start, integrator=integrator)
    finally:
        if mine:
            interrupt.uninstall()


def _run(scene, *, sim, video, metrics, width, height, fps, seconds, arch, progress, color, frames_dir, still, hud,
         exports, wall_start, integrator) -> RunResult:
    from . import interrupt
    from .export import open_export
    from .render.draw import SceneDrawer
    from .render.hud import draw_hud
    from .render.renderer import Renderer

    try:
        interrupt.check()
        sim = sim or Simulation(scene, arch=arch, integrator=integrator)
        interrupt.check()
        drawer = SceneDrawer(sim, color=color)
        renderer = Renderer(width, height)
        view = drawer.view(width, height)
        exporters = [open_export(p, sim, fps=fps, size=(width, height), view=view) for p in exports]
        if progress:
            note = cost_note(sim, still if still is not None else seconds)
            if note:
                print(note, file=sys.stderr)
    except KeyboardInterrupt:
        # Stopped while meshing, building or compiling: no state to draw, so the video is one card that
        # says so (playable), and the JSON says "interrupted".
        return _stopped_early(scene, video if still is None else None, metrics, width, height, fps, wall_start)

    def picture(k: int = 0):
        snap = sim.snapshot()
        now = drawer.view(width, height, sim.time) if drawer.moving else view
        for e in exporters:
            e.write(snap, k, now)
        image = renderer.render(drawer.frame(snap), now)
        if hud:
            lines = [f"{scene.name}", f"t = {sim.time:6.3f} s", f"elements {sim.model.tet_count}   {sim.integrator_text}",
                     f"fragments {len(np.unique(sim.fracture.labels))}   debris {sim.particles.count}"]
            draw_hud(image, lines, stress_range=drawer.stress_range if color == "stress" else None)
        return image

    if still is not None:
        path = Path(still_path(video, scene))
        status = "ok"
        try:
            sim.advance(still)
        except SimulationUnstable as exc:
            print(f"sandbox: {exc}", file=sys.stderr)
            status = "unstable"
        write_png(path, picture())
        for e in exporters:
            e.close()
        result = summary(sim, status=status, wall_seconds=time.perf_counter() - wall_start, timeline=[],
                         duration=seconds)
        _write_json(metrics, result)
        return RunResult(result, still=path, metrics_path=_path(metrics), frames=1, simulation=sim)

    frame_count = math.floor(seconds * fps + 1e-9) + 1
    frames_dir = Path(frames_dir) if frames_dir is not None else None
    if frames_dir is not None:
        frames_dir.mkdir(parents=True, exist_ok=True)
    timeline, status, written = [], "ok", 0
    writer = None
    timing = {"simulate_s": 0.0, "rasterize_s": 0.0, "shade_s": 0.0, "encode_s": 0.0}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=frame_count, unit="frame", desc=scene.name, dynamic_ncols=True)
    try:
        if video is not None:
            from .render.video import VideoWriter

            writer = VideoWriter(video, fps, (width, height))
        for k in range(frame_count):
            if sim.interrupt_requested:
                raise KeyboardInterrupt
            t_frame = k / fps
            t0 = time.perf_counter()
            sim.advance(max(0.0, t_frame - sim.time))
            t1 = time.perf_counter()
            image = picture(k)
            t2 = time.perf_counter()
            if writer is not None:
                writer.write(image)
            if frames_dir is not None:
                write_png(frames_dir / f"frame_{k:05d}.png", image)
            t3 = time.perf_counter()
            timing["simulate_s"] += t1 - t0
            timing["rasterize_s"] += renderer.timing["rasterize_ms"] / 1e3
            timing["shade_s"] += renderer.timing["shade_ms"] / 1e3
            timing["encode_s"] += t3 - t2
            written += 1
            m = sim.metrics()
            timeline.append({"t": sim.time, "fragments": m["fragments"], "debris_particles": m["debris_particles"],
                             "kinetic": m["energy"]["kinetic"], "elastic": m["energy"]["elastic"],
                             "broken_faces": m["broken_faces"]})
            if bar is not None:
                bar.set_postfix_str(f"t={sim.time:.3f}s")
                bar.update(1)
    except KeyboardInterrupt:
        status = "interrupted"
    except SimulationUnstable as exc:
        status = "unstable"
        print(f"\nsandbox: {exc}", file=sys.stderr)
    finally:
        if writer is not None:
            writer.close()
        for e in exporters:
            e.close()
        if bar is not None:
            bar.close()
    result = summary(sim, status=status, wall_seconds=time.perf_counter() - wall_start, timeline=timeline,
                     duration=sim.time)
    result["requested_seconds"] = seconds
    result["frames"] = written
    result["fps"] = fps
    result["size"] = [width, height]
    result["video_codec"] = writer.codec if writer is not None else None
    result["timing"] = timing
    _write_json(metrics, result)
    return RunResult(result, video=_path(video), metrics_path=_path(metrics), frames=written, simulation=sim)


TYPICAL_RATE = 6e6       # element-steps per second of the serial CPU step on this project's 2-core machine


def cost_note(sim: Simulation, seconds: float, threshold: float = 60.0) -> str:
    """A line saying what a run will cost (substeps x elements, and the time at TYPICAL_RATE on the CPU)
    when that is over `threshold` seconds; '' otherwise."""
    substeps = math.ceil(seconds / sim.dt)
    work = substeps * sim.model.tet_count
    estimate = work / TYPICAL_RATE
    if sim.runtime.is_gpu or estimate < threshold:
        return ""
    hours, rest = divmod(estimate, 3600)
    text = f"{hours:.0f} h {rest / 60:.0f} min" if hours else f"{estimate / 60:.1f} min"
    return (f"sandbox: {seconds:g} s at dt {sim.dt:.3g} s is {substeps:,} substeps x {sim.model.tet_count:,} tets = "
            f"{work:.3g} element-steps: about {text} on a CPU like the benchmark's (fewer --elements or "
            f"--seconds cut it)")


def _stopped_early(scene, video, metrics, width, height, fps, wall_start) -> RunResult:
    """The outputs of a run stopped before its simulation existed: a one-frame video saying so and a
    JSON with status "interrupted"."""
    from . import interrupt

    frames = 0
    if video is not None:
        import cv2

        from .render.video import VideoWriter

        card = np.full((height, width, 3), 24, np.uint8)
        text = f"{scene.name}: interrupted ({interrupt.name() or 'SIGINT'}) before the first frame"
        scale = max(0.3, min(1.0, width / (18.0 * len(text))))
        cv2.putText(card, text, (8, height // 2), cv2.FONT_HERSHEY_SIMPLEX, scale, (230, 230, 230), 1, cv2.LINE_AA)
        with VideoWriter(video, fps, (width, height)) as writer:
            writer.write(card)
        frames = 1
    result = {"scene": scene.name, "status": "interrupted", "stopped": "before the first frame",
              "signal": interrupt.name() or "SIGINT", "wall_seconds": time.perf_counter() - wall_start, "frames": frames,
              "timeline": []}
    _write_json(metrics, result)
    return RunResult(result, video=_path(video), metrics_path=_path(metrics), frames=frames)


def check_output(path, what: str, *, folder: bool = False) -> Path | None:
    """Fail before any work if `path` cannot be written: its folder made, the name valid, a file where a
    folder is meant or the other way round. Returns the path (None stays None)."""
    import os

    if path is None:
        return None
    path = Path(path)
    if len(path.name.encode()) > 255:
        raise BadInput(f"{what} {str(path)[:60]}...: the file name is longer than 255 bytes")
    if folder and path.exists() and not path.is_dir():
        raise BadInput(f"{what} {path} is a file, not a folder")
    if not folder and path.is_dir():
        raise BadInput(f"{what} {path} is a folder, not a file")
    parent = path if folder else path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadInput(f"{what} {path}: cannot make its folder ({exc.strerror})") from None
    if not os.access(parent, os.W_OK):
        raise BadInput(f"{what} {path}: its folder {parent} is not writable")
    if not folder and not path.exists():
        # Make and remove the file: some folders pass access() and refuse files (/proc, read-only mounts).
        try:
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))
            os.unlink(path)
        except FileExistsError:
            pass
        except OSError as exc:
            raise BadInput(f"{what} {path}: cannot be written ({exc.strerror})") from None
    return path


def still_path(video, scene) -> Path:
    if video is None:
        return Path("recordings") / f"{scene.name}.png"
    return Path(video).with_suffix(".png")


def write_png(path, image: np.ndarray) -> None:
    import cv2

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), image[:, :, ::-1]):
        raise RuntimeError(f"could not write {path}")


def _path(p):
    return None if p is None else Path(p)


def _write_json(path, data: dict) -> None:
    if path is None:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def clean(o):
        if isinstance(o, float) and not math.isfinite(o):
            return None
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        if isinstance(o, np.generic):
            return clean(o.item())
        return o

    # Written beside and renamed over: a reader (or a run killed mid-write) never sees half a JSON.
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(clean(data), indent=2))
    tmp.replace(path)
