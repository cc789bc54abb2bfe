"""Scene parameters from outside (`--param`), their documentation, sweeps, and provenance in the JSON."""
import json
import re

import pytest

import sandbox as sb
from sandbox.scene import SceneParams, convert_param
from sandbox.scenes import build_scene, load_scene, scene_names, scene_parameters


@pytest.mark.parametrize("text, default, expected", [
    ("40", 25.0, 40.0), ("3", 2, 3), ("yes", False, True), ("off", True, False), ("GRANITE", sb.materials.CONCRETE,
    sb.materials.GRANITE), ("soil", sb.materials.CONCRETE, sb.materials.SOIL), ("1,2.5,-3", (0.0, 0.0, 0.0),
    (1.0, 2.5, -3.0)), ("left", "right", "left"),
])
def test_text_values_take_the_type_of_the_default(text, default, expected):
    assert convert_param("p", text, default) == expected
    assert type(convert_param("p", text, default)) is type(expected)


@pytest.mark.parametrize("text, default, match", [
    ("fast", 25.0, "parameter p: expected a finite number .the default is 25.0., got 'fast'"),
    ("inf", 25.0, "expected a finite number"), ("2.5", 3, "expected an integer"),
    ("maybe", True, "expected true or false"), ("1,2", (0.0, 0.0, 0.0), "expected 3 comma-separated numbers"),
    ("adamantium", sb.materials.CONCRETE, r"expected a material preset \(ceramic, concrete"),
])
def test_bad_text_values_name_the_parameter_and_what_it_takes(text, default, match):
    with pytest.raises(sb.BadInput, match=match):
        convert_param("p", text, default)


def test_a_parameter_changes_the_scene_and_is_recorded():
    scene = build_scene(load_scene("wall_impact"), SceneParams(elements=64, values={"speed": "40", "material": "ice"}))
    assert scene.impactors[0].velocity == (0.0, 40.0, 0.0)
    assert scene.bodies[0].material is sb.materials.ICE
    assert scene.params == {"speed": 40.0, "ball_radius": 0.2, "material": sb.materials.ICE}
    default = build_scene(load_scene("wall_impact"), SceneParams(elements=64))
    assert default.impactors[0].velocity == (0.0, 25.0, 0.0)


def test_an_unknown_parameter_is_exit_2_naming_it_and_the_known_ones(capsys):
    from sandbox.cli import main

    assert main(["render", "wall_impact", "--param", "sped=40", "--still", "0"]) == 2
    err = capsys.readouterr().err
    assert "no parameter 'sped'" in err and "ball_radius, material, speed" in err
    assert main(["render", "wall_impact", "--param", "speed", "--still", "0"]) == 2
    assert "--param must be NAME=VALUE" in capsys.readouterr().err
    assert main(["render", "wall_impact", "--param", "speed=1", "--param", "speed=2", "--still", "0"]) == 2
    assert "given twice" in capsys.readouterr().err


@pytest.mark.parametrize("name", scene_names())
def test_every_scene_documents_exactly_the_parameters_it_reads(name):
    """PARAMS (name -> description) lists what build reads, no more and no less, and every default can be
    given back as text (so `--param NAME=<default>` reproduces the default scene)."""
    module = load_scene(name)
    rows = scene_parameters(module)
    assert rows, f"{name} declares no parameter"
    assert {r["name"] for r in rows} == set(module.PARAMS)
    assert all(r["description"] for r in rows)
    again = SceneParams(elements=64, values={r["name"]: r["default"] for r in rows})
    build_scene(module, again)
    plain = SceneParams(elements=64)
    build_scene(module, plain)
    assert again.used == plain.used


def test_scenes_params_lists_them(capsys):
    from sandbox.cli import main

    assert main(["scenes", "--params"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"--param speed=25.0 +the ball's speed \[m/s\]", out)
    assert out.count("--param") >= len(scene_names())


def test_the_metrics_json_says_where_the_result_came_from(tmp_path, cpu):
    """params in effect, and provenance: versions, the commit of this checkout, arch and precision, the
    command line and the scene file with its SHA-256."""
    import hashlib

    from sandbox.cli import main

    out = tmp_path / "w.png"
    assert main(["render", "wall_impact", "--elements", "64", "--param", "speed=30", "--still", "0", "--size",
                 "64x48", "--out", str(out)]) == 0
    m = json.loads(out.with_suffix(".json").read_text())
    assert m["params"] == {"speed": 30.0, "ball_radius": 0.2, "material": "concrete"}
    p = m["provenance"]
    assert p["sandbox"] == sb.__version__ and re.fullmatch(r"\d+\.\d+\.\d+", p["taichi"])
    assert p["arch"] == "x64" and p["precision"] in ("f32", "f64")
    scene_file = load_scene("wall_impact").__file__
    assert p["scene_file"].endswith("wall_impact.py")
    assert p["scene_sha256"] == hashlib.sha256(open(scene_file, "rb").read()).hexdigest()
    from pathlib import Path

    if (Path(sb.__file__).resolve().parents[1] / ".git").exists():
        assert re.fullmatch(r"[0-9a-f]{40}", p["git_commit"]) and isinstance(p["git_dirty"], bool)
