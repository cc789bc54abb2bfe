"""The package as a user installs it: scenes ship inside it, layers import only downwards, and the
pure description modules import no Taichi."""
import ast
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "sandbox"
PHYSICS = ("sandbox.fem", "sandbox.fracture", "sandbox.debris", "sandbox.impactors")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_module(dotted: str) -> bool:
    path = ROOT / Path(*dotted.split("."))
    return path.with_suffix(".py").exists() or path.is_dir()


def imports(path: Path, top_level_only: bool) -> set[str]:
    """The sandbox modules `path` imports (relative imports resolved; `from pkg import module` counts
    as importing the module); function-level imports too unless `top_level_only`."""
    tree = ast.parse(path.read_text())
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    parents = {".".join(name.split(".")[:k]) for k in range(1, len(name.split(".")))}
    for node in tree.body if top_level_only else ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names if is_module(f"{base}.{a.name}"))
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
    # A parent package is always imported before its modules: no edge (and no cycle) through it.
    return {m for m in found if (m == "sandbox" or m.startswith("sandbox.")) and m not in parents}


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in PACKAGE.rglob("*.py")}


def test_the_package_list_names_every_subpackage():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {module_name(p.parent) for p in PACKAGE.rglob("__init__.py")}
    assert found | {"sandbox.scene_scripts"} == listed


def test_no_import_cycle_between_modules():
    graph = {name: imports(path, top_level_only=True) for name, path in modules().items()}
    state = {}

    def visit(node, trail):
        state[node] = "open"
        for dep in sorted(graph.get(node, ())):
            if dep == node or dep not in graph:
                continue
            if state.get(dep) == "open":
                pytest.fail("import cycle: " + " -> ".join(trail[trail.index(dep):] + [dep]))
            if dep not in state:
                visit(dep, trail + [dep])
        state[node] = "done"

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])


def test_physics_never_imports_the_renderer_or_the_cli():
    for name, path in modules().items():
        if name.startswith(PHYSICS):
            bad = {m for m in imports(path, top_level_only=False)
                   if m.split(".")[:2] in (["sandbox", "render"], ["sandbox", "cli"], ["sandbox", "interactive"],
                                           ["sandbox", "run"])}
            assert not bad, f"{name} imports {sorted(bad)}"


def test_the_description_modules_import_no_taichi():
    code = ("import sys; import sandbox.scene, sandbox.mesh, sandbox.materials, sandbox.shapes; "
            "print('taichi' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "False"


def test_a_non_editable_install_lists_and_renders_the_scenes(tmp_path):
    """Build the wheel, install it (no editable finder, no source tree on the path) and use it from an
    unrelated directory: nine scenes listed, one rendered."""
    wheels, site, work = tmp_path / "wheels", tmp_path / "site", tmp_path / "elsewhere"
    work.mkdir()
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(pip + ["wheel", "--no-deps", "-w", str(wheels), str(ROOT)], check=True, cwd=tmp_path)
    wheel = next(wheels.glob("sandbox-*.whl"))
    subprocess.run(pip + ["install", "--no-deps", "--target", str(site), str(wheel)], check=True, cwd=tmp_path)
    env = dict(os.environ, PYTHONPATH=str(site))
    where = subprocess.run([sys.executable, "-c", "import sandbox; print(sandbox.__file__)"], env=env, cwd=work,
                           capture_output=True, text=True, check=True).stdout.strip()
    assert Path(where).is_relative_to(site)
    listed = subprocess.run([sys.executable, "-m", "sandbox", "scenes"], env=env, cwd=work, capture_output=True,
                            text=True, check=True).stdout.splitlines()
    assert len(listed) == 9 and all("(broken" not in line for line in listed)
    out = work / "vase.png"
    subprocess.run([sys.executable, "-m", "sandbox", "render", "statue_shatter", "--elements", "64", "--still", "0",
                    "--size", "64x36", "--out", str(out)], env=env, cwd=work, check=True, capture_output=True)
    assert out.stat().st_size > 0
