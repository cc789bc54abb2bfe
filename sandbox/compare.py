"""Resolution-comparison experiments: one scene at several element counts, fracture models, strength
scalings and seeds.

Every combination runs in its own worker process (its own Taichi runtime); a failed run is reported and
the others finish. The outputs: each run's video and metrics, a tiled video of all runs at the same
simulated times, compare.json / compare.csv, plots, and a verdict on how much the results vary across
resolutions per variant (fracture model and scaling; SEED.md section 7). Strength scaling applies to the
brittle model only: the cohesive one runs at fixed strength.
"""
from __future__ import annotations

import csv
import json
import math
import os
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from . import runtime
from .errors import BadInput
from .simulation import FRAGMENT_SIEVE

SCALINGS = ("none", "crack_band")
FRACTURES = ("cohesive", "brittle")
CLUSTER_TIMEOUT = 30.0    # s to wait for a Dask scheduler to answer
LABEL = {"cohesive/none": "cohesive", "brittle/none": "brittle, fixed", "brittle/crack_band": "brittle, crack band"}
INTEGRATORS = ("explicit", "implicit", "hybrid")


def variant_label(variant: str) -> str:
    """A variant (fracture/scaling, then /integrator unless explicit) in words."""
    fracture, scaling, *integrator = variant.split("/")
    return LABEL[f"{fracture}/{scaling}"] + "".join(f", {i}" for i in integrator)


def variants(fractures, scalings) -> list[tuple[str, str]]:
    """(fracture model, scaling) pairs to run: scaling varies the brittle model only."""
    out = []
    for f in fractures:
        for s in scalings:
            pair = (f, s if f == "brittle" else "none")
            if pair not in out:
                out.append(pair)
    return out


@dataclass(frozen=True)
class RunSpec:
    scene: str
    elements: int
    fracture: str
    scaling: str
    seed: int
    seconds: float | None
    size: tuple[int, int]
    fps: int
    out: str
    pieces: int | None = None      # render pieces per breakable body; None: as the scene says
    params: tuple = ()             # (name, value text) scene parameters (--param)
    arch: str = "cpu"
    integrator: str = "explicit"   # Simulation's integrator
    threads: int | None = None     # CPU threads of the run (its share of the cores the runs share)

    @property
    def key(self) -> str:
        tail = "" if self.pieces is None else f"_p{self.pieces}"
        tail += "".join(f"_{k}{_slug(v)}" for k, v in self.params)
        tail += "" if self.integrator == "explicit" else f"_{self.integrator}"
        return f"{self.elements}_{self.fracture}_{self.scaling}_s{self.seed}{tail}"

    @property
    def setting(self) -> str:
        """The scene parameters as NAME=VALUE text ('' for none)."""
        return " ".join(f"{k}={v}" for k, v in self.params)

    @property
    def variant(self) -> str:
        return variant_name(self.fracture, self.scaling, self.integrator)


def variant_name(fracture: str, scaling: str, integrator: str = "explicit") -> str:
    return f"{fracture}/{scaling}" + ("" if integrator == "explicit" else f"/{integrator}")


def _slug(text: str) -> str:
    """A parameter value as part of a file name."""
    return "".join(c if c.isalnum() or c in ".-" else "_" for c in text)[:40]


def with_scaling(scene, scaling: str, fracture: str = "brittle"):
    """A copy of the scene with every breakable body's fracture model set to `fracture` and (brittle)
    its strength scaling to `scaling`."""
    from .fracture.criteria import FractureModel, StrengthScaling

    model, mode = FractureModel(fracture), StrengthScaling(scaling)
    if model is FractureModel.COHESIVE:
        mode = StrengthScaling.NONE
    return replace(scene, bodies=[replace(b, fracture=replace(b.fracture, model=model, scaling=mode))
                                  if b.fracture is not None else b for b in scene.bodies])


def _record(spec: RunSpec, **more) -> dict:
    return {"key": spec.key, "elements_requested": spec.elements, "fracture": spec.fracture,
            "scaling": spec.scaling, "integrator": spec.integrator, "variant": spec.variant, "seed": spec.seed,
            "pieces": spec.pieces,
            "params": dict(spec.params), "setting": spec.setting, **more}


def run_remote(spec: RunSpec) -> dict:
    """One run on a cluster worker, whose disk the client may not share: it runs into a temporary folder
    and returns its files' bytes with the record (`files`), for the client to write into the output."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="sandbox_run_") as tmp:
        record = run_one(replace(spec, out=tmp))
        record["files"] = {p.name: p.read_bytes() for p in Path(tmp).iterdir() if p.is_file()}
    return record


def run_one(spec: RunSpec) -> dict:
    """One run, in a worker process: the summary metrics, or the error that stopped it."""
    start = time.perf_counter()
    record = _record(spec)
    try:
        from .run import run
        from .scene import SceneParams, with_pieces
        from .scenes import build_scene, load_scene

        if spec.threads is not None and spec.arch == "cpu":
            runtime.ensure(spec.arch, threads=spec.threads)
        params = SceneParams(elements=spec.elements, seed=spec.seed, values=dict(spec.params))
        scene = with_scaling(build_scene(load_scene(spec.scene), params), spec.scaling, spec.fracture)
        if spec.pieces is not None:
            scene = with_pieces(scene, spec.pieces)
        out = Path(spec.out)
        result = run(scene, video=out / f"{spec.key}.mp4", metrics=out / f"{spec.key}.json", size=spec.size,
                     fps=spec.fps, seconds=spec.seconds, progress=False, hud=False, arch=spec.arch,
                     integrator=spec.integrator)
        m = result.metrics
        record.update(status=m["status"], metrics=m)
    except Exception as exc:   # reported, never fatal to the other runs
        record.update(status="failed", error=f"{type(exc).__name__}: {exc}",
                      traceback=traceback.format_exc(limit=3))
    record["wall_s"] = time.perf_counter() - start
    return record


def _row(record: dict) -> dict:
    m = record.get("metrics") or {}
    gs = m.get("gs_fit") or {}
    spent = (m.get("energy") or {}).get("dissipated") or {}
    return {
        "run": record["key"], "elements_requested": record["elements_requested"], "elements": m.get("elements"),
        "fracture": record["fracture"], "scaling": record["scaling"],
        "integrator": record.get("integrator", "explicit"), "variant": record["variant"],
        "seed": record["seed"], "pieces": record.get("pieces"), "drawn_pieces": m.get("pieces"),
        "setting": record.get("setting", ""),
        **{f"param_{k}": v for k, v in (record.get("params") or {}).items()},
        "status": record["status"],
        "fragments": m.get("fragments"), "large_fragments": m.get("large_fragments"),
        "largest_fragment_fraction": m.get("largest_fragment_fraction"),
        "gs_m": gs.get("m"), "crack_area": m.get("crack_area"), "broken_faces": m.get("broken_faces"),
        "first_fracture_time": m.get("first_fracture_time"), "debris_particles": m.get("debris_particles"),
        "mass_error": m.get("mass_error"), "fracture_energy": spent.get("fracture"),
        "crushing_energy": spent.get("crushing"), "damping_energy": spent.get("damping"),
        "wall_s": round(record["wall_s"], 2), "threads": (m.get("provenance") or {}).get("threads"),
        "error": record.get("error", ""),
    }


def verdict(rows: list[dict], variant: str, setting: str = "") -> dict:
    """How much fragments (all, and those of at least FRAGMENT_SIEVE of the mass), fitted m, crack area and
    fracture energy vary across the (up to) three finest
    resolutions: max / min of the seed means (of one variant at one setting of the scene parameters)."""
    ok = [r for r in rows if r["variant"] == variant and r["status"] == "ok" and r.get("setting", "") == setting]
    counts = sorted({r["elements_requested"] for r in ok})[-3:]
    fracture, scaling, *integrator = variant.split("/")
    out = {"variant": variant, "fracture": fracture, "scaling": scaling, "integrator": (integrator or ["explicit"])[0],
           "setting": setting, "resolutions": counts}
    for key in ("fragments", "large_fragments", "gs_m", "crack_area", "fracture_energy"):
        means = [np.mean([r[key] for r in ok if r["elements_requested"] == n and r[key] is not None] or [np.nan])
                 for n in counts]
        means = [x for x in means if np.isfinite(x)]
        out[f"{key}_ratio"] = (max(means) / min(means)) if len(means) >= 2 and min(means) > 0 else None
    return out


def tile_videos(records: list[dict], out_path: Path, size: tuple[int, int], fps: int, frames: int) -> int:
    """All runs side by side (a grid of at most 4 columns), each tile labelled; frame k of every tile is
    the same simulated time k / fps. A failed run is a dark tile saying so. Returns frames written."""
    import cv2

    from .render.video import VideoWriter

    w, h = size
    cols = min(4, len(records))
    rows = math.ceil(len(records) / cols)
    caps = [cv2.VideoCapture(str(Path(r["video"]))) if r.get("video") else None for r in records]
    last = [np.zeros((h, w, 3), np.uint8) for _ in records]
    written = 0
    with VideoWriter(out_path, fps, (cols * w, rows * h)) as writer:
        for _ in range(frames):
            canvas = np.zeros((rows * h, cols * w, 3), np.uint8)
            for i, (record, cap) in enumerate(zip(records, caps)):
                if cap is not None:
                    ok, frame = cap.read()
                    if ok:
                        last[i] = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)   # a finished run holds its last frame
                tile = last[i].copy()
                label = f"{record['elements_requested']} tets / {variant_label(record['variant'])}"
                if record.get("pieces"):
                    label = f"{record['elements_requested']} tets + {record['pieces']} pieces"
                if record.get("setting"):
                    label += f" / {record['setting']}"
                if record.get("wall_s"):
                    label += f" / {record['wall_s']:.0f} s"
                if record["status"] == "failed":
                    label += " / FAILED"
                cv2.rectangle(tile, (0, 0), (w, 18), (0, 0, 0), -1)
                cv2.putText(tile, label, (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
                r, c = divmod(i, cols)
                canvas[r * h:(r + 1) * h, c * w:(c + 1) * w] = tile
            writer.write(canvas)
            written += 1
    for cap in caps:
        if cap is not None:
            cap.release()
    return written


def plot(records: list[dict], rows: list[dict], out: Path, law_m: float = 0.8) -> list[Path]:
    """The comparison plots as PNG; returns their paths. `law_m`: the Gaudin-Schuhmann exponent drawn
    beside the fragment-mass distributions (the scene's debris m)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .debris.sizes import mass_passing

    paths = []
    kinds = list(dict.fromkeys(r["variant"] for r in rows))

    def save(fig, ax, name: str, xlabel: str, ylabel: str, legend_size=None):
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=legend_size)
        fig.tight_layout()
        path = out / f"{name}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)

    def versus(key: str, ylabel: str, name: str):
        fig, ax = plt.subplots(figsize=(6, 4))
        for s in kinds:
            ok = [r for r in rows if r["variant"] == s and r["status"] == "ok" and r[key] is not None]
            counts = sorted({r["elements_requested"] for r in ok})
            if not counts:
                continue
            vals = [[r[key] for r in ok if r["elements_requested"] == n] for n in counts]
            ax.errorbar(counts, [np.mean(v) for v in vals], yerr=[np.std(v) for v in vals], marker="o",
                        capsize=3, label=variant_label(s))
        ax.set_xscale("log", base=2)
        save(fig, ax, name, "elements (requested)", ylabel)

    versus("fragments", "fragments", "fragments_vs_elements")
    versus("largest_fragment_fraction", "largest fragment / total mass", "largest_fragment_vs_elements")
    versus("gs_m", "fitted Gaudin-Schuhmann m", "gs_m_vs_elements")
    versus("crack_area", "crack area [m^2]", "crack_area_vs_elements")
    versus("first_fracture_time", "time of first fracture [s]", "first_fracture_vs_elements")
    versus("fracture_energy", "fracture energy spent [J]", "fracture_energy_vs_elements")
    versus("crushing_energy", "crushing energy spent [J]", "crushing_energy_vs_elements")

    # Fragment-mass cumulative distributions per run, against the law's mass-passing curve.
    fig, ax = plt.subplots(figsize=(6, 4))
    for rec in records:
        m = rec.get("metrics")
        if not m or not m.get("fragment_masses"):
            continue
        masses = np.sort(np.array(m["fragment_masses"]))
        total = float(m["total_mass"])
        passing = np.cumsum(masses) / total
        ax.step(masses, passing, where="post", label=f"{rec['elements_requested']} / {variant_label(rec['variant'])}")
    largest = max((max(r["metrics"]["fragment_masses"]) for r in records
                   if r.get("metrics") and r["metrics"].get("fragment_masses")), default=None)
    if largest is not None:
        mm = np.logspace(np.log10(largest) - 4, np.log10(largest), 50)
        # Gaudin-Schuhmann mass passing F(R) = (R / R_max)^m (SEED.md section 5), with R ~ mass^(1/3).
        ax.plot(mm, mass_passing((mm / largest) ** (1 / 3), r_max=1.0, r_dust=1e-3, m=law_m), "k--",
                label=f"G-S law, m={law_m:.2f}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    save(fig, ax, "fragment_mass_cdf", "fragment mass [kg]", "mass fraction in fragments up to this mass", 7)

    fig, ax = plt.subplots(figsize=(6, 4))
    for rec in records:
        line = (rec.get("metrics") or {}).get("timeline") or []
        if line:
            ax.plot([p["t"] for p in line], [p["kinetic"] for p in line],
                    label=f"{rec['elements_requested']} / {variant_label(rec['variant'])}")
    save(fig, ax, "kinetic_energy", "time [s]", "kinetic energy [J]", 7)
    return paths


def _settings(module, params: dict) -> list[tuple]:
    """Every combination of the swept scene parameters as ((name, value text), ...), each value checked
    by building the scene with it (an unknown name or a bad value is a BadInput before any run)."""
    import itertools

    from .scene import SceneParams
    from .scenes import build_scene

    params, names = dict(params), list(params)
    for name in names:
        values = params[name]
        if isinstance(values, (str, int, float)):
            values = [values]
        params[name] = [str(v) for v in values]
        if not params[name]:
            raise BadInput(f"--param {name}: give at least one value")
        for value in params[name]:
            build_scene(module, SceneParams(elements=64, values={name: value}))
    return [tuple(zip(names, combo)) for combo in itertools.product(*(params[n] for n in names))]


def _finished(out: Path, spec: RunSpec) -> dict | None:
    """The record of a run already done in `out` (its JSON says "ok" and its video is there), or None."""
    path, video = out / f"{spec.key}.json", out / f"{spec.key}.mp4"
    try:
        metrics = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if metrics.get("status") != "ok" or not video.is_file():
        return None
    return _record(spec, status="ok", metrics=metrics, wall_s=float(metrics.get("wall_seconds", 0.0)), resumed=True)


def _completed(futures: dict, pool):
    """The futures as they finish, polling Ctrl-C / SIGTERM every half second. Once a stop is asked
    for, the runs not yet finished are cancelled (local workers are terminated) and come out failed,
    so the report of what did finish is still written."""
    import concurrent.futures as cf

    from . import interrupt

    pending = set(futures)
    while pending:
        done, pending = cf.wait(pending, timeout=0.5, return_when=cf.FIRST_COMPLETED)
        yield from done
        if interrupt.requested() and pending:
            for f in pending:
                f.cancel()
            for process in list(getattr(pool, "_processes", {}).values()):   # a local pool's workers
                process.terminate()
            yield from pending
            return


class _executor:
    """The pool the runs go to, with the function each runs: spawned local processes (`jobs` of them)
    running `run_one`, or a Dask cluster's executor running `run_remote`."""

    def __init__(self, cluster: str | None, jobs: int):
        self.cluster, self.jobs, self.client = cluster, jobs, None

    def __enter__(self):
        if self.cluster is None:
            import multiprocessing

            self.pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=multiprocessing.get_context("spawn"))
            return self.pool, run_one
        try:
            from distributed import Client
        except ImportError:
            raise BadInput("--cluster needs Dask distributed: pip install -e '.[cluster]'") from None
        try:
            self.client = Client(self.cluster, timeout=CLUSTER_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as exc:
            raise BadInput(f"--cluster {self.cluster}: no Dask scheduler answers there ({exc})") from None
        self.pool = self.client.get_executor(pure=False)
        return self.pool, run_remote

    def __exit__(self, *exc):
        from . import interrupt

        if self.client is None:
            self.pool.shutdown(wait=not interrupt.requested(), cancel_futures=True)
        else:
            self.pool.shutdown(wait=not interrupt.requested())
        if self.client is not None:
            self.client.close()
        return False


def compare(scene: str, elements=(64, 256, 1024, 4096, 16384), scalings=SCALINGS, seeds=(0,), seconds=None,
            size=(320, 180), fps: int = 30, out=None, jobs: int | None = None, echo=print,
            fractures=FRACTURES, pieces=(None,), params: dict | None = None, cluster: str | None = None,
            resume: bool = False, arch: str = "cpu", progress: bool = True, integrators=("explicit",)) -> dict:
    """Run every (elements x variant x seed x pieces) combination and write the comparison into `out`; the
    variants are the fracture models, the brittle one at every scaling (`variants`); `pieces` are render
    piece counts per breakable body (None: as the scene says, 0: none); `params` maps scene parameter
    names to the values to sweep (text or typed), every combination run (a cartesian product).

    `cluster`: the address of a Dask distributed scheduler; every run is then a task there (its
    workers need sandbox installed and one thread each: Taichi's runtime is one per process), and the
    files each run writes come back to `out`. `resume`: keep the runs whose JSON in `out` says "ok"
    (with their video) instead of running them again. `arch` is passed to every run. `integrators`:
    Simulation's integrators to run each variant with (another axis)."""
    from .scenes import load_scene

    from .scene import SceneParams
    from .scenes import build_scene

    module = load_scene(scene)         # a bad scene name fails here, before any worker starts
    name = Path(module.__file__).stem
    probe = build_scene(module, SceneParams(elements=64))
    law_m = next((b.debris.m for b in probe.bodies if b.fracture is not None and b.debris is not None), 0.8)
    for s in scalings:
        if s not in SCALINGS:
            raise BadInput(f"scaling must be among {', '.join(SCALINGS)}, got {s!r}")
    for f in fractures:
        if f not in FRACTURES:
            raise BadInput(f"fracture must be among {', '.join(FRACTURES)}, got {f!r}")
    integrators = tuple(dict.fromkeys(integrators))
    for i in integrators:
        if i not in INTEGRATORS:
            raise BadInput(f"integrator must be among {', '.join(INTEGRATORS)}, got {i!r}")
    pairs = variants(fractures, scalings)
    runs = [(f, s, i) for f, s in pairs for i in integrators]
    from .pieces import COUNTS

    pieces = tuple(dict.fromkeys(pieces))
    for p in pieces:
        if p is not None and (isinstance(p, bool) or not isinstance(p, int) or not 0 <= p <= COUNTS[1]):
            raise BadInput(f"pieces must be integers in [0, {COUNTS[1]}], got {p!r}")
    from .run import check_output

    if out is not None and not str(out).strip():
        raise BadInput("--out must be a folder path, got ''")
    out = check_output(Path(out) if out is not None else Path("recordings") / f"{name}_compare", "--out",
                       folder=True)
    jobs = jobs or os.cpu_count() or 1
    settings = _settings(module, params or {})
    # Each local worker takes its share of the cores (the step's threads spin while they wait for each
    # other, so more threads than cores would slow every run); a cluster's workers are one thread each.
    threads = 1 if cluster else max(1, runtime.default_threads() // jobs)
    specs = [RunSpec(scene, int(n), f, s, int(seed), seconds, tuple(size), fps, str(out), p, setting, arch, i,
                     threads) for n in elements for f, s, i in runs for seed in seeds for p in pieces
             for setting in settings]
    axis = "" if pieces == (None,) else f" x pieces {', '.join(map(str, pieces))}"
    axis += "".join(f" x {k} {', '.join(map(str, v))}" for k, v in (params or {}).items())
    echo(f"compare {name}: {len(specs)} runs ({', '.join(map(str, elements))} elements x "
         f"{'; '.join(variant_label(variant_name(*run)) for run in runs)} "
         f"x seeds {', '.join(map(str, seeds))}{axis}) on {jobs} worker(s) -> {out}")
    records = {}
    start = time.perf_counter()
    from tqdm import tqdm

    todo = []
    for spec in specs:
        done = _finished(out, spec) if resume else None
        if done is not None:
            records[spec.key] = done
        else:
            todo.append(spec)
    if resume:
        echo(f"  resuming: {len(records)} of {len(specs)} runs already ok in {out}")
    bar = tqdm(total=len(specs), initial=len(records), unit="run", desc=name, disable=None if progress else True,
               leave=False)
    from . import interrupt

    with _executor(cluster, jobs) as (pool, task):
        futures = {pool.submit(task, spec): spec for spec in todo}
        for future in _completed(futures, pool):
            spec = futures[future]
            try:
                record = future.result()
            except Exception as exc:   # the worker itself died, or the run was stopped
                stopped = interrupt.requested()
                record = _record(spec, status="interrupted" if stopped else "failed",
                                 error="interrupted before it finished" if stopped else f"worker died: {exc}",
                                 wall_s=0.0)
            for fname, data in record.pop("files", {}).items():     # a cluster run's files come back here
                (out / fname).write_bytes(data)
            records[spec.key] = record
            bar.update(1)
            status = record["status"] if record["status"] != "failed" else f"FAILED ({record['error']})"
            with_p = ("" if spec.pieces is None else f", {spec.pieces} pieces") + (f", {spec.setting}" if spec.params else "")
            echo(f"  [{len(records)}/{len(specs)}] {spec.elements} tets{with_p}, {variant_label(spec.variant)}, seed {spec.seed}: "
                 f"{status} in {record['wall_s']:.0f} s")
    bar.close()
    ordered = [records[s.key] for s in specs]
    for rec in ordered:
        video = out / f"{rec['key']}.mp4"
        rec["video"] = str(video) if rec["status"] != "failed" and video.is_file() else None
    rows = [_row(r) for r in ordered]
    frame_counts = [r["metrics"]["frames"] for r in ordered if r.get("metrics")]
    frames = max(frame_counts) if frame_counts else 0
    tiled = out / "compare.mp4"
    tiled_frames = tile_videos(ordered, tiled, tuple(size), fps, frames) if frames else 0
    ok_runs = sum(r["status"] == "ok" for r in ordered)
    plots = plot(ordered, rows, out, law_m) if ok_runs else []    # nothing to plot when every run failed
    verdicts = [verdict(rows, variant_name(*run), " ".join(f"{k}={v}" for k, v in setting))
                for run in runs for setting in settings]
    report = {"scene": name, "seconds": seconds, "fps": fps, "size": list(size), "jobs": jobs, "threads_per_run": threads,
              "runs_ok": ok_runs, "runs_not_ok": len(ordered) - ok_runs,
              "wall_s": time.perf_counter() - start, "tiled_video": str(tiled) if tiled_frames else None,
              "tiled_frames": tiled_frames, "plots": [str(p) for p in plots], "verdicts": verdicts,
              "runs": [{**row, "metrics_file": str(out / f"{r['key']}.json") if r.get("metrics") else None,
                        "video": r.get("video")} for row, r in zip(rows, ordered)]}
    (out / "compare.json").write_text(json.dumps(report, indent=2))
    with open(out / "compare.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        writer.writeheader()
        writer.writerows(rows)
    echo("")
    echo(f"{'elements':>9} {'pieces':>6} {'variant':>20} {'seed':>4} {'status':>8} {'frags':>6} {'largest':>8} "
         f"{'G-S m':>6} {'crack m^2':>9} {'t_first':>8} {'G_f J':>8} {'crush J':>8} {'wall s':>7}")

    def fmt(v, spec):
        return format(v, spec) if isinstance(v, (int, float)) else "-"

    for r in rows:
        echo(f"{r['elements_requested']:>9} {fmt(r['drawn_pieces'], 'd'):>6} {variant_label(r['variant']):>20} {r['seed']:>4} "
             f"{r['status']:>8} {fmt(r['fragments'], 'd'):>6} {fmt(r['largest_fragment_fraction'], '.3f'):>8} "
             f"{fmt(r['gs_m'], '.2f'):>6} {fmt(r['crack_area'], '.3f'):>9} {fmt(r['first_fracture_time'], '.4f'):>8} "
             f"{fmt(r['fracture_energy'], '.1f'):>8} {fmt(r['crushing_energy'], '.1f'):>8} {r['wall_s']:>7.0f}")
    for v in verdicts:
        res = ", ".join(map(str, v["resolutions"])) or "none"
        at = f" at {v['setting']}" if v["setting"] else ""
        echo(f"verdict, {variant_label(v['variant'])}{at}: over {res} elements the fragment count varies "
             f"{fmt(v['fragments_ratio'], '.2f')}x (max/min; those of at least {100 * FRAGMENT_SIEVE:g}% of the mass "
             f"{fmt(v['large_fragments_ratio'], '.2f')}x), the crack area {fmt(v['crack_area_ratio'], '.2f')}x, "
             f"the fracture energy {fmt(v['fracture_energy_ratio'], '.2f')}x and the fitted m "
             f"{fmt(v['gs_m_ratio'], '.2f')}x")
    echo(f"{ok_runs} of {len(ordered)} runs ok" + ("" if ok_runs == len(ordered) else
         f"; {len(ordered) - ok_runs} failed, unstable or interrupted (see their status above)"))
    echo(f"wrote {out / 'compare.json'}, {out / 'compare.csv'}, {tiled if tiled_frames else 'no tiled video'}, "
         f"{len(plots)} plots")
    return report
