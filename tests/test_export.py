"""USD and ParaView exports: they open in their readers and hold what the run's snapshots held."""
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import sandbox as sb
from sandbox.scene import SceneParams, with_pieces
from sandbox.scenes import build_scene, load_scene


@pytest.fixture(scope="module")
def exported(tmp_path_factory, cpu):
    """wall_impact at 256 tets with 60 render pieces, 0.2 s at 10 fps (the ball breaks the wall in the
    second frame), exported to USD and PVD in one run."""
    out = tmp_path_factory.mktemp("export")
    scene = with_pieces(build_scene(load_scene("wall_impact"), SceneParams(elements=256)), 60)
    result = sb.run(scene, video=out / "w.mp4", metrics=out / "w.json", size=(96, 54), fps=10, seconds=0.2,
                    progress=False, hud=False, export=[out / "w.usdc", out / "w.pvd"])
    assert result.status == "ok" and result.frames == 3        # t = 0, 0.1, 0.2 s
    return out, result, result.simulation.snapshot()


def test_the_usd_stage_has_a_sample_per_frame_and_the_last_snapshot(exported):
    """Opened with pxr: metres, z up, fps time codes; one time sample per video frame; the wall's points
    at the last sample are the snapshot's positions of the vertices it names (float32: 1e-6 m); the
    debris count per sample is the timeline's; the split shows as more faces; the pieces sit at the
    snapshot's poses."""
    from pxr import Usd, UsdGeom

    out, result, snap = exported
    stage = Usd.Stage.Open(str(out / "w.usdc"))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0 and UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert stage.GetTimeCodesPerSecond() == 10 and stage.GetEndTimeCode() == result.frames - 1
    wall = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Bodies/wall"))
    assert wall.GetPointsAttr().GetTimeSamples() == [0.0, 1.0, 2.0]
    last = result.frames - 1
    points = np.array(wall.GetPointsAttr().Get(last))
    ids = np.array(UsdGeom.PrimvarsAPI(wall).GetPrimvar("vertex_id").Get(last))
    assert len(points) == len(ids) > 0
    assert np.abs(points - snap["vertex_pos"][ids]).max() < 1e-6
    counts = [len(wall.GetFaceVertexCountsAttr().Get(t)) for t in (0, last)]
    assert counts[1] > counts[0], "the split adds crack faces"
    crack = np.array(UsdGeom.PrimvarsAPI(wall).GetPrimvar("crack").Get(last))
    assert len(crack) == counts[1] and crack.any() and not np.array(UsdGeom.PrimvarsAPI(wall).GetPrimvar("crack").Get(0)).any()
    debris = UsdGeom.Points(stage.GetPrimAtPath("/World/Debris"))
    per_sample = [len(debris.GetPointsAttr().Get(t)) for t in range(result.frames)]
    assert per_sample == [p["debris_particles"] for p in result.metrics["timeline"]] and per_sample[-1] > 0
    assert len(debris.GetWidthsAttr().Get(last)) == per_sample[-1]
    assert np.allclose(np.array(debris.GetWidthsAttr().Get(last)), 2 * snap["particle_radius"], rtol=1e-6)
    ball = UsdGeom.Xformable(stage.GetPrimAtPath("/World/Impactors/ball"))
    moved = np.array(ball.ComputeLocalToWorldTransform(last).ExtractTranslation())
    assert np.abs(moved - snap["impactor_pos"][0]).max() < 1e-9
    piece = UsdGeom.Xformable(stage.GetPrimAtPath("/World/Pieces/wall/piece_00007"))
    assert np.abs(np.array(piece.ComputeLocalToWorldTransform(last).ExtractTranslation()) - snap["piece_pos"][7]).max() < 1e-9
    assert stage.GetPrimAtPath("/World/Camera").IsValid() and stage.GetPrimAtPath("/World/Ground").IsValid()


def test_the_pvd_frames_read_back_equal_the_snapshots(exported):
    """The PVD indexes a body and a debris VTU per frame at t = k / fps; meshio reads the last body
    frame with the snapshot's tets, stress (exact: binary float64) and velocities."""
    import meshio

    out, result, snap = exported
    sets = ET.parse(out / "w.pvd").getroot().find("Collection").findall("DataSet")
    assert [(float(d.get("timestep")), d.get("part")) for d in sets] == [
        (0.0, "0"), (0.0, "1"), (0.1, "0"), (0.1, "1"), (0.2, "0"), (0.2, "1")]
    body = meshio.read(out / sets[4].get("file"))
    assert np.array_equal(body.cells_dict["tetra"], snap["tets"])
    assert np.array_equal(body.cell_data["stress"][0].reshape(-1, 3, 3), snap["tet_stress"])
    assert np.array_equal(body.cell_data["fragment"][0], snap["fragment_id"])
    assert np.array_equal(body.point_data["velocity"], snap["vertex_vel"])
    debris = meshio.read(out / sets[5].get("file"))
    assert len(debris.points) == len(snap["particle_pos"]) and np.array_equal(debris.point_data["mass"], snap["particle_mass"])


def test_a_bad_export_path_is_refused_before_any_work(tmp_path, capsys):
    from sandbox.cli import main

    assert main(["render", "--export", str(tmp_path / "x.obj"), "--out", str(tmp_path / "x.mp4")]) == 2
    assert "export must end in .usd, .usda, .usdc, .pvd" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_the_usd_read_back_looks_like_the_video(exported):
    """The exported geometry read back from the stage (usd_frame: meshes, points, impactors and the
    stage's camera) and rendered matches the video's last frame where the video shows something (the
    pixels where it differs from sky and ground by more than 40 levels): there, the mean difference is
    under 15 levels (flat against smooth shading, H.264's loss at 96x54), against over 40 for nothing."""
    import cv2

    from sandbox.export import usd_frame
    from sandbox.render.renderer import Renderer

    out, result, snap = exported
    frame, view = usd_frame(out / "w.usdc", result.frames - 1, aspect=96 / 54)
    image = Renderer(96, 54).render(frame, view).astype(float)
    cap = cv2.VideoCapture(str(out / "w.mp4"))
    cap.set(cv2.CAP_PROP_POS_FRAMES, result.frames - 1)
    ok, video = cap.read()
    assert ok
    video = cv2.cvtColor(video, cv2.COLOR_BGR2RGB).astype(float)
    frame.corners, frame.corner_normals, frame.face_color = (np.zeros((0, 3, 3)),) * 2 + (np.zeros((0, 3)),)
    frame.sphere_center, frame.sphere_radius, frame.sphere_color = np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3))
    empty = Renderer(96, 54).render(frame, view).astype(float)
    shown = np.abs(empty - video).max(axis=2) > 40
    assert shown.sum() > 100
    assert np.abs(image - video)[shown].mean() < 15.0


def test_a_camera_path_moves_the_view_and_is_exported_per_frame(tmp_path, cpu):
    """Camera(path=lambda t: (eye, target)) orbits: a body at rest (no gravity) looks different in each
    frame, and the USD camera's eye at time code k is the path's eye at t = k / fps (1e-9 m)."""
    import math

    import cv2
    from pxr import Usd, UsdGeom

    def orbit(t):
        a = 2.0 * math.pi * t
        return (3.0 * math.cos(a), 3.0 * math.sin(a), 1.5), (0.0, 0.0, 0.5)

    scene = sb.Scene(name="orbit", duration=0.3, gravity=(0, 0, 0))
    scene.add_ground()
    scene.add_body(sb.shapes.Box(size=(1.0, 0.4, 0.6), center=(0, 0, 0.5)), material=sb.materials.CONCRETE,
                   elements=64, fracture=None)
    scene.add_camera(path=orbit, fov=40)
    assert scene.camera.eye == orbit(0.0)[0]
    result = sb.run(scene, video=tmp_path / "o.mp4", metrics=None, size=(96, 54), fps=10, progress=False, hud=False,
                    export=tmp_path / "o.usda")
    cap = cv2.VideoCapture(str(tmp_path / "o.mp4"))
    frames = [cap.read()[1].astype(float) for _ in range(result.frames)]
    assert np.abs(frames[0] - frames[2]).mean() > 5.0
    stage = Usd.Stage.Open(str(tmp_path / "o.usda"))
    cam = UsdGeom.Xformable(stage.GetPrimAtPath("/World/Camera"))
    for k in range(result.frames):
        eye = np.array(cam.ComputeLocalToWorldTransform(k).ExtractTranslation())
        assert np.abs(eye - orbit(k / 10)[0]).max() < 1e-9
    with pytest.raises(sb.BadInput, match="camera path"):
        sb.Camera(path=lambda t: (0, 0))
    with pytest.raises(sb.BadInput, match="needs eye and target"):
        sb.Camera(eye=(1, 1, 1))
