"""A porcelain vase loaded from an OBJ surface (shipped in scenes/assets) dropped from 1 m shatters on the floor."""
from pathlib import Path

import numpy as np

import sandbox as sb

DEFAULT_ELEMENTS = 1024
ASSET = Path(__file__).resolve().parent / "assets" / "vase.obj"
# Porcelain: E 70 GPa, nu 0.22, 2400 kg/m^3, flexural strength ~40 MPa, K_Ic ~1 MPa m^0.5 -> G_c ~ 14 J/m^2
# (Carty & Senapati, J. Am. Ceram. Soc. 81, 1998).
PORCELAIN = sb.Material(name="porcelain", E=70e9, nu=0.22, density=2400.0, tensile_strength=40e6,
                        compressive_strength=500e6, fracture_energy=14.0, damping=5e-7, restitution=0.3,
                        friction=0.5, color=(0.86, 0.87, 0.90), interior_color=(0.95, 0.94, 0.90))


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
    scene = sb.Scene(name="statue_shatter", duration=0.4, seed=params.seed)
    scene.add_ground(friction=0.6)
    # Dropped from 1 m (it arrives at sqrt(2 g 1) = 4.4 m/s; started just above the floor at that
    # speed), tumbling so that its rim lands first.
    scene.add_body(sb.shapes.MeshFile(ASSET, center=(0.0, 0.0, 0.42)), material=PORCELAIN,
                   elements=params.elements, velocity=(0.0, 0.0, -4.4), angular_velocity=(0.0, 4.0, 0.0),
                   name="vase", fracture=sb.Fracture(strength_spread=0.3, direction_jitter=15.0),
                   debris=sb.Debris(m=1.0, min_fragment_tets=2))
    scene.add_camera(eye=(1.6, -1.9, 1.0), target=(0.0, 0.0, 0.25), fov=40)
    return scene


def check(result) -> None:
    m = result.metrics
    assert m["status"] == "ok", m["status"]
    assert m["mass_error"] < 1e-9, m["mass_error"]
    assert m["broken_faces"] > 0, "the vase should break when it lands"
