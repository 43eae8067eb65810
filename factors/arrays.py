"""Array helpers shared by the evaluation caches."""

from __future__ import annotations

import numpy as np


def same_array(a: np.ndarray, b: np.ndarray) -> bool:
    """True when a and b hold the same values bit for bit (shape, dtype and bytes): the
    caches' key test, ten times cheaper than np.array_equal on the small arrays of one pass
    (a NaN matches itself, -0.0 does not match 0.0: at worst a cache miss)."""
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()
