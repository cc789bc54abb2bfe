"""Renderer: occlusion, shadows, crack colours, a fuzzy golden image, and the video file."""
from pathlib import Path

import numpy as np
import pytest

import sandbox as sb
from sandbox.render.camera import View
from sandbox.render.renderer import Frame, Renderer
from sandbox.render.surface import Surface, srgb_to_linear

GOLDEN = Path(__file__).parent / "golden"
W, H = 160, 90


def box_triangles(center, size):
    mesh = sb.TetMesh(*_box(center, size))
    s = Surface(mesh.tets)
    corners = s.corners(mesh.vertices)
    return corners, s.corner_normals(corners)


def _box(center, size):
    from sandbox.mesh.generate import box_mesh

    m = box_mesh(sb.shapes.Box(size=size, center=center), 6)
    return m.vertices, m.tets


def frame(tris=None, spheres=(), ground=0.0, tri_color=(0.8, 0.1, 0.1), sphere_color=(0.1, 0.1, 0.8)):
    corners, normals = tris if tris is not None else (np.zeros((0, 3, 3)), np.zeros((0, 3, 3)))
    c = np.array([s[0] for s in spheres]).reshape(-1, 3)
    r = np.array([s[1] for s in spheres], dtype=float)
    return Frame(corners=corners, corner_normals=normals, face_color=np.tile(tri_color, (len(corners), 1)),
                 sphere_center=c, sphere_radius=r, sphere_color=np.tile(sphere_color, (len(c), 1)),
                 ground_height=ground)


VIEW = View.look_at(eye=(0, -5, 1.0), target=(0, 0, 1.0), fov=40, aspect=W / H)


def centre_pixel(image):
    return image[H // 2 - 2:H // 2 + 3, W // 2 - 2:W // 2 + 3].reshape(-1, 3).mean(axis=0)


def test_sphere_in_front_of_box_occludes_it(cpu):
    img = Renderer(W, H).render(frame(box_triangles((0, 1, 1), (1, 0.5, 1)), [((0, -0.5, 1.0), 0.3)]), VIEW)
    r, g, b = centre_pixel(img)
    assert b > 2 * r    # blue sphere seen, red box hidden behind it


def test_box_in_front_of_sphere_occludes_it(cpu):
    img = Renderer(W, H).render(frame(box_triangles((0, -0.5, 1), (1, 0.5, 1)), [((0, 1.0, 1.0), 0.3)]), VIEW)
    r, g, b = centre_pixel(img)
    assert r > 2 * b


def test_sphere_intersecting_a_box_is_clipped_per_pixel(cpu):
    """True spheres: a ball half sunk into the box front shows its cap only, per-pixel depth."""
    img = Renderer(W, H).render(frame(box_triangles((0, 0.5, 1), (2, 1, 1.6)), [((0, 0.0, 1.0), 0.3)]), VIEW)
    centre = centre_pixel(img)
    assert centre[2] > 2 * centre[0]                        # the cap pokes out in the middle
    edge = img[H // 2, W // 2 + 9]                          # near the silhouette the box wins
    assert edge[0] > edge[2]


def sample_ids(renderer):
    """The primitive id per sample of the last render (-1: nothing), read from the packed buffer."""
    return sample_ids_of(renderer.samples.to_numpy())


def sample_ids_of(words):
    return np.where(words >= 0, words & 0x7FFFFFFF, -1)


def brute_force_sphere_ids(spheres, view, width, height, latest_wins=False, depth=False):
    """Per sample, the nearest sphere hit by the sample's ray (t > near), tested against every sphere
    (`latest_wins`: at equal t the one given later, as the renderer's packed ids decide), and where
    rounding decides; with `depth`, the hit's t too."""
    py, px = np.mgrid[0:height, 0:width]
    sx = 2.0 * (px + 0.5) / width - 1.0
    sy = 1.0 - 2.0 * (py + 0.5) / height
    d = (np.asarray(view.forward) + (sx * view.tan_half_fov * view.aspect)[..., None] * view.right
         + (sy * view.tan_half_fov)[..., None] * view.up)
    best_t, best = np.full((height, width), np.inf), np.full((height, width), -1)
    grazing = np.zeros((height, width), dtype=bool)
    for i, (c, r) in enumerate(spheres):
        oc = np.asarray(view.eye) - c
        a, b, cc = (d * d).sum(-1), d @ oc, oc @ oc - r * r
        disc = b * b - a * cc
        grazing |= np.abs(disc) < 1e-9 * b * b
        t = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
        hit = (disc >= 0.0) & (t > view.near) & ((t <= best_t) if latest_wins else (t < best_t))
        best_t, best = np.where(hit, t, best_t), np.where(hit, i, best)
    return (best, grazing, best_t) if depth else (best, grazing)


def test_sphere_coverage_matches_a_per_pixel_ray_test(cpu):
    """Spheres are rasterized over each row's span of hits (the roots of the ray-sphere discriminant
    along the row): the covered samples must be exactly those a ray test against every sphere finds,
    for spheres centred, off axis, cut by the image's edge, close to the eye, tiny and overlapping.
    Only samples whose ray grazes a sphere (|disc| < 1e-9 b^2, where rounding decides) may differ."""
    spheres = [((0.0, 0.0, 1.0), 0.3), ((1.6, 0.5, 1.7), 0.25), ((-2.2, 0.0, 0.2), 0.4),
               ((0.3, -4.3, 1.05), 0.12), ((-0.8, 3.0, 1.4), 0.01), ((0.15, 0.2, 1.1), 0.3)]
    renderer = Renderer(W, H)
    renderer.render(frame(spheres=spheres, ground=None), VIEW)
    ids = sample_ids(renderer)
    expected, grazing = brute_force_sphere_ids([(np.array(c), r) for c, r in spheres], VIEW, W * 2, H * 2)
    assert (expected >= 0).sum() > 0.1 * ids.size and len(np.unique(expected)) == len(spheres) + 1   # all seen
    wrong = (ids != expected) & ~grazing
    assert wrong.sum() == 0, f"{wrong.sum()} samples differ, e.g. at {np.argwhere(wrong)[:5].tolist()}"


def debris_cloud(n=3000, seed=3, low=(-2.4, -0.6, -0.3), high=(2.4, 0.6, 2.3)):
    """A dense cloud of small spheres in front of the camera, overlapping each other many times over
    (so that most are hidden and the tile passes cull them), with some given twice (equal depth)."""
    rng = np.random.default_rng(seed)
    centers = rng.uniform(low, high, size=(n, 3))
    radii = rng.uniform(0.03, 0.12, size=n)
    centers[-20:], radii[-20:] = centers[:20], radii[:20]
    return [(tuple(c), float(r)) for c, r in zip(centers, radii)]


def test_a_dense_cloud_of_spheres_is_drawn_as_a_ray_test_sees_it(cpu):
    """Spheres go through tiles, nearest first, and a sphere wholly behind the farthest sample of the
    subtiles its box meets is skipped whole: on a cloud where each sample is covered many times, every
    sample must still show what a ray test against every sphere finds (at equal depth, the larger id),
    against the depth of a box in the cloud drawn before the spheres (which culls too). Only grazing
    rays, and samples where sphere and box are within rounding of each other, may differ."""
    from sandbox.render import raster

    spheres = debris_cloud()
    box = box_triangles((0.3, -0.45, 1.0), (0.8, 0.4, 0.8))      # its front face among the front spheres
    faces = len(box[0])
    renderer = Renderer(W, H)
    renderer.render(frame(box, [], ground=None), VIEW)
    box_words = renderer.samples.to_numpy()
    renderer.render(frame(box, spheres, ground=None), VIEW)
    ids = sample_ids(renderer)
    expected, grazing, t = brute_force_sphere_ids([(np.array(c), r) for c, r in spheres], VIEW, W * 2, H * 2,
                                                  latest_wins=True, depth=True)
    with np.errstate(divide="ignore"):
        sphere_key = np.where(expected >= 0, np.minimum(VIEW.near / t, 1.0) * raster.KEY_SCALE, -1).astype(np.int64)
    box_key = np.where(box_words >= 0, box_words >> 32, -1)
    want = np.where(sphere_key > box_key, expected + faces, sample_ids_of(box_words))
    unsure = grazing | (np.abs(sphere_key - box_key) <= 2)
    assert (ids >= faces).mean() > 0.4 and len(np.unique(ids[ids >= faces])) > 300    # a dense cloud
    assert ((ids >= 0) & (ids < faces)).mean() > 0.01                                # the box shows
    wrong = (ids != want) & ~unsure
    assert wrong.sum() == 0, f"{wrong.sum()} samples differ, e.g. at {np.argwhere(wrong)[:5].tolist()}"


def test_the_sphere_shadows_are_the_highest_point_per_texel(cpu):
    """The shadow map's spheres, tiled and culled like the camera's: each texel holds the height of
    the highest sphere over its centre (to the key's rounding), as a direct evaluation finds."""
    from sandbox.render import raster

    spheres = debris_cloud(low=(-0.8, -0.8, 0.3), high=(0.8, 0.8, 1.5))    # from the light: solid
    renderer = Renderer(W, H, shadow_resolution=256)
    f = frame(None, spheres, ground=None)
    renderer.render(f, VIEW)
    got = renderer.shadow.to_numpy().astype(np.int64)
    L, right, up, origin, extent, lo, span = (np.asarray(v, dtype=float) if i < 4 else float(v)
                                              for i, v in enumerate(renderer._light_frame(f)))
    res = got.shape[0]
    ty, tx = np.mgrid[0:res, 0:res] + 0.5
    best = np.zeros((res, res))
    for c, r in zip(f.sphere_center, f.sphere_radius):
        q = np.array([(c - origin) @ right, (c - origin) @ up]) / extent * res
        rt = r / extent * res
        d2 = (tx - q[0]) ** 2 + (ty - q[1]) ** 2
        h = np.clip((c @ L - lo) / span + np.sqrt(np.maximum(rt * rt - d2, 0.0)) / res * extent / span, 0, 1)
        best = np.where(d2 <= rt * rt, np.maximum(best, h), best)
    expected = (best * raster.KEY_SCALE).astype(np.int64)
    covered = expected > 0
    assert covered.mean() > 0.2
    both = covered & (got > 0)
    assert np.abs(got - expected)[both].max() <= 2             # the key's last units: rounding
    assert ((got > 0) != covered).mean() < 0.002                # coverage differs only on disc rims


def test_the_image_is_the_same_on_any_number_of_workers(cpu):
    """The tile and row passes are claimed by workers as they come free; which worker draws a tile or
    shades a row must not change the image (1 worker, every thread, or a plain parallel loop as on a
    GPU)."""
    f = frame(box_triangles((0, 0.5, 1), (2, 1, 1.6)), debris_cloud(600))
    images = []
    for workers in (1, 2, 0):
        renderer = Renderer(W, H, supersample=1)      # one sample: each variant compiles in a second
        renderer.workers = workers
        images.append(renderer.render(f, VIEW))
    assert images[0].std() > 10
    assert all(np.array_equal(images[0], image) for image in images[1:])


def test_multisampling_shades_a_pixel_once_per_primitive_it_sees(cpu):
    """At 2x2 samples a pixel whose four samples see one primitive is shaded once along the ray
    through their centroid, the pixel's centre: exactly the one-sample image there. Where a pixel's
    samples see different things (silhouettes), its colour is their blend, so edges stay smooth."""
    f = frame(box_triangles((0, 0.5, 1), (2, 1, 1.6)), [((0, -0.2, 1.0), 0.35), ((0.9, -0.5, 0.7), 0.2)],
              ground=None)
    one = Renderer(W, H, supersample=1).render(f, VIEW)
    four = Renderer(W, H, supersample=2)
    image = four.render(f, VIEW)
    ids = sample_ids(four)
    same = ((ids[0::2, 0::2] == ids[1::2, 0::2]) & (ids[0::2, 0::2] == ids[0::2, 1::2])
            & (ids[0::2, 0::2] == ids[1::2, 1::2]))
    assert 0.5 < same.mean() < 0.999
    assert np.array_equal(image[same & (ids[0::2, 0::2] >= 0)], one[same & (ids[0::2, 0::2] >= 0)])
    # A silhouette pixel of the near sphere against the box: between the two colours.
    mixed = ~same & (ids[0::2, 0::2] >= 0)
    sphere_blue, box_red = image[..., 2].astype(int), image[..., 0].astype(int)
    blends = mixed & (sphere_blue > 40) & (box_red > 40)
    assert blends.sum() > 20
    # 3x3 samples, each shaded on its own: the same picture to a few levels (edges sampled finer).
    nine = Renderer(W, H, supersample=3).render(f, VIEW)
    assert np.abs(nine.astype(float) - image).mean() < 3.0


def test_equal_depth_goes_to_the_larger_id_whatever_the_thread_order(cpu):
    """Depth and id are one packed word per sample: two copies of a box at the same place draw the
    second copy's triangles everywhere (the larger id), in every render."""
    corners, normals = box_triangles((0, 0, 1), (1, 0.5, 1))
    both = (np.concatenate([corners, corners]), np.concatenate([normals, normals]))
    renderer = Renderer(W, H)
    for _ in range(3):
        renderer.render(frame(both, ground=None), VIEW)
        ids = sample_ids(renderer)
        drawn = ids[ids >= 0]
        assert len(drawn) > 0.02 * ids.size and drawn.min() >= len(corners)


def luminance(px):
    return float(np.asarray(px, dtype=float) @ [0.2126, 0.7152, 0.0722])


def test_ground_under_a_lit_body_is_darker(cpu):
    from sandbox.render.renderer import LIGHT_DIR

    center = np.array([0.0, 0.0, 1.2])
    img = Renderer(W, H).render(frame(None, [(tuple(center), 0.4)]), VIEW)
    # Where the light ray through the ball's centre meets the ground, and a point beside it.
    shadow_point = center - LIGHT_DIR * (center[2] / LIGHT_DIR[2])
    lit_point = shadow_point + np.array([1.2, 0.0, 0.0])
    (sx, sy, _), (lx, ly, _) = VIEW.project(np.array([shadow_point, lit_point]))
    dark = img[int(sy * H), int(sx * W)]
    lit = img[int(ly * H), int(lx * W)]
    assert luminance(dark) < 0.75 * luminance(lit)


def test_crack_faces_get_the_interior_colour(cpu):
    """Splitting a mesh exposes faces that were interior at rest: they are drawn as crack faces."""
    from sandbox.render.draw import SceneDrawer

    scene = sb.Scene(name="crack", duration=1.0, gravity=(0, 0, 0))
    scene.add_body(sb.shapes.Box(size=(1, 1, 1), center=(0, 0, 1)), material=sb.materials.CONCRETE, elements=64)
    sim = sb.Simulation(scene)
    drawer = SceneDrawer(sim)
    snap = sim.snapshot()
    assert not drawer.surface.crack.any()
    before = drawer.frame(snap).face_color
    # Remove the tets of the front half (y < 0): the mid-plane faces become boundary: crack faces.
    centroid = snap["vertex_pos"][snap["tets"]].mean(axis=1)
    snap = dict(snap, tets=snap["tets"][centroid[:, 1] > 0], tet_body=snap["tet_body"][centroid[:, 1] > 0])
    after = drawer.frame(snap)
    crack = drawer.surface.crack
    assert crack.any() and not crack.all()
    interior = srgb_to_linear(sb.materials.CONCRETE.interior_color)
    assert np.allclose(after.face_color[crack], interior)
    assert not np.allclose(before[0], interior)
    # And they show: the camera looks at the cut from the front.
    view = View.look_at(eye=(0, -4, 1.0), target=(0, 0, 1.0), fov=30, aspect=W / H)
    img = Renderer(W, H).render(after, view)
    outer = Renderer(W, H).render(drawer.frame(sim.snapshot()), view)
    assert np.abs(centre_pixel(img) - centre_pixel(outer)).max() > 20


def fuzzy_difference(a, b):
    import cv2

    a = cv2.GaussianBlur(a.astype(np.float32), (5, 5), 1.5)
    b = cv2.GaussianBlur(b.astype(np.float32), (5, 5), 1.5)
    return np.abs(a - b).mean(), np.percentile(np.abs(a - b), 99)


def test_golden_image(cpu, tmp_path):
    import cv2

    scene = sb.Scene(name="golden", duration=1.0)
    scene.add_ground()
    scene.add_body(sb.shapes.Box(size=(1.0, 0.3, 0.8), center=(0, 0.3, 0.4)), material=sb.materials.CONCRETE,
                   elements=256)
    scene.add_body(sb.shapes.Sphere(radius=0.3, center=(-0.5, -0.5, 0.6)), material=sb.materials.JELLY,
                   elements=256)
    scene.add_camera(eye=(2.0, -3.0, 1.6), target=(0, 0, 0.4), fov=40)
    out = tmp_path / "golden.mp4"
    result = sb.run(scene, video=out, still=0.0, size=(W, H), progress=False, hud=False)
    image = cv2.imread(str(result.still))[:, :, ::-1]
    golden_path = GOLDEN / "scene_160x90.png"
    if not golden_path.exists():
        pytest.fail(f"golden image missing: {golden_path} (copy {result.still} there after looking at it)")
    golden = cv2.imread(str(golden_path))[:, :, ::-1]
    mean, p99 = fuzzy_difference(image, golden)
    # Blurred difference: rounding and rasterization order differ across platforms by a level or two.
    assert mean < 2.0 and p99 < 16.0, (mean, p99)
    # The check can fail: a shifted camera gives a clearly different image.
    assert fuzzy_difference(np.roll(image, 6, axis=1), golden)[0] > 2.0


def test_video_has_exact_frames_size_and_h264(cpu, tmp_path):
    import cv2
    import imageio_ffmpeg

    scene = sb.load_scene("wall_impact").build(sb.SceneParams(elements=64))
    out = tmp_path / "clip.mp4"
    result = sb.run(scene, video=out, metrics=tmp_path / "clip.json", size=(96, 64), fps=20, seconds=0.5,
                    progress=False)
    assert result.status == "ok" and result.frames == 11          # t = 0, 0.05, ..., 0.5
    cap = cv2.VideoCapture(str(out))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    assert len(frames) == 11
    assert frames[0].shape == (64, 96, 3)
    assert all(f.std() > 5 for f in frames)           # not blank
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    reader.close()
    assert meta["codec"].startswith("h264")
    import json

    data = json.loads((tmp_path / "clip.json").read_text())
    assert data["status"] == "ok" and len(data["timeline"]) == 11
    assert [round(e["t"], 9) for e in data["timeline"]] == [round(k / 20, 9) for k in range(11)]
    assert data["duration"] == pytest.approx(0.5, abs=1e-12) and data["requested_seconds"] == 0.5


def test_unstable_run_keeps_its_frames(cpu, tmp_path):
    import json

    import cv2

    scene = sb.load_scene("wall_impact").build(sb.SceneParams(elements=64))
    sim = sb.Simulation(scene)
    sim.dt *= 40.0          # past the CFL limit: it blows up after a few frames
    result = sb.run(scene, video=tmp_path / "boom.mp4", metrics=tmp_path / "boom.json", size=(64, 48), fps=30,
                    seconds=1.0, progress=False, simulation=sim)
    data = json.loads((tmp_path / "boom.json").read_text())
    assert result.status == "unstable" and data["status"] == "unstable"
    assert 1 <= data["frames"] < 30
    cap = cv2.VideoCapture(str(tmp_path / "boom.mp4"))
    count = 0
    while cap.read()[0]:
        count += 1
    assert count == data["frames"]


@pytest.mark.parametrize("size", [(320.5, 180), (320,), "1280x720", (8, 8)])
def test_a_bad_image_size_is_named(cpu, size):
    scene = sb.load_scene("wall_impact").build(sb.SceneParams(elements=64))
    with pytest.raises(ValueError, match="size must be"):
        sb.run(scene, video=None, metrics=None, seconds=0.05, progress=False, size=size)
