"""The library's error types. The CLI maps them to exit codes (DESIGN.md section 6): `BadInput` and its
kinds are the user's to fix (exit 2, one line naming the bad value); anything else is a failure inside
sandbox (exit 1, with its traceback). Pure Python: importing it imports nothing else."""


class SandboxError(Exception):
    """Base of every error sandbox raises on purpose."""


class BadInput(SandboxError, ValueError):
    """Input the user can fix: a parameter out of range, a path, a scene or mesh file. The message names
    the bad value and, where there is one, the valid range. A ValueError, so `except ValueError` works."""


class SceneError(BadInput):
    """A scene script that cannot be found, imported or built; the message names the file."""


class MeshError(BadInput):
    """A mesh that cannot be simulated: says what is wrong and where."""


class SimulationUnstable(SandboxError, RuntimeError):
    """The explicit integration blew up; the message says when, where and what to try."""
