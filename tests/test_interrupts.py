"""Ctrl-C (SIGINT) and SIGTERM at several moments of a render: while the bodies are being meshed, in the
first frames, and during fracture. Every time the process exits with status 1, a playable MP4 and a
JSON saying "interrupted": within 2 s of the signal, while meshing too."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SLOW_MESH = '''"""A sphere meshed finely from a surface file: its meshing takes seconds."""
import sandbox as sb
import trimesh

DEFAULT_ELEMENTS = 1000000


def build(params):
    path = "{path}"
    trimesh.creation.icosphere(subdivisions=5, radius=0.5).export(path)
    scene = sb.Scene(name="slow_mesh", duration=1.0)
    scene.add_ground()
    scene.add_body(sb.shapes.MeshFile(path, center=(0, 0, 1)), material=sb.materials.RUBBER, elements=params.elements)
    return scene
'''


def frame_count(path: Path) -> int:
    import cv2

    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    return n


def wait_for(condition, proc, timeout=120.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if condition():
            return
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        time.sleep(0.05)
    raise AssertionError("the moment to interrupt never came")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("moment", ["meshing", "first frames", "fracture"])
def test_an_interrupt_leaves_a_playable_video_and_an_interrupted_json(tmp_path, sig, moment):
    out, frames = tmp_path / "run.mp4", tmp_path / "frames"
    if moment == "meshing":
        scene = tmp_path / "slow_mesh.py"
        scene.write_text(SLOW_MESH.format(path=tmp_path / "ball.obj"))
        args = [str(scene), "--seconds", "1"]
    elif moment == "first frames":
        args = ["heavy_drop", "--elements", "64", "--seconds", "20"]
    else:
        args = ["wall_impact", "--elements", "512", "--seconds", "20"]
    proc = subprocess.Popen([sys.executable, "-m", "sandbox", "render", *args, "--size", "64x48", "--fps", "30",
                             "--out", str(out), "--frames", str(frames)], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    json_path = out.with_suffix(".json")
    if moment == "meshing":
        # run() writes "running" just before it starts Taichi (under a second) and builds the simulation:
        # 2.5 s later it is meshing a million tets, which takes about 9 s here.
        wait_for(lambda: json_path.is_file() and "running" in json_path.read_text(), proc)
        time.sleep(2.5)
    elif moment == "first frames":
        wait_for(lambda: len(list(frames.glob("*.png"))) >= 2, proc)
    else:
        # The ball meets the wall at about 0.07 s: from frame 3 on the wall is breaking.
        wait_for(lambda: len(list(frames.glob("*.png"))) >= 4, proc)
    sent = time.time()
    proc.send_signal(sig)
    proc.communicate(timeout=60)
    took = time.time() - sent
    assert proc.returncode == 1
    # Meshing checks between its chunks of inside tests, distances and projections (a fraction of a
    # second each since the inside test is grid-accelerated).
    assert took < 2.0, f"exited {took:.1f} s after the signal"
    data = json.loads(json_path.read_text())
    assert data["status"] == "interrupted"
    assert frame_count(out) == data["frames"] >= 1
    if moment == "meshing":
        assert data["stopped"] == "before the first frame" and data["signal"] == sig.name


def test_an_interrupted_still_and_compare_stop_promptly_and_say_so(tmp_path):
    """`render --still` stopped while meshing: exit 1 within 2 s, JSON "interrupted". `compare` stopped
    by SIGTERM while its runs go: exit 1 within 5 s (its workers are stopped), and compare.json lists
    every run, the unfinished ones as interrupted."""
    scene = tmp_path / "slow_mesh.py"
    scene.write_text(SLOW_MESH.format(path=tmp_path / "ball.obj"))
    png = tmp_path / "still.png"
    proc = subprocess.Popen([sys.executable, "-m", "sandbox", "render", str(scene), "--still", "0.5", "--out", str(png)],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    json_path = png.with_suffix(".json")
    wait_for(lambda: json_path.is_file() and "running" in json_path.read_text(), proc)
    time.sleep(0.3)
    sent = time.time()
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    assert proc.returncode == 1 and time.time() - sent < 2.0
    assert json.loads(json_path.read_text())["status"] == "interrupted"

    out = tmp_path / "cmp"
    proc = subprocess.Popen([sys.executable, "-m", "sandbox", "compare", "heavy_drop", "--elements", "64,96",
                             "--fracture", "cohesive", "--seconds", "30", "--size", "32x18", "--jobs", "2", "--out", str(out)],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    wait_for(lambda: len(list(out.glob("*.json"))) >= 2, proc)
    time.sleep(1.0)
    sent = time.time()
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    assert proc.returncode == 1 and time.time() - sent < 5.0
    report = json.loads((out / "compare.json").read_text())
    assert len(report["runs"]) == 2 and {r["status"] for r in report["runs"]} == {"interrupted"}


def test_the_handlers_are_given_back_and_the_flag_stops_the_step(cpu):
    """install() routes both signals to the flag and uninstall() restores the handlers found before; a
    raised flag stops advance() at its next chunk, leaving the time at a whole substep."""
    import sandbox as sb
    from sandbox import interrupt

    before = signal.getsignal(signal.SIGTERM)
    marker = lambda signum, frame: None
    signal.signal(signal.SIGTERM, marker)
    try:
        assert interrupt.install()
        assert signal.getsignal(signal.SIGTERM) is not marker
        sim = sb.Simulation(sb.load_scene("heavy_drop").build(sb.SceneParams(elements=64)))
        os.kill(os.getpid(), signal.SIGTERM)
        assert interrupt.requested() and interrupt.name() == "SIGTERM"
        with pytest.raises(KeyboardInterrupt):
            sim.advance(0.05)
        assert sim.time == sim.state.time_at(sim.state.step) and sim.time < 0.05
        interrupt.uninstall()
        assert not interrupt.requested() and signal.getsignal(signal.SIGTERM) is marker
    finally:
        interrupt.uninstall()
        signal.signal(signal.SIGTERM, before)
