"""numba's `njit` for the compiled loops, without scipy.

At its first compiled call (cached or not) numba checks once whether scipy's BLAS imports, for
np.correlate and np.convolve, which no loop here uses; importing it imports scipy.linalg, about
0.1 s of every `autolabel label`. Here that check fails at once instead, unless scipy.linalg is
imported already.
"""
from __future__ import annotations

import sys

from numba import njit

if "scipy.linalg" not in sys.modules:
    sys.modules["scipy.linalg.cython_blas"] = None  # an import of it fails, importing nothing
    try:
        import numba.np.arraymath  # noqa: F401  (the module that checks)
    finally:
        del sys.modules["scipy.linalg.cython_blas"]

__all__ = ["njit"]
