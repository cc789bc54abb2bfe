"""A concrete beam dropped from 1.5 m onto a concrete floor breaks where it lands."""
import sandbox as sb

DEFAULT_ELEMENTS = 2048
PARAMS = {"height": "the height of the beam's lower face at the start [m] (it starts at 1 m/s down)", "floor": "the floor's material (a preset name)"}


def build(params: sb.SceneParams) -> sb.Scene:
    height = params.get("height", 1.5)
    if not 0.0 <= height <= 100.0:
        raise sb.BadInput(f"parameter height must be in [0, 100] m, got {height}")
    scene = sb.Scene(name="beam_drop", duration=1.0, seed=params.seed)
    # An impedance floor of concrete: the landing stress is rho c v / 2, not the rigid ground's rho c v.
    scene.add_ground(friction=0.6, restitution=0.0, material=params.get("floor", sb.materials.CONCRETE))
    # Tilted a little so one end lands first; its lower face starts `height` above the floor at 1 m/s.
    scene.add_body(sb.shapes.Box(size=(2.4, 0.3, 0.3), center=(0.0, 0.0, height + 0.15)),
                   material=sb.materials.CONCRETE, elements=params.elements, velocity=(0.0, 0.0, -1.0),
                   angular_velocity=(0.0, 0.6, 0.0),
                   fracture=sb.Fracture(strength_spread=0.2, direction_jitter=10.0), name="beam")
    scene.add_camera(eye=(3.2, -4.2, 2.0), target=(0.0, 0.0, 0.5), fov=40)
    return scene


def check(result) -> None:
    m = sb.check_broken(result, "the beam should crack on landing")
    assert m["largest_fragment_fraction"] > 0.1, "the beam should keep large pieces"
