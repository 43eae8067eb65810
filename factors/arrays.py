"""Array helpers shared by the evaluation caches and the information kernels."""

from __future__ import annotations

import numba
import numpy as np


def same_array(a: np.ndarray, b: np.ndarray) -> bool:
    """True when a and b hold the same values bit for bit (shape, dtype and bytes): the
    caches' key test, ten times cheaper than np.array_equal on the small arrays of one pass
    (a NaN matches itself, -0.0 does not match 0.0: at worst a cache miss)."""
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@numba.njit(cache=True, inline="always")
def add_outer(H, b, row):
    """H[b] += row row^T, skipping the zero entries of row (the information kernels' rank-1
    update; in this form, `continue` and rx held, LLVM vectorizes the inner loop: 2x)."""
    width = len(row)
    for x in range(width):
        rx = row[x]
        if rx == 0.0:
            continue
        Hx = H[b, x]
        for y in range(width):
            Hx[y] += rx * row[y]
