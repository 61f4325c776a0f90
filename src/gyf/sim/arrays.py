"""Small array helpers for the hot paths (numpy's generic norm is slow on small trailing axes)."""

from __future__ import annotations

import numpy as np


def vec_norm(x: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis, (..., k) -> (...)."""
    return np.sqrt(np.einsum("...i,...i->...", x, x))
