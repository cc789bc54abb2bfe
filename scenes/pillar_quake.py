"""Three slender concrete columns carrying heavy caps on a base slab shaken at 3 Hz and 2 g crack and lean."""
import math

import sandbox as sb

DEFAULT_ELEMENTS = 2048
PARAMS = {"frequency": "the shaking's frequency [Hz]", "peak_g": "the shaking's peak acceleration [g]"}


def shaking(frequency: float, peak: float):
    """Sinusoidal shaking along x at `frequency` [Hz] and peak acceleration `peak` [m/s^2], ramped in
    over the first half second: t [s] -> displacement [m]."""
    omega = 2.0 * math.pi * frequency

    def motion(t: float):
        ramp = min(1.0, t / 0.5)
        return (ramp * peak / omega ** 2 * math.sin(omega * t), 0.0, 0.0)
    return motion


def build(params: sb.SceneParams) -> sb.Scene:
    frequency, peak_g = params.get("frequency", 3.0), params.get("peak_g", 2.0)
    if not (0.0 < frequency <= 100.0 and 0.0 <= peak_g <= 20.0):
        raise sb.BadInput(f"parameters frequency must be in (0, 100] Hz and peak_g in [0, 20], got {frequency}, {peak_g}")
    ground_motion = shaking(frequency, peak_g * 9.81)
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
