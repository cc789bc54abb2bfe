"""Three slender concrete columns carrying heavy caps on a base slab shaken at 3 Hz and 2 g crack and lean."""
import math

import sandbox as sb

DEFAULT_ELEMENTS = 2048
FREQUENCY, PEAK_ACCELERATION = 3.0, 2.0 * 9.81     # [Hz], [m/s^2]


def ground_motion(t: float):
    """Sinusoidal shaking along x, ramped in over the first half second (displacement [m])."""
    omega = 2.0 * math.pi * FREQUENCY
    ramp = min(1.0, t / 0.5)
    return (ramp * PEAK_ACCELERATION / omega ** 2 * math.sin(omega * t), 0.0, 0.0)


def build(params: sb.SceneParams) -> sb.Scene:
    scene = sb.Scene(name="pillar_quake", duration=1.5, seed=params.seed)
    scene.add_ground(friction=0.7)
    slab_top = 0.3
    scene.add_body(sb.shapes.Box(size=(3.0, 1.2, slab_top), center=(0.0, 0.0, slab_top / 2)),
                   material=sb.materials.CONCRETE, elements=max(64, params.elements // 8), fracture=None,
                   pinned=lambda p: p[:, 2] < 1e-6, support_motion=ground_motion, name="base")
    for x in (-1.0, 0.0, 1.0):
        # Cast into the slab: the column's foot moves with it.
        scene.add_body(sb.shapes.Box(size=(0.2, 0.2, 3.0), center=(x, 0.0, slab_top + 1.5)),
                       material=sb.materials.CONCRETE, elements=params.elements // 3, name=f"column{x:+.0f}",
                       pinned=lambda p: p[:, 2] < slab_top + 1e-6, support_motion=ground_motion,
                       fracture=sb.Fracture(strength_spread=0.2, direction_jitter=10.0))
        # A 0.2 t cap resting on top (contact and friction hold it): its inertia bends the column.
        scene.add_body(sb.shapes.Box(size=(0.5, 0.5, 0.35), center=(x, 0.0, slab_top + 3.0 + 0.175)),
                       material=sb.materials.CONCRETE, elements=max(24, params.elements // 24), fracture=None,
                       name=f"cap{x:+.0f}")
    scene.add_camera(eye=(3.5, -6.5, 2.6), target=(0.0, 0.0, 1.5), fov=42)
    return scene


def check(result) -> None:
    sb.check_broken(result, "the shaking should crack the columns")
