"""Device arrays: creation, padded uploads and row read-backs, in one place.

Every Taichi ndarray of a run is made here, in the float type of the running runtime (`real()`, f64 or
f32 by `runtime.ensure(precision=...)`); numpy is the host side, always float64 or int32.
"""
from __future__ import annotations

import numpy as np
import taichi as ti

from .. import runtime

PATH_SLOTS = 256    # substeps per launch at most: prescribed paths (impactors, supports) are uploaded per launch

vec2, vec3, vec4, mat3 = ti.math.vec2, ti.math.vec3, ti.math.vec4, ti.math.mat3
ivec3, ivec4 = ti.types.vector(3, ti.i32), ti.types.vector(4, ti.i32)


def real():
    """Taichi's float type of the running runtime (ti.f64 or ti.f32)."""
    return ti.f64 if runtime.current().precision == "f64" else ti.f32


def np_real() -> type:
    """The numpy float type matching `real()`."""
    return np.float64 if runtime.current().precision == "f64" else np.float32


def _np_type(arr) -> type:
    """The numpy scalar type of an ndarray (its `dtype` is the element's scalar type)."""
    return np.int32 if arr.dtype == ti.i32 else np_real()


def row_bytes(arr) -> int:
    """Bytes of one row of an ndarray of i32 or the runtime's floats (scalar, vector or matrix rows)."""
    return int(np.prod(tuple(getattr(arr, "element_shape", ())), dtype=np.int64)) * np.dtype(_np_type(arr)).itemsize


def new(dtype, shape, fill=None):
    """A new ndarray of `dtype` (a scalar or vector/matrix type; None: the runtime's float). Empty
    dimensions get one row (Taichi refuses zero-size arrays)."""
    shape = tuple(max(int(n), 1) for n in shape) if isinstance(shape, tuple) else max(int(shape), 1)
    arr = ti.ndarray(dtype if dtype is not None else real(), shape)
    if fill is not None:
        arr.fill(fill)
    return arr


def _width(arr) -> int | None:
    """Columns of a one-dimensional scalar (0) or vector ndarray's rows of i32 or floats; None for any
    other (matrices, other dimensions and types go through Taichi's own copies)."""
    shape = tuple(getattr(arr, "element_shape", ()))
    if len(arr.shape) != 1 or arr.dtype not in (ti.i32, ti.f32, ti.f64) or len(shape) > 1:
        return None
    return shape[0] if shape else 0


def serial_copies() -> bool:
    """Copy loops run serialized on the CPU: a parallel loop's launch costs more than the copy."""
    return not runtime.current().is_gpu


def upload(arr, data, fill=0) -> None:
    """Write `data` into the first rows of `arr`, the rest set to `fill`: one host-to-device copy."""
    data = np.asarray(data)
    full = np.full(tuple(arr.shape) + tuple(getattr(arr, "element_shape", ())), fill, dtype=_np_type(arr))
    with np.errstate(over="ignore"):      # in f32, values past its range (1e300 "never") become inf
        full[: len(data)] = data
    if _width(arr) is None:
        arr.from_numpy(full)
    else:
        upload_rows(arr, full)


def upload_rows(arr, data, start: int = 0) -> None:
    """Write `data` into rows [start, start + len(data)) of `arr`, leaving the other rows as they are:
    one small copy where `upload` would copy (and first fill) the whole capacity."""
    upload_at(arr, np.arange(start, start + len(data), dtype=np.int32), data)


def upload_at(arr, rows: np.ndarray, data) -> None:
    """Write data[i] into row rows[i] of `arr` (scattered rows; the others as they are)."""
    from .kernels import write_rows

    with np.errstate(over="ignore"):      # as in `upload`: in f32, 1e300 ("never") becomes inf
        data = np.ascontiguousarray(data, dtype=_np_type(arr))
    if len(data):
        write_rows(np.ascontiguousarray(rows, dtype=np.int32), data, arr, 0 if data.ndim == 1 else data.shape[1],
                   serial_copies())


def from_numpy(dtype, data, capacity: int | None = None, fill=0):
    """A new ndarray of `dtype` holding `data` in its first rows (capacity rows in all, the rest `fill`)."""
    data = np.asarray(data)
    arr = new(dtype, capacity if capacity is not None else len(data))
    upload(arr, data, fill)
    return arr


def read_rows(arr, n: int) -> np.ndarray:
    """The first n rows of a vec3 or vec4 ndarray as float64 (n, 3 or 4), copying only those rows."""
    from . import kernels

    out = np.empty((n, arr.n), dtype=np_real())
    if n:
        kernels.read_rows(n, arr, out, arr.n, serial_copies())
    return out.astype(np.float64, copy=False)


def read(arr, n: int | None = None) -> np.ndarray:
    """The first n rows (all by default) of any ndarray, float arrays as float64."""
    from . import kernels

    width = _width(arr)
    if width is None:
        data = arr.to_numpy()[:n]
    else:
        n = arr.shape[0] if n is None else min(int(n), arr.shape[0])
        data = np.empty((n, width) if width else n, dtype=_np_type(arr))
        if n:
            kernels.read_rows(n, arr, data, width, serial_copies())
    return data.astype(np.float64) if data.dtype.kind == "f" else data
