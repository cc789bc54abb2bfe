"""A terracotta vase loaded from an OBJ surface (shipped in scenes/assets), drawn as 1500 pre-split pieces, dropped from 1 m shatters on the floor."""
from pathlib import Path

import numpy as np

import sandbox as sb

DEFAULT_ELEMENTS = 1024
PARAMS = {"speed": "the landing speed [m/s] (4.4: dropped from 1 m)", "pieces": "render pieces of the vase (0: draw its tets)"}
ASSET = Path(__file__).resolve().parent / "assets" / "vase.obj"
# Terracotta (fired clay): E ~20 GPa, nu 0.2, 1900 kg/m^3, flexural strength ~10 MPa, compressive ~60 MPa,
# K_Ic ~0.8 MPa m^0.5 -> G_c ~ 30 J/m^2 (Kingery, Introduction to Ceramics, 2nd ed., 1976, ch. 15).
TERRACOTTA = sb.Material(name="terracotta", E=20e9, nu=0.2, density=1900.0, tensile_strength=10e6,
                         compressive_strength=60e6, fracture_energy=30.0, damping=2e-6, restitution=0.1,
                         friction=0.6, color=(0.72, 0.38, 0.24), interior_color=(0.80, 0.52, 0.38))


def vase_profile() -> np.ndarray:
    """(radius, height) [m] of a solid vase of revolution, from the bottom centre to the top centre."""
    z = np.linspace(0.0, 0.6, 25)
    # Foot, belly at a third of the height, narrow neck, flared lip (a smooth sum of bumps).
    r = 0.10 + 0.09 * np.exp(-((z - 0.22) / 0.12) ** 2) - 0.05 * np.exp(-((z - 0.47) / 0.06) ** 2) \
        + 0.03 * np.exp(-((z - 0.6) / 0.04) ** 2)
    return np.vstack([[0.0, 0.0], np.column_stack([r, z]), [0.0, 0.6]])


def make_vase(path: Path = ASSET) -> Path:
    """Write the vase as a closed OBJ surface (trimesh's revolve; 48 sections)."""
    import trimesh

    mesh = trimesh.creation.revolve(vase_profile(), sections=48)
    assert mesh.is_watertight
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh.export(path)
    return path


def build(params: sb.SceneParams) -> sb.Scene:
    if not ASSET.is_file():
        make_vase()
    speed, pieces = params.get("speed", 4.4), params.get("pieces", 1500)
    scene = sb.Scene(name="statue_shatter", duration=0.3, seed=params.seed)
    scene.add_ground(friction=0.6)
    # Dropped from 1 m (it arrives at sqrt(2 g 1) = 4.4 m/s; started just above the floor at that
    # speed), tumbling so that its rim lands first.
    scene.add_body(sb.shapes.MeshFile(ASSET, center=(0.0, 0.0, 0.42)), material=TERRACOTTA,
                   elements=params.elements, velocity=(0.0, 0.0, -speed), angular_velocity=(0.0, 4.0, 0.0),
                   name="vase", fracture=sb.Fracture(strength_spread=0.3, direction_jitter=15.0),
                   debris=sb.Debris(m=1.0, min_fragment_tets=2),
                   # Drawn as 1500 Voronoi pieces of the OBJ surface, carried by the tets (SEED.md section 5).
                   pieces=sb.Pieces(count=pieces, seed=params.seed) if pieces else None)
    scene.add_camera(eye=(1.6, -1.9, 1.0), target=(0.0, 0.0, 0.25), fov=40)
    return scene


def check(result) -> None:
    sb.check_broken(result, "the vase should break when it lands")
