"""sandbox: a destruction-simulation sandbox on tetrahedral FEM, written in Python and Taichi.

    import sandbox as sb
    scene = sb.Scene(name="drop", duration=1.0)
    scene.add_ground()
    scene.add_body(sb.shapes.Sphere(radius=0.2, center=(0, 0, 1)), material=sb.materials.RUBBER,
                   elements=1024)
    sim = sb.Simulation(scene)
    sim.advance(1.0)
    print(sim.metrics())

Importing sandbox starts nothing: the Taichi runtime starts with the first Simulation.
"""
from . import materials, shapes
from .debris import Debris
from .fracture import Criterion, Fracture, FractureModel, StrengthScaling
from .materials import Material
from .mesh import MeshError, TetMesh
from .pieces import Pieces
from .scene import LADDER, Body, Camera, Ground, Impactor, Scene, SceneParams
from .scenes import check_broken, load_scene, scene_names
from .run import RunResult, run
from .errors import BadInput, SandboxError, SceneError, SimulationUnstable
from .simulation import Simulation

__all__ = [
    "BadInput", "SandboxError", "SceneError", "Criterion", "Debris", "Fracture", "FractureModel", "StrengthScaling", "LADDER", "Body", "RunResult", "run", "Camera", "Ground", "Impactor", "Material", "MeshError", "Pieces", "Scene", "SceneParams", "Simulation",
    "SimulationUnstable", "TetMesh", "check_broken", "load_scene", "materials", "scene_names", "shapes",
]
__version__ = "0.1.0"
