"""Array helpers shared by the evaluation caches and the information kernels."""

from __future__ import annotations

import functools
from collections import OrderedDict
from collections.abc import Callable
from typing import TypeVar

import numba
import numpy as np

F = TypeVar("F", bound=Callable)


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


def _value_key(a) -> tuple:
    """A hashable key of an argument's value: an array's shape, dtype and bytes (as
    `same_array` compares them), else the (hashable) value itself."""
    if isinstance(a, np.ndarray):
        return a.shape, a.dtype.str, a.tobytes()
    return type(a).__name__, a


def remembered(maxsize: int = 8) -> Callable[[F], F]:
    """Decorator for a pure function of arrays and scalars: the results for its last
    `maxsize` argument values (positional or by name) are kept and returned again instead
    of being recomputed (a grasp's candidates build one problem each, all with the robot's
    same body spheres). The results are shared between callers, who must not write into
    them; `cache_clear()` forgets them."""

    def wrap(fn: F) -> F:
        cache: OrderedDict = OrderedDict()

        @functools.wraps(fn)
        def inner(*args, **kwargs):
            key = (tuple(_value_key(a) for a in args),
                   tuple((name, _value_key(v)) for name, v in sorted(kwargs.items())))
            if key in cache:
                cache.move_to_end(key)
                return cache[key]
            out = cache[key] = fn(*args, **kwargs)
            while len(cache) > maxsize:
                cache.popitem(last=False)
            return out

        inner.cache_clear = cache.clear
        return inner  # type: ignore[return-value]

    return wrap
