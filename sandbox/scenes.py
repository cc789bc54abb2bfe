"""Finding and loading scene scripts: a path to a .py file, or a name under the scenes/ folder."""
from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

DEFAULT_SCENE = "wall_impact"


def scenes_dir() -> Path:
    """The scenes/ folder beside the package (a source checkout or an editable install)."""
    return Path(__file__).resolve().parent.parent / "scenes"


def scene_names() -> list[str]:
    """Names of the scene scripts in scenes/, sorted."""
    folder = scenes_dir()
    return sorted(p.stem for p in folder.glob("*.py") if not p.stem.startswith("_")) if folder.is_dir() else []


def resolve_scene(path_or_name) -> Path:
    p = Path(path_or_name)
    if p.suffix == ".py" or p.is_file():
        if not p.is_file():
            raise ValueError(f"scene file not found: {p}")
        return p
    candidate = scenes_dir() / f"{path_or_name}.py"
    if not candidate.is_file():
        known = ", ".join(scene_names()) or "none"
        raise ValueError(f"unknown scene {str(path_or_name)!r} (known: {known})")
    return candidate


def load_scene(path_or_name) -> ModuleType:
    """Import a scene script; it must define `build(params) -> Scene` (and may define `check(result)`)."""
    path = resolve_scene(path_or_name)
    spec = importlib.util.spec_from_file_location(f"sandbox_scene_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        raise ValueError(f"scene {path}: failed to import: {type(exc).__name__}: {exc}") from exc
    if not callable(getattr(module, "build", None)):
        raise ValueError(f"scene {path}: defines no build(params) function")
    return module


def build_scene(module: ModuleType, params):
    """Call the scene's build(params); any error it raises becomes a ValueError naming the file."""
    from .scene import Scene

    path = getattr(module, "__file__", module.__name__)
    try:
        scene = module.build(params)
    except Exception as exc:
        raise ValueError(f"scene {path}: build failed: {type(exc).__name__}: {exc}") from exc
    if not isinstance(scene, Scene):
        raise ValueError(f"scene {path}: build returned {type(scene).__name__}, not a Scene")
    return scene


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
