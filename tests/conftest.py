import numpy as np
import pytest

import sandbox as sb


@pytest.fixture(scope="session", autouse=True)
def _piece_cache(tmp_path_factory):
    """Render pieces are cached under a temporary folder, never in the user's home."""
    import os

    old = os.environ.get("SANDBOX_CACHE")
    os.environ["SANDBOX_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    yield
    if old is None:
        os.environ.pop("SANDBOX_CACHE", None)
    else:
        os.environ["SANDBOX_CACHE"] = old


@pytest.fixture(scope="session")
def cpu():
    """The CPU Taichi runtime in double precision, shared by the whole test session."""
    from sandbox import runtime

    return runtime.ensure("cpu", "f64")


def mesh_scene(mesh, material=None, gravity=(0.0, 0.0, 0.0), **body):
    """A scene of one body given directly as a TetMesh."""
    scene = sb.Scene(name="test", duration=1.0, gravity=gravity)
    scene.add_body(mesh, material=material or sb.materials.RUBBER, elements=None, **body)
    return scene


def box_scene(size=(1.0, 1.0, 1.0), center=(0.0, 0.0, 0.0), material=None, elements=64, gravity=(0, 0, 0),
              ground=None, duration=1.0, **body):
    scene = sb.Scene(name="test", duration=duration, gravity=gravity)
    if ground is not None:
        scene.add_ground(**ground)
    scene.add_body(sb.shapes.Box(size=size, center=center), material=material or sb.materials.RUBBER,
                   elements=elements, **body)
    return scene


def rng(seed=0):
    return np.random.default_rng(seed)
