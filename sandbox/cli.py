"""The `sandbox` command line: render, compare, play, scenes, bench.

Exit status: 0 on success, 2 on bad input (`errors.BadInput`: one line naming the bad value), 1 for a
failed run, a failed check, an interrupt, or a failure inside sandbox (which keeps its traceback).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from .errors import BadInput


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise BadInput(message)


def _ints(minimum: int, what: str):
    """An argparse type: comma-separated integers, each at least `minimum`."""
    def parse(text: str) -> list[int]:
        try:
            values = [int(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
        if not values or any(v < minimum for v in values):
            raise argparse.ArgumentTypeError(f"{what} must be integers >= {minimum}, got {text!r}")
        return values
    return parse


_int_list = _ints(5, "element counts")
_seed_list = _ints(0, "seeds")
_piece_list = _ints(0, "piece counts")


def _name_list(text: str) -> list[str]:
    values = [v.strip() for v in text.split(",") if v.strip()]
    if not values:
        raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
    return values


def _param(text: str) -> tuple[str, str]:
    """An argparse type: NAME=VALUE (a scene parameter; compare splits VALUE at commas)."""
    name, eq, value = text.partition("=")
    name = name.strip()
    if not eq or not name.isidentifier() or not value.strip():
        raise argparse.ArgumentTypeError(f"--param must be NAME=VALUE like speed=40, got {text!r}")
    return name, value.strip()


def _params(pairs) -> dict:
    """--param pairs as a dict; a name given twice is bad input."""
    out = {}
    for name, value in pairs or ():
        if name in out:
            raise BadInput(f"--param {name} given twice")
        out[name] = value
    return out


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--size must be WIDTHxHEIGHT like 1280x720, got {text!r}") from None
    if not (16 <= w <= 7680 and 16 <= h <= 4320):
        raise argparse.ArgumentTypeError(f"--size must be within 16x16 and 7680x4320, got {text!r}")
    return w, h


def _positive(kind):
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not (value > 0 and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
        return value
    return parse


def _nonnegative_int(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    from .scenes import DEFAULT_SCENE

    parser = _Parser(prog="sandbox", description="Destruction-simulation sandbox: FEM bodies that break.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    render = sub.add_parser("render", help="simulate a scene and record it to MP4 (and a metrics JSON)")
    render.add_argument("scene", nargs="?", default=DEFAULT_SCENE, help=f"name under scenes/ or a path (default {DEFAULT_SCENE})")
    render.add_argument("--elements", type=_positive(int), help="elements per body (the scene's default otherwise)")
    render.add_argument("--seed", type=_nonnegative_int, default=0)
    render.add_argument("--seconds", type=_positive(float), help="simulated seconds (default: the scene's duration)")
    render.add_argument("--fps", type=_positive(int), default=30)
    render.add_argument("--size", type=_size, default=(1280, 720), help="WIDTHxHEIGHT (default 1280x720)")
    render.add_argument("--out", help="output MP4 path (default recordings/<scene>.mp4)")
    render.add_argument("--color", choices=("material", "stress", "fragments"), default="material")
    render.add_argument("--frames", metavar="DIR", help="also write every frame as PNG into DIR")
    render.add_argument("--still", type=float, metavar="T", help="render one PNG at simulated time T, no video")
    render.add_argument("--no-hud", action="store_true", help="hide the text overlay")
    render.add_argument("--check", action="store_true", help="run the scene's check(result); exit 1 if it fails")
    render.add_argument("--arch", choices=("cpu", "cuda", "vulkan", "auto"), default="cpu")
    render.add_argument("--integrator", choices=("explicit", "implicit", "hybrid"), default="explicit",
                        help="explicit (stress waves; the default), implicit (backward Euler at 1/120 s: slow "
                             "loading) or hybrid (implicit while nothing happens)")
    render.add_argument("--export", action="append", metavar="PATH",
                        help="also write the run as a USD stage (.usd/.usda/.usdc) or a ParaView series (.pvd); repeatable")
    render.add_argument("--param", type=_param, action="append", metavar="NAME=VALUE",
                        help="set a scene parameter (repeatable; `sandbox scenes --params` lists them)")
    render.add_argument("--pieces", type=_nonnegative_int, metavar="N",
                        help="draw each breakable body as N pre-split pieces (0: none; default: as the scene says)")

    scenes = sub.add_parser("scenes", help="list the scenes with their descriptions")
    scenes.add_argument("--params", action="store_true", help="also list each scene's parameters and defaults")

    bench = sub.add_parser("bench", help="measure the explicit step (million element-steps per second, against "
                                         "this machine's floor) and the rest of the pipeline")
    bench.add_argument("--elements", type=_int_list, default=None, help="comma-separated (default 1024,4096,16384,65536)")
    bench.add_argument("--json", default="recordings/bench.json", help="where to write the JSON (default recordings/bench.json)")
    bench.add_argument("--seconds", type=_positive(float), default=1.0, help="time per measurement")
    bench.add_argument("--arch", choices=("cpu", "cuda", "vulkan", "auto"), default="cpu")
    bench.add_argument("--no-render", action="store_true", help="skip the renderer benchmark")
    bench.add_argument("--no-fracture", action="store_true", help="skip the fracture benchmark")
    bench.add_argument("--no-contact", action="store_true", help="skip the body-contact benchmark")
    bench.add_argument("--no-play", action="store_true", help="skip the play-window benchmark")
    bench.add_argument("--meshing", action="store_true",
                       help="the meshing benchmark instead: 12 generated surfaces at 512, 2048 and 8192 tets "
                            "(and fTetWild's meshes of them, if pytetwild is installed)")
    bench.add_argument("--no-ftetwild", action="store_true", help="with --meshing: skip fTetWild (slow: 20-90 s a mesh)")
    bench.add_argument("--render-run", nargs="?", const="wall_impact", default=None, metavar="SCENE",
                       help="instead: `sandbox render` of SCENE (default wall_impact) at its defaults (or the first "
                            "--elements), timed end to end and by part (step, particles, contact lists, fracture "
                            "passes, frames, kernel compilation)")

    compare = sub.add_parser("compare", help="the same scene at several resolutions and strength scalings")
    compare.add_argument("scene", nargs="?", default=DEFAULT_SCENE, help=f"name under scenes/ or a path (default {DEFAULT_SCENE})")
    compare.add_argument("--elements", type=_int_list, default=(64, 256, 1024, 4096, 16384),
                         help="comma-separated element counts (default 64,256,1024,4096,16384)")
    compare.add_argument("--scaling", type=_name_list, default=("none", "crack_band"),
                         help="comma-separated strength scalings of the brittle model: none, crack_band (default both)")
    compare.add_argument("--fracture", type=_name_list, default=("cohesive", "brittle"),
                         help="comma-separated fracture models: cohesive, brittle (default both)")
    compare.add_argument("--integrator", type=_name_list, default=("explicit",),
                         help="comma-separated integrators, an axis: explicit, implicit, hybrid (default explicit)")
    compare.add_argument("--seeds", type=_seed_list, default=(0,), help="comma-separated seeds (default 0)")
    compare.add_argument("--seconds", type=_positive(float), help="simulated seconds (default: the scene's duration)")
    compare.add_argument("--size", type=_size, default=(320, 180), help="tile WIDTHxHEIGHT (default 320x180)")
    compare.add_argument("--fps", type=_positive(int), default=30)
    compare.add_argument("--out", help="output folder (default recordings/<scene>_compare/)")
    compare.add_argument("--jobs", type=_positive(int), help="worker processes (default: the number of cores)")
    compare.add_argument("--cluster", metavar="ADDRESS", help="run every run on a Dask scheduler (tcp://host:8786)")
    compare.add_argument("--resume", action="store_true", help="keep the runs already ok in the output folder")
    compare.add_argument("--arch", choices=("cpu", "cuda", "vulkan", "auto"), default="cpu")
    compare.add_argument("--param", type=_param, action="append", metavar="NAME=V1,V2",
                         help="sweep a scene parameter over comma-separated values (repeatable: a cartesian product)")
    compare.add_argument("--pieces", type=_piece_list, default=None,
                         help="comma-separated render-piece counts per breakable body, an axis (0: none; default: "
                              "as the scene says)")
    play = sub.add_parser("play", help="the live simulation in a window: click to shoot, h for the keys")
    play.add_argument("scene", nargs="?", default=DEFAULT_SCENE, help=f"name under scenes/ or a path (default {DEFAULT_SCENE})")
    play.add_argument("--elements", type=_positive(int),
                      help="elements per body (default: the scene's default, at most 1024)")
    play.add_argument("--size", type=_size, default=(800, 450), help="window WIDTHxHEIGHT (default 800x450)")
    play.add_argument("--frames", type=_positive(int), help="quit after N frames (for automation)")
    play.add_argument("--fps", type=_positive(int), default=24, help="frame rate aimed at (default 24)")
    play.add_argument("--seed", type=_nonnegative_int, default=0)
    play.add_argument("--param", type=_param, action="append", metavar="NAME=VALUE", help="set a scene parameter")
    play.add_argument("--arch", choices=("cpu", "cuda", "vulkan", "auto"), default="cpu")
    play.add_argument("--integrator", choices=("hybrid", "explicit", "implicit"), default="hybrid",
                      help="hybrid (the default: implicit while nothing happens, explicit for impacts and "
                           "cracks), explicit or implicit")
    return parser


def main(argv=None) -> int:
    from . import interrupt

    # First of all: Ctrl-C and SIGTERM become a request to stop at the next safe point, from parsing and
    # meshing on, for every command (sandbox.interrupt).
    mine = interrupt.install()
    try:
        return _main(argv)
    finally:
        if mine:
            interrupt.uninstall()


def _main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command == "scenes":
            return _scenes(args.params)
        if args.command == "bench":
            from . import bench

            if args.meshing:
                bench.run_meshing(json_path=args.json, ftetwild=not args.no_ftetwild)
                return 0
            if args.render_run:
                bench.run_render_run(json_path=args.json, scene=args.render_run,
                                     elements=args.elements[0] if args.elements else None, arch=args.arch)
                return 0
            bench.run(elements=args.elements or bench.DEFAULT_ELEMENTS, arch=args.arch, json_path=args.json,
                      seconds=args.seconds, render=not args.no_render, fracture=not args.no_fracture,
                      contact=not args.no_contact, play=not args.no_play)
            return 0
        if args.command == "render":
            return _render(args)
        if args.command == "compare":
            from .compare import compare

            report = compare(args.scene, elements=args.elements, scalings=args.scaling, fractures=args.fracture,
                    seeds=args.seeds, seconds=args.seconds, size=args.size, fps=args.fps, out=args.out, jobs=args.jobs,
                    pieces=args.pieces or (None,), cluster=args.cluster, resume=args.resume, arch=args.arch,
                    integrators=args.integrator,
                    params={k: [v.strip() for v in value.split(",") if v.strip()] for k, value in _params(args.param).items()})
            return 0 if report["runs_not_ok"] == 0 else 1
        if args.command == "play":
            return _play(args)
    except BadInput as exc:
        print(f"sandbox: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sandbox: interrupted", file=sys.stderr)
        return 1
    return 1


def _render(args) -> int:
    """`sandbox render`: load the scene, run it, print where the outputs went."""
    from .run import run
    from .scene import SceneParams
    from .scenes import build_scene, load_scene

    module = load_scene(args.scene)
    elements = args.elements or getattr(module, "DEFAULT_ELEMENTS", 4096)
    try:
        params = SceneParams(elements=elements, seed=args.seed, values=_params(args.param))
    except BadInput as exc:
        raise BadInput(f"scene {args.scene}: {exc}") from None
    scene = build_scene(module, params)
    if args.pieces is not None:
        from .pieces import COUNTS
        from .scene import with_pieces

        if args.pieces > COUNTS[1]:
            raise BadInput(f"--pieces must be in [0, {COUNTS[1]}], got {args.pieces}")
        scene = with_pieces(scene, args.pieces)
    if args.out is not None and not args.out.strip():
        raise BadInput("--out must be a path ending in .mp4 (or .png with --still), got ''")
    out = Path(args.out) if args.out else Path("recordings") / f"{scene.name}.mp4"
    if out.suffix.lower() != ".mp4" and args.still is None:
        raise BadInput(f"--out must end in .mp4, got {str(out)!r}")
    if args.still is not None and not (0 <= args.still <= 3600):
        raise BadInput(f"--still must be a time in [0, 3600] s, got {args.still}")
    if args.still is not None and args.frames is not None:
        raise BadInput("--frames and --still do not go together: --still writes one PNG at --out")
    from .run import check_output

    check_output(out, "--out")
    check_output(out.with_suffix(".json"), "--out (its JSON)")
    for path in args.export or ():
        from .export import check_export

        check_output(check_export(path), "--export")
    check_output(args.frames, "--frames", folder=True)
    result = run(scene, video=out, metrics=out.with_suffix(".json"), size=args.size, fps=args.fps,
                 seconds=args.seconds, arch=args.arch, progress=True, color=args.color, frames_dir=args.frames,
                 still=args.still, hud=not args.no_hud, export=args.export, integrator=args.integrator)
    if result.still is not None:
        print(f"still:   {result.still}")
    else:
        print(f"video:   {result.video}  ({result.frames} frames, {result.metrics.get('video_codec')})")
    print(f"metrics: {result.metrics_path}")
    for path in args.export or ():
        print(f"export:  {path}")
    if result.status != "ok":
        print(f"status:  {result.status}", file=sys.stderr)
        return 1
    if args.check:
        check = getattr(module, "check", None)
        if check is None:
            print(f"scene {args.scene} defines no check(result)", file=sys.stderr)
            return 1
        try:
            check(result)
        except AssertionError as exc:
            print(f"check failed: {exc}", file=sys.stderr)
            return 1
        print("check:   passed")
    return 0


def _play(args) -> int:
    """`sandbox play`: refuse without a display (exit 2), else play and print the session's figures."""
    from .interactive import Player, speed_text

    player = Player(args.scene, elements=args.elements, size=args.size, arch=args.arch, seed=args.seed,
                    frames=args.frames, fps=args.fps, params=_params(args.param), integrator=args.integrator)
    s = player.run()          # opens the window first; a scene whose build fails raises before a frame
    print(f"played {s['frames']} frames in {s['wall_s']:.1f} s ({s['fps']:.1f} fps) at {s['elements']} tets; "
          f"simulated {s['simulated_s']:.3f} s ({speed_text(s['sim_wall_ratio'])}), {s['shots']} shots")
    for path in player.saved:
        print(f"saved:   {path}")
    return 0


def _scenes(params: bool = False) -> int:
    from .scenes import describe, load_scene, scene_names, scene_parameters

    names = scene_names()
    width = max((len(n) for n in names), default=0)
    for name in names:
        try:
            module = load_scene(name)
            text = describe(module)
            rows = scene_parameters(module) if params else []
        except BadInput as exc:
            text, rows = f"(broken: {exc})", []
        print(f"{name:<{width}}  {text}")
        for row in rows:
            setting = f"--param {row['name']}={row['default']}"
            print(f"{'':<{width}}    {setting:<30} {row['description']}")
    return 0
