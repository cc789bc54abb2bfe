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


def plain(obj, *names) -> None:
    """Store the named numeric fields of a validated frozen dataclass as Python floats and ints, so a
    NumPy scalar given by the user goes on as a plain number."""
    for name in names:
        value = getattr(obj, name)
        if is_integer(value) and not isinstance(value, int):
            object.__setattr__(obj, name, int(value))
        elif is_real(value) and not isinstance(value, (int, float)):
            object.__setattr__(obj, name, float(value))


def is_real(value) -> bool:
    """A real number for a numeric field: Python or NumPy ints and floats, never a bool (True is not 1 m)."""
    import numbers

    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def is_integer(value) -> bool:
    """An integer for a count or an index: Python or NumPy integers, never a bool."""
    import numbers

    return isinstance(value, numbers.Integral) and not isinstance(value, bool)
