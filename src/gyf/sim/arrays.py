"""Array helpers for the hot paths, in the namespace the simulation's state lives in.

The CPU backend's state is numpy (float64), and for numpy arrays every function here and in the
tasks runs plain numpy, bit for bit. The MJX backends can keep their state on the device as torch
tensors (float32): array-api-compat's torch namespace gives the same functions there, so rewards,
observations and modes never leave the device.
"""

from __future__ import annotations

import array_api_compat
import numpy as np


def xp_of(*arrays):
    """The array namespace of ``arrays``: numpy itself for numpy arrays, array-api-compat's for torch."""
    if all(isinstance(a, np.ndarray | np.generic | float | int | bool) for a in arrays):
        return np
    return array_api_compat.array_namespace(*arrays)


def device_of(x):
    """The device of ``x`` ("cpu" for numpy)."""
    return array_api_compat.device(x)


def like(value, ref):
    """``value`` (a constant, a host array or an array of ``ref``'s namespace) in ``ref``'s namespace
    and on its device, floats in ``ref``'s float dtype. Unchanged for a numpy ``ref``, so numpy code
    keeps its numbers."""
    if isinstance(ref, np.ndarray):
        return value
    xp = xp_of(ref)
    if not isinstance(value, np.ndarray | np.generic | float | int | bool | list | tuple):
        floating = xp.isdtype(value.dtype, "real floating")
        return xp.asarray(value, dtype=ref.dtype if floating else None, device=device_of(ref))
    value = np.asarray(value)
    dtype = ref.dtype if value.dtype.kind == "f" else None
    return xp.asarray(value, dtype=dtype, device=device_of(ref))


_CONSTS: dict[tuple, tuple] = {}


def const(value, ref):
    """A constant that lives as long as the program (a module-level array, a class attribute) as ``like``
    gives it, made once per device and dtype: hot paths then copy nothing from the host per call (a
    copy from pageable host memory to a GPU waits for it). Unchanged for a numpy ``ref``."""
    if isinstance(ref, np.ndarray):
        return value
    key = (id(value), str(device_of(ref)), ref.dtype)
    hit = _CONSTS.get(key)
    if hit is None or hit[0] is not value:
        hit = _CONSTS[key] = (value, like(value, ref))
    return hit[1]


def full_ns(shape, fill, ref, dtype=None):
    """``shape`` filled with ``fill`` in ``ref``'s namespace, device and (by default) dtype."""
    xp = xp_of(ref)
    return xp.full(shape, fill, dtype=ref.dtype if dtype is None else dtype, device=device_of(ref))


def zeros_like_ns(shape, ref, dtype=None):
    """Zeros of ``shape`` in ``ref``'s namespace, device and (by default) dtype."""
    return full_ns(shape, 0, ref, dtype)


def copy(x):
    """A copy of ``x`` in its own namespace."""
    return xp_of(x).asarray(x, copy=True)


def to_numpy(x) -> np.ndarray:
    """``x`` as a host numpy array (a no-op for numpy); the boundary to host-only code."""
    if isinstance(x, np.ndarray):
        return x
    return np.asarray(x.detach().cpu() if hasattr(x, "detach") else x)


def vec_norm(x: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis, (..., k) -> (...) (numpy's generic norm is slow on small axes)."""
    xp = xp_of(x)
    return xp.sqrt(xp.einsum("...i,...i->...", x, x))
