"""A glass pane held in its frame, hit by a 12 cm steel ball at 40 m/s, shatters into many shards."""
import sandbox as sb

DEFAULT_ELEMENTS = 2048
CHECK_ELEMENTS = 512      # coarser, the ball slips between the pane's vertices
WIDTH, HEIGHT, THICKNESS = 1.0, 0.8, 0.03     # [m]; a thick pane keeps the time step reasonable
PARAMS = {"speed": "the ball's speed [m/s]", "ball_radius": "the steel ball's radius [m]"}


def build(params: sb.SceneParams) -> sb.Scene:
    scene = sb.Scene(name="glass_pane", duration=0.2, seed=params.seed, gravity_mode="detached")
    scene.add_ground(friction=0.5)
    base = 0.5
    # Held in a frame: the vertices within 2 cm of the pane's edge are pinned.
    scene.add_body(sb.shapes.Box(size=(WIDTH, THICKNESS, HEIGHT), center=(0.0, 0.0, base + HEIGHT / 2)),
                   material=sb.materials.GLASS, elements=params.elements, name="pane",
                   pinned=lambda p: (abs(p[:, 0]) > WIDTH / 2 - 0.02) | (p[:, 2] < base + 0.02)
                   | (p[:, 2] > base + HEIGHT - 0.02),
                   # Glass's process zone (l_ch = 0.28 mm) is far below any element here: the cohesive law
                   # cannot be resolved, so the pane keeps the talk's brittle split and its radial shards.
                   fracture=sb.Fracture(model=sb.FractureModel.BRITTLE, strength_spread=0.3, direction_jitter=20.0),
                   debris=sb.Debris(m=1.0, min_fragment_tets=2))
    # Contact is per vertex: the ball must be wider than the mesh spacing, or it slips between vertices.
    scene.add_impactor(sb.shapes.Sphere(radius=params.get("ball_radius", 0.06)), material=sb.materials.STEEL,
                       position=(0.08, -0.3, base + 0.45), velocity=(0.0, params.get("speed", 40.0), 0.0),
                       name="ball")
    scene.add_camera(eye=(1.3, -2.0, 1.3), target=(0.0, 0.0, 0.85), fov=40)
    return scene


def check(result) -> None:
    m = sb.check_broken(result, "the ball should crack the pane")
    # Shattered: a hole of glass debris and at least one shard loose of the frame.
    assert m["fragments"] >= 2, f"the pane should shatter into shards, got {m['fragments']} fragments"
    assert m["debris_particles"] > 100, "the hole should turn to glass debris"
