"""The Taichi runtime: the only place `ti.init` is called.

One runtime lives per process. `ensure(arch, precision)` starts it on first use and is a no-op when
it is already running with the same settings; asking for other settings restarts it (every Taichi
array made before is invalidated, so do that only between Simulations).
"""
from __future__ import annotations

from dataclasses import dataclass
from .errors import BadInput

ARCHES = ("cpu", "cuda", "vulkan", "auto")
PRECISIONS = ("f32", "f64")


@dataclass(frozen=True)
class Runtime:
    arch: str        # the arch asked for: cpu | cuda | vulkan | auto
    actual: str      # the arch Taichi runs on: x64 | arm64 | cuda | vulkan ...
    precision: str   # f32 | f64, Taichi's default float

    @property
    def is_gpu(self) -> bool:
        return self.actual not in ("x64", "arm64")


_current: Runtime | None = None


def ensure(arch: str = "cpu", precision: str | None = None) -> Runtime:
    """Start (or reuse) the Taichi runtime. `precision` defaults to f64 on the CPU, f32 on a GPU."""
    global _current
    if arch not in ARCHES:
        raise BadInput(f"arch must be one of {', '.join(ARCHES)}, got {arch!r}")
    if precision is not None and precision not in PRECISIONS:
        raise BadInput(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if _current is not None and _current.arch == arch and precision in (None, _current.precision):
        return _current
    import taichi as ti

    if _current is not None:
        ti.reset()
    target = {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan, "auto": ti.gpu}[arch]
    fp = precision or ("f64" if arch == "cpu" else "f32")
    ti.init(arch=target, default_fp=getattr(ti, fp), default_ip=ti.i32, offline_cache=True,
            log_level=ti.WARN)
    actual = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    if arch in ("cuda", "vulkan") and actual != arch:
        ti.reset()
        _current = None
        raise BadInput(f"arch {arch!r} was asked for but Taichi could not start it on this machine (it fell back "
                       f"to {actual}): use --arch cpu")
    if precision is None and arch == "auto" and actual in ("x64", "arm64") and fp != "f64":
        ti.reset()
        ti.init(arch=ti.cpu, default_fp=ti.f64, default_ip=ti.i32, offline_cache=True, log_level=ti.WARN)
        fp = "f64"
    _current = Runtime(arch=arch, actual=actual, precision=fp)
    return _current


def current() -> Runtime | None:
    """The running runtime, or None before the first `ensure`."""
    return _current
