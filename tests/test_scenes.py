"""The scene catalogue: every script under scenes/ builds, runs headless, and passes its check."""
import numpy as np
import pytest

import sandbox as sb
from sandbox.scenes import build_scene, describe, load_scene, scene_names

COARSE = 256          # elements of the coarse runs, unless a scene names its own CHECK_ELEMENTS


@pytest.mark.parametrize("name", scene_names())
def test_scene_runs_at_coarse_resolution_and_passes_its_check(cpu, name):
    """Every scene: a one-line description, a default resolution, its own camera; built coarse, it runs
    its whole duration headless and reaches the outcome its check() asserts."""
    module = load_scene(name)
    text = describe(module)
    assert text and "\n" not in text
    assert isinstance(getattr(module, "DEFAULT_ELEMENTS", None), int)
    assert callable(getattr(module, "check", None))
    elements = getattr(module, "CHECK_ELEMENTS", COARSE)
    scene = build_scene(module, sb.SceneParams(elements=elements))
    assert scene.camera is not None, "a scene frames its own action"
    result = sb.run(scene, video=None, metrics=None, size=(64, 36), fps=10, progress=False)
    assert np.isfinite(result.simulation.snapshot()["vertex_pos"]).all()
    module.check(result)


def test_a_scene_without_build_names_its_file(tmp_path):
    bad = tmp_path / "nobuild.py"
    bad.write_text('"""A scene that forgot build."""\n')
    with pytest.raises(ValueError, match=r"nobuild\.py: defines no build"):
        load_scene(bad)


def test_a_broken_build_names_its_file(tmp_path):
    bad = tmp_path / "broken.py"
    bad.write_text('"""Broken."""\ndef build(params):\n    return 1 / 0\n')
    with pytest.raises(ValueError, match=r"broken\.py: build failed: ZeroDivisionError"):
        build_scene(load_scene(bad), sb.SceneParams(elements=64))


def test_a_scene_that_does_not_import_names_its_file(tmp_path):
    bad = tmp_path / "syntax.py"
    bad.write_text("def build(params:\n")
    with pytest.raises(ValueError, match=r"syntax\.py: failed to import: SyntaxError"):
        load_scene(bad)
