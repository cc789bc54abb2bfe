import numpy as np
import pytest

import sandbox as sb


@pytest.fixture(scope="session", autouse=True)
def _private_caches(tmp_path_factory):
    """Render pieces, and Taichi's compiled kernels, are cached under temporary folders of this session,
    never in the user's home. (Sharing ~/.cache/taichi with other processes, of other versions of this
    code, left a compiled kernel whose arguments did not match its call: "argument not found" in 3 of
    about 15 CI runs, each time in another kernel, never in a run with a fresh cache. Taichi reads
    TI_OFFLINE_CACHE_FILE_PATH at ti.init; the test workers it starts inherit it.)"""
    import os

    names = {"SANDBOX_CACHE": "cache", "TI_OFFLINE_CACHE_FILE_PATH": "ticache"}
    old = {name: os.environ.get(name) for name in names}
    for name, folder in names.items():
        if name == "SANDBOX_CACHE" or old[name] is None:
            os.environ[name] = str(tmp_path_factory.mktemp(folder))
    yield
    for name, value in old.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value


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
