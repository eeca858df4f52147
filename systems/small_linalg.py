"""`Inverse` and `Solve`: numpy.linalg.inv and numpy.linalg.solve of the small
float matrices of the controllers and the event-driven loop, without the
wrappers' per-call overhead.

numpy.linalg.inv and solve check and convert their arguments, then call a LAPACK
gufunc; on a 3 x 3 float64 matrix the checks cost more than the factorization
(5.4 us against 1.7 us for inv, 5.7 us against 1.2 us for solve). These call the
same gufunc on the same arrays, so their results are the same, bit for bit. A
singular matrix gives a non-finite result there (with numpy's RuntimeWarning);
it is then handed to numpy.linalg, which raises its LinAlgError as before.
"""

import numpy as np

__all__ = ["Inverse", "Solve"]

try:
    from numpy.linalg import _umath_linalg
except ImportError:  # another numpy layout: the public functions
    _umath_linalg = None


def _Finite(x: np.ndarray) -> bool:
    # The sum of finite numbers is finite unless it overflows (then the full
    # check decides): cheaper than np.isfinite(x).all().
    return bool(np.isfinite(np.add.reduce(x, axis=None)) or np.isfinite(x).all())


def Inverse(a: np.ndarray) -> np.ndarray:
    """numpy.linalg.inv(a) of a float64 square matrix."""
    if _umath_linalg is not None:
        result = _umath_linalg.inv(a, signature="d->d")
        if _Finite(result):
            return result
    return np.linalg.inv(a)


def Solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """numpy.linalg.solve(a, b) of a float64 square matrix and vector."""
    if _umath_linalg is not None:
        result = _umath_linalg.solve1(a, b, signature="dd->d")
        if _Finite(result):
            return result
    return np.linalg.solve(a, b)
