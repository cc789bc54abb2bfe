"""The command line as a user runs it: bad input exits 2 with a named reason, Ctrl-C keeps the video."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from sandbox.cli import main


@pytest.mark.parametrize("argv, named", [
    (["render", "--size", "12x"], "--size"),
    (["render", "--seconds", "-1"], "--seconds"),
    (["render", "no_such_scene"], "no_such_scene"),
    (["render", "--fps", "0"], "--fps"),
    (["render", "--color", "pink"], "--color"),
    (["render", "--out", "recordings/x.avi"], "--out"),
    (["bench", "--elements", "10,abc"], "--elements"),
    (["frobnicate"], "frobnicate"),
])
def test_bad_input_exits_2_naming_it(argv, named, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert named in err and len(err.splitlines()) == 1


def test_scenes_lists_names_with_descriptions(capsys):
    assert main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    wall = [line for line in lines if line.startswith("wall_impact")]
    assert wall and "concrete wall" in wall[0]


def test_bench_writes_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--elements", "64", "--seconds", "0.05", "--json", str(out), "--no-render",
                 "--no-fracture", "--no-play"]) == 0
    data = json.loads(out.read_text())
    policies = {r["policy"]: r for r in data["results"] if r["motion"] == "ringing"}
    assert set(policies) == {"serial", "threads", "parallel"} and data["threads"] >= 1
    # The same wall free and turning (bench.TURNING), on the serial policy.
    (turning,) = [r for r in data["results"] if r["motion"] == "turning"]
    assert turning["policy"] == "serial" and turning["elements"] == policies["serial"]["elements"]
    assert policies["serial"]["workers"] == 1 and policies["threads"]["workers"] == min(2, data["threads"])
    assert all(r["million_element_steps_per_s"] > 0 and r["dt"] > 0 for r in data["results"])
    # The wall is cohesive: 0.67 of its element bound, the step before within 10% (README, Time step).
    assert all(0.9 * r["dt_before"] < r["dt"] < 1.1 * r["dt_before"] for r in data["results"])
    # The same step in NumPy, timed beside it on the same mesh.
    (ref,) = data["numpy_reference"]
    assert ref["elements"] == data["results"][0]["elements"] and ref["sandbox_speedup"] > 0
    assert data["particles"]["particles"] == 100_000 and data["particles"]["ms_per_step"] > 0
    # The machine's floor: one row per size and CPU policy; each ratio is the step's time over the larger of
    # its bytes at the triad's bandwidth and its flops at the multiply-add rate, scalar or 4 lanes wide.
    assert [(f["elements"], f["policy"]) for f in data["floor"]] == [(ref["elements"], "serial"),
                                                                    (ref["elements"], "threads")]
    for f in data["floor"]:
        assert f["bandwidth_gb_s"] > 0 and 0 < f["scalar_gflop_s"] < f["vector_gflop_s"]
        assert f["times_scalar_floor"] == pytest.approx(f["step_ns"] / max(f["memory_floor_ns"], f["scalar_floor_ns"]))
        assert f["times_machine_floor"] == pytest.approx(f["step_ns"] / max(f["memory_floor_ns"], f["vector_floor_ns"]))
        # No step beats the machine: a ratio below 1 would mean the flops or bytes are overcounted.
        assert f["times_machine_floor"] > 1.0
    (implicit,) = data["implicit"]
    assert implicit["elements"] == ref["elements"] and implicit["cg_iterations_per_step"] > 0
    assert "M el-steps/s" in capsys.readouterr().out


def test_render_still_writes_png_and_json(tmp_path, capsys):
    out = tmp_path / "wall.mp4"
    code = main(["render", "--elements", "64", "--still", "0.05", "--size", "64x48", "--out", str(out)])
    assert code == 0
    assert (tmp_path / "wall.png").stat().st_size > 0
    assert json.loads((tmp_path / "wall.json").read_text())["status"] == "ok"
    assert not out.exists()


def test_render_check_runs_the_scene_check(tmp_path, capsys):
    out = tmp_path / "wall.mp4"
    args = ["render", "--elements", "64", "--seconds", "0.25", "--fps", "10", "--size", "64x48", "--out", str(out)]
    assert main(args + ["--check"]) == 0
    assert "check:   passed" in capsys.readouterr().out
    # Before the ball arrives nothing is broken: the scene's check fails and says why.
    short = ["render", "--elements", "64", "--seconds", "0.05", "--fps", "10", "--size", "64x48", "--out", str(out)]
    assert main(short + ["--check"]) == 1
    assert "check failed" in capsys.readouterr().err


def test_sigint_leaves_a_playable_video_and_interrupted_json(tmp_path):
    import cv2

    out = tmp_path / "long.mp4"
    frames = tmp_path / "frames"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sandbox", "render", "wall_impact", "--elements", "64", "--seconds", "30",
         "--size", "64x48", "--fps", "30", "--out", str(out), "--frames", str(frames)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    deadline = time.time() + 120
    while time.time() < deadline and len(list(frames.glob("*.png"))) < 4:
        time.sleep(0.2)
        assert proc.poll() is None, proc.stderr.read().decode()
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    assert proc.returncode == 1
    data = json.loads(out.with_suffix(".json").read_text())
    assert data["status"] == "interrupted"
    assert 4 <= data["frames"] < 900
    cap = cv2.VideoCapture(str(out))
    count = 0
    while cap.read()[0]:
        count += 1
    assert count == data["frames"]


def test_a_scene_script_error_exits_2_naming_the_file_and_line(tmp_path, capsys):
    bad = tmp_path / "typo.py"
    bad.write_text('"""A scene with a bug of its own."""\nimport sandbox as sb\n\n\ndef build(params):\n'
                   '    return sb.Scene(name="x", duration=1.0, gravity=(0, 0, undefined))\n')
    assert main(["render", str(bad), "--still", "0", "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "typo.py" in err and "NameError" in err and "line 6" in err
    bad.write_text('"""Bad input to sandbox."""\nimport sandbox as sb\n\n\ndef build(params):\n'
                   '    return sb.Scene(name="x", duration=-1.0)\n')
    assert main(["render", str(bad), "--still", "0", "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "typo.py" in err and "duration" in err


def test_a_failure_inside_sandbox_exits_1_with_its_traceback(tmp_path):
    """A bug is never reported as bad input: it keeps its traceback and exits 1."""
    code = ("import sys, sandbox\n"
            "def broken(*args, **kwargs):\n    raise ValueError('an internal inconsistency')\n"
            "sys.modules['sandbox.run'].run = broken\n"
            "from sandbox.cli import main\nsys.exit(main(['render', '--elements', '64', '--still', '0']))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode == 1
    assert "Traceback" in done.stderr and "an internal inconsistency" in done.stderr and "broken" in done.stderr


def test_output_paths_are_checked_before_any_work(tmp_path, capsys, monkeypatch):
    """A path that cannot be written fails at once (exit 2, one line), before any simulation starts."""
    import sandbox.compare

    def no_work(*args, **kwargs):
        raise AssertionError("work started before the output path was checked")

    monkeypatch.setattr(sys.modules["sandbox.simulation"].Simulation, "__init__", no_work)
    monkeypatch.setattr(sys.modules["sandbox.runtime"], "ensure", no_work)
    monkeypatch.setattr(sandbox.compare, "ProcessPoolExecutor", no_work)
    (tmp_path / "taken.json").mkdir()
    (tmp_path / "afile").write_text("x")
    cases = [
        (["render", "--elements", "64", "--out", str(tmp_path / "taken.mp4")], "taken.json is a folder"),
        (["render", "--elements", "64", "--out", str(tmp_path / ("x" * 300 + ".mp4"))], "255"),
        (["render", "--elements", "64", "--out", str(tmp_path / "afile" / "x.mp4")], "cannot make"),
        (["render", "--elements", "64", "--frames", str(tmp_path / "afile"), "--out", str(tmp_path / "v.mp4")],
         "is a file"),
        (["bench", "--elements", "64", "--json", str(tmp_path / "taken.json")], "is a folder"),
        (["compare", "--elements", "64", "--out", str(tmp_path / "afile")], "is a file"),
    ]
    for argv, words in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err, err


def test_bench_meshing_writes_a_table_and_json(tmp_path, capsys, monkeypatch):
    """`bench --meshing` on two of its surfaces at 256 tets (the full run: 12 surfaces x 3 counts): the
    JSON carries count, quality, volume error, stable step and time per mesh; a closed sphere keeps its
    volume to rounding and the thin bracket gets more tets than asked."""
    import json

    from sandbox import bench

    every = bench.meshing_surfaces()
    assert len(every) == 12
    monkeypatch.setattr(bench, "meshing_surfaces", lambda: {k: every[k] for k in ("sphere", "thin bracket")})
    monkeypatch.setattr(bench, "MESHING_COUNTS", (256,))
    out = tmp_path / "meshing.json"
    assert main(["bench", "--meshing", "--no-ftetwild", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    rows = {r["surface"]: r for r in report["results"]}
    assert set(rows) == {"sphere", "thin bracket"} and report["counts"] == [256]
    assert abs(rows["sphere"]["volume_error"]) < 1e-9 and rows["sphere"]["min_quality"] > 0.2
    assert rows["thin bracket"]["tets"] > 1.15 * 256 and abs(rows["thin bracket"]["volume_error"]) < 0.03
    assert all(r["stable_dt"] > 0 and r["seconds"] > 0 for r in rows.values())
    assert "thin bracket" in capsys.readouterr().out


def test_bench_render_run_times_a_render_by_part(tmp_path, capsys):
    """`bench --render-run`: a short wall_impact render at 64 elements. The parts are timed exclusively
    (a part called inside another counts once), so they and `other` add up to the wall time with none
    negative; every frame is rendered and written once; the step ran every substep of the run."""
    from sandbox import bench

    r = bench.bench_render_run("wall_impact", 64, seconds=0.1, size=(160, 90))
    parts = r["parts_s"]
    assert set(parts) == {"step", "particles", "contact_lists", "fracture_passes", "frames", "kernel_compile"}
    assert all(t >= 0.0 for t in parts.values()) and r["other_s"] >= 0.0
    assert sum(parts.values()) + r["other_s"] == pytest.approx(r["wall_s"], rel=1e-9)
    assert r["frames"] == 4 and r["calls"]["frames"] == 2 * r["frames"]    # render + write, each frame
    assert r["seconds"] == pytest.approx(0.1) and r["substeps"] > 0 and parts["step"] > 0.0
    assert r["status"] == "ok"
    assert main(["bench", "--render-run", "nosuch", "--json", str(tmp_path / "r.json")]) != 0
    assert "unknown scene 'nosuch'" in capsys.readouterr().err


def test_bench_render_gives_each_stage_and_both_settings():
    """The renderer's benchmark at a small size: shadow, visibility and shade per frame, as recorded (2x2
    samples, with encoding) and as the play window draws (one sample); each total is its stages' sum
    (within 20%: each figure is a median over the frames)."""
    from sandbox import bench

    r = bench.bench_render(elements=64, particles=500, size=(160, 90), frames=2)
    for p in ("", "one_sample_"):
        stages = [r[p + k] for k in ("shadow_ms", "visibility_ms", "shade_ms")]
        assert all(t > 0.0 for t in stages)
        assert r[p + "rasterize_ms"] == pytest.approx(stages[0] + stages[1], rel=0.2)
    assert r["encode_ms"] > 0.0 and "one_sample_encode_ms" not in r
    assert r["total_ms"] == pytest.approx(r["shadow_ms"] + r["visibility_ms"] + r["shade_ms"] + r["encode_ms"],
                                          rel=0.2)
    assert r["one_sample_total_ms"] < r["total_ms"]
