"""The Taichi runtime: the only place `ti.init` is called.

One runtime lives per process. `ensure(arch, precision, threads)` starts it on first use and is a no-op
when it is already running with the same settings; asking for other settings restarts it (every Taichi
array made before is invalidated, so do that only between Simulations). `threads`: the CPU threads its
parallel loops and the step's workers use (default: the environment's SANDBOX_THREADS, else every
core); runs that share the cores (`sandbox compare`'s workers) take a share each.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

from .errors import BadInput

ARCHES = ("cpu", "cuda", "vulkan", "auto")
# Taichi's own control-flow passes (store-to-load forwarding over reaching definitions) take most of a
# kernel's compilation: the step's 22 s of a fresh compile, 5 s without them. LLVM does the same work
# after them: the step, the particles and the renderer run as fast either way (README, Benchmarks).
CFG_OPTIMIZATION = False
PRECISIONS = ("f32", "f64")
# Loop indices per worker of a loop whose workers claim their work (the step's threads policy, the
# renderer's tiles and rows): Taichi's CPU loops hand out blocks of at least 512 indices, whatever
# block_dim says, so a worker is every 512th index of a loop of 512 x workers.
WORKER_SLOTS = 512


@dataclass(frozen=True)
class Runtime:
    arch: str        # the arch asked for: cpu | cuda | vulkan | auto
    actual: str      # the arch Taichi runs on: x64 | arm64 | cuda | vulkan ...
    precision: str   # f32 | f64, Taichi's default float
    threads: int = 1  # CPU threads of its parallel loops

    @property
    def is_gpu(self) -> bool:
        return self.actual not in ("x64", "arm64")


_current: Runtime | None = None


def default_threads() -> int:
    """SANDBOX_THREADS if set, else every core this process may run on."""
    text = os.environ.get("SANDBOX_THREADS", "").strip()
    if text:
        try:
            value = int(text)
        except ValueError:
            value = 0
        if value < 1:
            raise BadInput(f"SANDBOX_THREADS must be a whole number of at least 1, got {text!r}")
        return value
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def ensure(arch: str = "cpu", precision: str | None = None, threads: int | None = None) -> Runtime:
    """Start (or reuse) the Taichi runtime. `precision` defaults to f64 on the CPU, f32 on a GPU;
    `threads` to the running runtime's, or default_threads() when starting one."""
    global _current
    if arch not in ARCHES:
        raise BadInput(f"arch must be one of {', '.join(ARCHES)}, got {arch!r}")
    if precision is not None and precision not in PRECISIONS:
        raise BadInput(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise BadInput(f"threads must be a whole number of at least 1, got {threads!r}")
    if (_current is not None and _current.arch == arch and precision in (None, _current.precision)
            and threads in (None, _current.threads)):
        return _current
    import taichi as ti

    threads = threads or (_current.threads if _current is not None else default_threads())
    precision = precision or (_current.precision if _current is not None and _current.arch == arch else None)

    if _current is not None:
        ti.reset()
    target = {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan, "auto": ti.gpu}[arch]
    fp = precision or ("f64" if arch == "cpu" else "f32")
    ti.init(arch=target, default_fp=getattr(ti, fp), default_ip=ti.i32, offline_cache=True, log_level=ti.WARN,
            cfg_optimization=CFG_OPTIMIZATION, cpu_max_num_threads=threads)
    actual = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    if arch in ("cuda", "vulkan") and actual != arch:
        ti.reset()
        _current = None
        raise BadInput(f"arch {arch!r} was asked for but Taichi could not start it on this machine (it fell back "
                       f"to {actual}): use --arch cpu")
    if precision is None and arch == "auto" and actual in ("x64", "arm64") and fp != "f64":
        ti.reset()
        ti.init(arch=ti.cpu, default_fp=ti.f64, default_ip=ti.i32, offline_cache=True, log_level=ti.WARN,
                cfg_optimization=CFG_OPTIMIZATION, cpu_max_num_threads=threads)
        fp = "f64"
    _current = Runtime(arch=arch, actual=actual, precision=fp, threads=threads)
    return _current


def current() -> Runtime | None:
    """The running runtime, or None before the first `ensure`."""
    return _current
