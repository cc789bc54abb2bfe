"""Finding and loading scene scripts: a path to a .py file, or the name of a scene shipped with sandbox.

The repository's scenes/ folder is installed as the package `sandbox.scene_scripts` (see pyproject.toml),
so a wheel or a non-editable install lists and renders the same scenes as a source checkout.
"""
from __future__ import annotations

import importlib.util
import traceback
from pathlib import Path
from types import ModuleType

from .errors import BadInput, SceneError

DEFAULT_SCENE = "wall_impact"
PACKAGE = "sandbox.scene_scripts"


def scenes_dir() -> Path:
    """The folder of the shipped scene scripts: the installed package, else scenes/ beside the package."""
    try:
        spec = importlib.util.find_spec(PACKAGE)
    except ImportError:
        spec = None
    if spec is not None and spec.submodule_search_locations:
        return Path(list(spec.submodule_search_locations)[0])
    return Path(__file__).resolve().parent.parent / "scenes"


def scene_names() -> list[str]:
    """Names of the shipped scene scripts, sorted."""
    folder = scenes_dir()
    return sorted(p.stem for p in folder.glob("*.py") if not p.stem.startswith("_")) if folder.is_dir() else []


def resolve_scene(path_or_name) -> Path:
    p = Path(path_or_name)
    if p.suffix == ".py" or p.exists():
        if not p.is_file():
            raise SceneError(f"scene file not found: {p}")
        if p.suffix != ".py":
            raise SceneError(f"scene {p}: not a Python file (a scene is a .py script defining build(params))")
        return p
    candidate = scenes_dir() / f"{path_or_name}.py"
    if not candidate.is_file():
        known = ", ".join(scene_names()) or "none"
        raise SceneError(f"unknown scene {str(path_or_name)!r} (known: {known})")
    return candidate


def load_scene(path_or_name) -> ModuleType:
    """Import a scene script; it must define `build(params) -> Scene` (and may define `check(result)`).

    A script that cannot be found or imported raises `SceneError` (the CLI's exit 2) naming the file."""
    path = resolve_scene(path_or_name)
    spec = importlib.util.spec_from_file_location(f"sandbox_scene_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        raise SceneError(f"scene {path}: failed to import: {type(exc).__name__}: {exc}") from exc
    if not callable(getattr(module, "build", None)):
        raise SceneError(f"scene {path}: defines no build(params) function")
    return module


def _raised_inside_sandbox(exc: BaseException) -> bool:
    """Was `exc` raised by sandbox's own code (not a scene script's)?"""
    tb = exc.__traceback__
    while tb.tb_next is not None:
        tb = tb.tb_next
    where = Path(tb.tb_frame.f_code.co_filename).resolve()
    package = Path(__file__).resolve().parent
    return where.is_relative_to(package) and not where.is_relative_to(scenes_dir().resolve())


def build_scene(module: ModuleType, params):
    """Call the scene's build(params). Invalid input it passes to sandbox (a `BadInput`) and an error of
    the script's own (raised in the script, or in a library it calls) become a `SceneError` naming the
    file and line; an exception raised inside sandbox is a bug and propagates with its traceback."""
    from .scene import Scene

    path = getattr(module, "__file__", module.__name__)
    try:
        scene = module.build(params)
    except BadInput as exc:
        raise SceneError(f"scene {path}: {exc}") from exc
    except Exception as exc:
        if _raised_inside_sandbox(exc):
            raise
        line = next((f.lineno for f in reversed(traceback.extract_tb(exc.__traceback__))
                     if Path(f.filename).resolve() == Path(path).resolve()), None)
        at = f" (line {line})" if line is not None else ""
        raise SceneError(f"scene {path}: build failed: {type(exc).__name__}: {exc}{at}") from exc
    if not isinstance(scene, Scene):
        raise SceneError(f"scene {path}: build returned {type(scene).__name__}, not a Scene")
    unused = params.unused() if hasattr(params, "unused") else []
    if unused:
        known = ", ".join(sorted(params.used)) or "none"
        raise SceneError(f"scene {path}: no parameter {unused[0]!r} (its parameters: {known})")
    scene.params = dict(getattr(params, "used", {}))
    scene.source = str(Path(path).resolve()) if getattr(module, "__file__", None) else ""
    return scene


def scene_parameters(module: ModuleType) -> list[dict]:
    """The free parameters of a scene: name, default and its description (the module's PARAMS dict),
    found by building the scene once at a coarse size and recording what it reads."""
    from .scene import SceneParams, _shown

    params = SceneParams(elements=64)
    build_scene(module, params)
    docs = getattr(module, "PARAMS", {})
    return [{"name": k, "default": _shown(v), "description": docs.get(k, "")} for k, v in params.used.items()]


def check_broken(result, message: str) -> dict:
    """What every scene's check asserts first: the run finished ("ok"), the mass is conserved (to
    1e-9, rounding), and something broke (`message` if nothing did). Returns the metrics."""
    m = result.metrics
    assert m["status"] == "ok", f"the run ended {m['status']}"
    assert m["mass_error"] < 1e-9, f"mass error {m['mass_error']:.3g}"
    assert m["broken_faces"] > 0, message
    return m


def describe(module: ModuleType) -> str:
    """The scene's one-line description: the first line of its docstring."""
    doc = (module.__doc__ or "").strip()
    return doc.splitlines()[0] if doc else ""
