"""`sandbox play`: the input handling as a unit (synthetic events), the player loop offscreen, the
no-display refusal, and a smoke test in a real window under Xvfb when it is installed."""
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

import sandbox as sb
from sandbox.cli import main
from sandbox.controls import BALL_SPEEDS, ZOOM, Controls, Event, OrbitCamera, launch_velocity, ray_hit
from sandbox.interactive import SHOTS, Player
from sandbox.windows import NO_DISPLAY, OffscreenWindow, pack_rgb

SIZE = (160, 90)


def press(key, pos=(0.5, 0.5)):
    return Event("press", key, pos)


def controls(elements=1024):
    camera = OrbitCamera.looking((3.0, -4.0, 2.0), (0.0, 0.0, 0.5), fov=40.0)
    return Controls(camera, 16 / 9, elements)


# ------------------------------------------------------------------------------------------ unit
@pytest.mark.parametrize("pos", [(0.5, 0.5), (0.0, 0.0), (1.0, 1.0), (0.1, 0.8), (0.93, 0.27)])
def test_the_ray_through_a_window_point_projects_back_onto_it(pos):
    cam = controls().camera
    origin, d = cam.ray(pos, 16 / 9)
    assert np.allclose(origin, cam.eye) and abs(np.linalg.norm(d) - 1) < 1e-12
    # Any point on the ray lands on the clicked pixel: exact up to rounding (1e-9 of the window).
    px = cam.view(16 / 9).project((origin + 3.7 * d)[None])[0]
    assert abs(px[0] - pos[0]) < 1e-9 and abs(px[1] - pos[1]) < 1e-9


def test_the_centre_ray_looks_at_the_target():
    cam = controls().camera
    _, d = cam.ray((0.5, 0.5), 16 / 9)
    to_target = cam.target - cam.eye
    assert np.allclose(d, to_target / np.linalg.norm(to_target), atol=1e-12)


def test_ray_hit_finds_the_nearest_triangle_or_the_ground():
    tri = np.array([[[-1.0, 2.0, -1.0], [1.0, 2.0, -1.0], [0.0, 2.0, 1.0]],
                    [[-1.0, 5.0, -1.0], [1.0, 5.0, -1.0], [0.0, 5.0, 1.0]]])
    origin, d = np.zeros(3) + [0, 0, 0.5], np.array([0.0, 1.0, 0.0])
    assert ray_hit(origin, d, tri, ground_height=None) == pytest.approx(2.0, abs=1e-12)
    # Missing the triangles: the ground, 0.5 m below, along a ray 45 degrees down.
    down = np.array([0.0, -1.0, -1.0]) / math.sqrt(2)
    assert ray_hit(origin, down, tri, ground_height=0.0) == pytest.approx(0.5 * math.sqrt(2), abs=1e-12)
    assert ray_hit(origin, np.array([0.0, 0.0, 1.0]), tri, ground_height=0.0) is None


def test_launch_velocity_carries_the_ball_through_the_target_under_gravity():
    g = np.array([0.0, 0.0, -9.81])
    o, p = np.array([3.0, -4.0, 2.0]), np.array([0.2, 0.0, 0.7])
    v = launch_velocity(o, p, 20.0, g)
    T = np.linalg.norm(p - o) / 20.0
    assert np.allclose(o + v * T + 0.5 * g * T * T, p, atol=1e-12)
    assert np.linalg.norm(v) == pytest.approx(20.0, rel=0.05)      # a small lift over the straight speed


def test_keys_change_the_state():
    c = controls()
    assert c.handle(press(" ")) == [] and c.paused
    c.handle(press(" "))
    assert not c.paused
    colors = [c.color]
    for _ in range(3):
        c.handle(press("c"))
        colors.append(c.color)
    assert colors == ["material", "stress", "fragments", "material"]
    c.handle(press("h"))
    assert c.show_help
    for key, action in (("r", ("reset",)), ("s", ("screenshot",)), ("v", ("record",)), ("Escape", ("quit",))):
        assert c.handle(press(key)) == [action]
    speed = c.ball_speed
    c.handle(press("Up"))
    assert c.ball_speed == pytest.approx(1.25 * speed)
    for _ in range(100):
        c.handle(press("Up"))
    assert c.ball_speed == BALL_SPEEDS[1]
    radius = c.ball_radius
    c.handle(press("Left"))
    assert c.ball_radius == pytest.approx(radius / 1.25)


def test_brackets_walk_the_resolution_ladder():
    c = controls(1024)
    assert c.handle(press("]")) == [("elements", 4096)]
    assert c.handle(press("]")) == [("elements", 16384)]
    assert c.handle(press("]")) == [] and "finest" in c.message
    c = controls(1000)             # off the ladder: to the neighbouring rungs
    assert c.handle(press("[")) == [("elements", 256)]
    assert c.handle(press("[")) == [("elements", 64)]
    assert c.handle(press("[")) == [] and "coarsest" in c.message


def test_mouse_orbits_zooms_and_shoots():
    c = controls()
    yaw, pitch, distance = c.camera.yaw, c.camera.pitch, c.camera.distance
    c.handle(Event("press", "RMB", (0.5, 0.5)))
    c.handle(Event("motion", "Motion", (0.6, 0.4)))
    c.handle(Event("release", "RMB", (0.6, 0.4)))
    assert c.camera.yaw == pytest.approx(yaw - 0.1 * math.pi)
    assert c.camera.pitch == pytest.approx(pitch - 0.05 * math.pi)
    c.handle(Event("motion", "Motion", (0.9, 0.9)))          # no button held: no orbit
    assert c.camera.yaw == pytest.approx(yaw - 0.1 * math.pi)
    c.handle(Event("wheel", pos=(0.5, 0.5), delta=120))
    assert c.camera.distance == pytest.approx(ZOOM * distance)
    c.handle(press("-"))
    assert c.camera.distance == pytest.approx(distance)
    c.handle(press("0"))
    assert (c.camera.yaw, c.camera.pitch) == (yaw, pitch)
    assert c.handle(Event("press", "LMB", (0.25, 0.75))) == [("shoot", (0.25, 0.75))]


def test_pack_rgb_is_the_fast_gui_layout():
    image = np.zeros((2, 3, 3), dtype=np.uint8)
    image[0, 2] = (0x12, 0x34, 0x56)
    packed = pack_rgb(image)
    assert packed.shape == (6,) and packed[2] == 0x123456 and packed.sum() == 0x123456


# ------------------------------------------------------------------------------------------ simulation
def test_an_added_ball_falls_freely_and_the_oldest_is_reused(cpu):
    scene = sb.Scene(name="shots", duration=1.0)
    scene.add_body(sb.shapes.Box(size=(0.2, 0.2, 0.2), center=(5, 0, 0)), material=sb.materials.RUBBER,
                   elements=64, pinned=lambda p: np.ones(len(p), bool))
    sim = sb.Simulation(scene, spare_impactors=2)
    ball = sb.Impactor(shape=sb.shapes.Sphere(radius=0.05), material=sb.materials.STEEL,
                       position=(0.0, 0.0, 1.0), velocity=(1.0, 0.0, 2.0))
    assert sim.add_impactor(ball) == 0
    sim.advance(0.2)
    t, g = 0.2, 9.81
    pos = sim.impactors.state()["pos"][0]
    # Symplectic Euler: z error g t dt, far under 1e-3 m at dt ~ 1e-5 s.
    assert np.allclose(pos, [t, 0.0, 1.0 + 2.0 * t - 0.5 * g * t * t], atol=1e-3)
    assert sim.metrics()["impactor_momentum"][0] == pytest.approx(ball_mass(0.05) * 1.0, rel=1e-9)
    assert [sim.add_impactor(ball) for _ in range(3)] == [1, 0, 1]
    assert sim.impactors.count == 2


def ball_mass(r):
    return sb.materials.STEEL.density * 4 / 3 * math.pi * r**3


def test_adding_an_impactor_needs_spare_rows(cpu):
    sim = sb.Simulation(sb.load_scene("wall_impact").build(sb.SceneParams(elements=64)))
    ball = sb.Impactor(shape=sb.shapes.Sphere(radius=0.05), material=sb.materials.STEEL, position=(0, -3, 1))
    with pytest.raises(ValueError, match="spare_impactors"):
        sim.add_impactor(ball)


# ------------------------------------------------------------------------------------------ player
def player(tmp_path, script, frames, elements=64):
    window = OffscreenWindow(SIZE, script)
    p = Player("wall_impact", elements=elements, size=SIZE, window=window, frames=frames, out_dir=tmp_path,
               echo=lambda s: None, pace=False)
    return p, window


def test_a_click_shoots_a_ball_along_the_clicked_ray_through_the_surface(tmp_path, cpu):
    p, window = player(tmp_path, {}, frames=2)
    p.run()
    before = p.sim.impactors.count
    for pos in [(0.5, 0.6), (0.3, 0.1)]:           # the wall, then the sky above it
        k = p.shoot(pos)
        assert p.sim.impactors.count == before + 1 and k == before
        before += 1
        origin, d = p.controls.camera.ray(pos, SIZE[0] / SIZE[1])
        s = p.sim.impactors.state()
        x0, v0 = s["pos"][k], s["vel"][k]
        off = (x0 - origin) - ((x0 - origin) @ d) * d
        assert np.linalg.norm(off) < 1e-9           # it starts on the ray, in front of the camera
        assert (x0 - origin) @ d > 0
        hit = ray_hit(origin, d, p._frame.corners, 0.0)
        if pos[1] > 0.5:
            # Its ballistic path passes through the first surface point on the ray.
            target = origin + hit * d
            T = np.linalg.norm(target - x0) / p.controls.ball_speed
            assert np.allclose(x0 + v0 * T + 0.5 * np.array(p.scene.gravity) * T * T, target, atol=1e-9)
        else:
            assert hit is None
            assert np.allclose(v0, p.controls.ball_speed * d, atol=1e-9)
    # Past SHOTS live balls, the oldest shot's row is reused: the scene's own ball is never replaced.
    rows = [p.shoot((0.5, 0.6)) for _ in range(SHOTS)]
    assert p.sim.impactors.count == 1 + SHOTS and rows[-2:] == [1, 2]
    assert p.sim.impactors.specs[0].name == "ball"


def test_a_click_event_reaches_the_simulation(tmp_path, cpu):
    p, window = player(tmp_path, {2: [Event("press", "LMB", (0.5, 0.6))]}, frames=4)
    p.run()
    assert p.stats["shots"] == 1 and p.sim.impactors.count == 2     # the scene's ball and the shot
    assert window.frames == 4 + 1                                    # the splash, then 4 frames


def test_space_pauses_and_r_resets(tmp_path, cpu):
    p, _ = player(tmp_path, {3: [press(" ")], 6: [press(" ")], 8: [press("LMB"), press("r")]}, frames=9)
    times = []
    orig = p._show

    def show():
        orig()
        times.append(p.sim.time)

    p._show = show
    p.run()
    assert times[0] < times[1] < times[2]
    assert times[2] == times[3] == times[4] == times[5]       # paused for frames 3 to 5
    assert times[6] > times[5]
    assert times[8] < times[7] and p.sim.impactors.count == 1  # a fresh scene: no shots left


def test_brackets_rebuild_at_the_next_resolution(tmp_path, cpu):
    p, _ = player(tmp_path, {2: [press("]")], 4: [press("[")]}, frames=6)
    counts = []
    orig = p._show

    def show():
        orig()
        counts.append(p.sim.model.tet_count)

    p._show = show
    p.run()
    assert counts[0] < 100 and 200 < counts[2] < 300 and counts[4] == counts[0]


def test_screenshot_and_recording_write_files(tmp_path, cpu):
    p, window = player(tmp_path, {1: [press("s")], 2: [press("v")], 7: [press("v")], 8: [press("h")]}, frames=10)
    p.run()
    pngs, mp4s = sorted(tmp_path.glob("play_wall_impact_*.png")), sorted(tmp_path.glob("play_wall_impact_*.mp4"))
    assert len(pngs) == 1 and len(mp4s) == 1 and p.saved == [pngs[0], mp4s[0]]
    assert cv2.imread(str(pngs[0])).shape == (SIZE[1], SIZE[0], 3)
    video = cv2.VideoCapture(str(mp4s[0]))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == 5           # frames 2 to 6
    # The help overlay darkens the middle of the shown frame (frame 9), not of the recorded one.
    assert window.last[SIZE[1] // 2].mean() < p._last_image[SIZE[1] // 2].mean()


def test_a_recording_is_closed_when_the_player_stops(tmp_path, cpu):
    p, _ = player(tmp_path, {1: [press("v")]}, frames=4)
    p.run()
    video = cv2.VideoCapture(str(next(tmp_path.glob("*.mp4"))))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == 3


def test_escape_quits_before_the_frame_limit(tmp_path, cpu):
    p, _ = player(tmp_path, {3: [press("Escape")]}, frames=50)
    stats = p.run()
    assert stats["frames"] == 3


def test_bad_player_arguments_name_the_parameter(tmp_path):
    with pytest.raises(ValueError, match="frames"):
        Player("wall_impact", frames=0, window=OffscreenWindow(SIZE))
    with pytest.raises(ValueError, match="unknown scene"):
        Player("no_such_scene", window=OffscreenWindow(SIZE))


def test_bench_play_reports_frame_rate_and_slowdown(cpu):
    from sandbox.bench import bench_play

    rows = bench_play(elements=(64,), frames=6, size=SIZE)
    assert [r["integrator"] for r in rows] == ["explicit", "hybrid"]
    for r in rows:
        assert r["frames"] == 6 and 0 < r["fps"] <= r["target_fps"] + 1e-9
        assert r["sim_wall_ratio"] > 0 and r["frame_ms_median"] > 0
    assert 0.0 <= rows[1]["implicit_share"] <= 1.0


# ------------------------------------------------------------------------------------------ display
def test_play_without_a_display_exits_2_and_says_so(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    assert main(["play", "--frames", "1"]) == 2
    assert NO_DISPLAY in capsys.readouterr().err


def _stale(lock: Path) -> bool:
    """Is this X lock file's server process gone?"""
    try:
        os.kill(int(lock.read_text().strip()), 0)
    except ProcessLookupError:
        return True
    except (ValueError, PermissionError, OSError):
        return False
    return False


def _xvfb():
    """A private Xvfb server: (process, DISPLAY value)."""
    for n in range(91, 120):
        lock = Path(f"/tmp/.X{n}-lock")
        if lock.exists() and not _stale(lock):
            continue
        if lock.exists():       # left by a server that was killed: its process is gone
            lock.unlink(missing_ok=True)
            Path(f"/tmp/.X11-unix/X{n}").unlink(missing_ok=True)
        proc = subprocess.Popen(["Xvfb", f":{n}", "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for _ in range(50):
            if Path(f"/tmp/.X11-unix/X{n}").exists():
                return proc, f":{n}"
            if proc.poll() is not None:
                break
            time.sleep(0.1)
        proc.kill()
    pytest.fail("could not start Xvfb")


@pytest.mark.skipif(shutil.which("Xvfb") is None, reason="Xvfb is not installed (apt-get install xvfb); "
                    "the window smoke test needs an X server")
def test_play_opens_a_window_under_xvfb_and_takes_input(tmp_path):
    server, display = _xvfb()
    env = dict(os.environ, DISPLAY=display)
    try:
        cmd = [sys.executable, "-m", "sandbox", "play", "wall_impact", "--elements", "64", "--size", "320x180",
               "--frames", "120"]
        proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True)
        drove = False
        if shutil.which("xdotool"):
            # Wait for the window, then click it (a shot) and press s (a screenshot).
            found = subprocess.run(["xdotool", "search", "--sync", "--name", "sandbox play"], env=env,
                                   capture_output=True, text=True, timeout=120)
            window = found.stdout.split()[0] if found.stdout.split() else None
            assert window, f"the play window did not appear: {found.stderr}"
            if proc.poll() is None:
                time.sleep(1.0)
                subprocess.run(["xdotool", "mousemove", "--window", window, "160", "100", "click", "1"], env=env,
                               timeout=30)
                subprocess.run(["xdotool", "key", "--window", window, "s"], env=env, timeout=30)
                drove = True
        out, _ = proc.communicate(timeout=300)
    finally:
        server.terminate()          # SIGTERM: Xvfb removes its lock file (a killed one leaves it behind)
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
    assert proc.returncode == 0, out
    assert "played 120 frames" in out
    if drove:
        assert "1 shots" in out
        assert len(list((tmp_path / "recordings").glob("play_wall_impact_*.png"))) == 1


def test_the_simulation_share_falls_while_frames_run_late_and_recovers():
    p = Player("wall_impact", window=OffscreenWindow(SIZE), fps=24)
    p._share = 1.0
    for _ in range(5):
        p.frame_seconds.append(0.08)                # twice the 1/24 s period
        p._pace_share()
    assert p._share == pytest.approx(0.8 ** 5)
    for _ in range(30):
        p.frame_seconds.append(0.08)
        p._pace_share()
    assert p._share == 0.02                          # the floor: one substep a frame still runs
    for _ in range(200):
        p.frame_seconds.append(0.01)                 # on time (the player sleeps the rest)
        p._pace_share()
    assert p._share == 1.0
