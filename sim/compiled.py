"""Helpers of the simulator's compiled (numba) kernels: Python's own ``min`` / ``max`` semantics.

The kernels must give the bits the plain-Python model gave: no fastmath (numba's default), and
``min(a, b)`` / ``max(a, b)`` as Python evaluates them (the first argument unless the second is
strictly smaller / larger; this matters for signed zeros and NaN).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def pymin(a, b):
    return b if b < a else a


@njit(cache=True, inline="always")
def pymax(a, b):
    return b if b > a else a
