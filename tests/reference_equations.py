"""Independent definitions the tests check the project's equations against.

Written apart from `systems.fixed_time_laws` (which uses np.copysign) so that a
mistake there does not cancel in a comparison; one definition for every test.
"""

import numbers

import numpy as np


def sgn(x):
    """sgn(x) in {-1, 0, 1}: a float for a real number, elementwise for arrays."""
    if isinstance(x, numbers.Real):
        return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
    return np.sign(x)


def sig(x, a):
    """sig^a(x) = |x|^a sgn(x) of the paper; plain floats stay plain floats (the
    brute-force integration of tests/test_exact_integration.py runs on them)."""
    if isinstance(x, numbers.Real):
        return abs(x) ** a * sgn(x)
    return np.abs(x) ** a * np.sign(x)
