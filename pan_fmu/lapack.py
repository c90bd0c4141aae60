"""NumPy's LAPACK routines for the closed loop's small matrices, without the wrappers' overhead.

On a 9 x 9 covariance or a 3 x 6 control matrix, ``np.linalg.eigh``, ``svd`` and ``solve``
spend more time in their argument checks and in setting up the floating-point error state than
in LAPACK. The functions here call the same LAPACK routines the wrappers call (the gufuncs of
``numpy.linalg._umath_linalg``), so they return the same numbers, bit for bit. When a result holds
a NaN (no convergence, a singular matrix, a NaN in the input) they call the NumPy wrapper again,
which raises its ``LinAlgError`` or returns its own answer; where the gufuncs cannot be imported
(a NumPy that moved them) they are the NumPy wrappers.
"""

from __future__ import annotations

import math

import numpy as np

try:
    from numpy.linalg import _umath_linalg as _gufuncs
except ImportError:  # pragma: no cover - every NumPy from 1.26 to 2.4 has it
    _gufuncs = None

__all__ = ["eigh", "svd", "solve"]


def _finite(x: np.ndarray) -> bool:
    return all(map(math.isfinite, x.ravel().tolist()))


def eigh(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.linalg.eigh(a)`` of a symmetric float matrix (lower triangle): ``(values, vectors)``.

    Examples
    --------
    >>> values, vectors = eigh(np.array([[2.0, 1.0], [1.0, 2.0]]))
    >>> values.tolist()
    [1.0, 3.0]
    """
    if _gufuncs is not None:
        values, vectors = _gufuncs.eigh_lo(a, signature="d->dd")
        if _finite(values):
            return values, vectors
    return tuple(np.linalg.eigh(a))


def svd(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.linalg.svd(a, full_matrices=True)`` of a float matrix: ``(U, S, Vt)``.

    Examples
    --------
    >>> U, S, Vt = svd(np.array([[3.0, 0.0, 0.0]]))
    >>> S.tolist(), Vt.shape
    ([3.0], (3, 3))
    """
    if _gufuncs is not None:
        U, S, Vt = _gufuncs.svd_f(a, signature="d->ddd")
        if _finite(S):
            return U, S, Vt
    return tuple(np.linalg.svd(a, full_matrices=True))


def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(a, b)`` for a square float ``a`` and a 2-D ``b``.

    Examples
    --------
    >>> solve(np.array([[2.0, 0.0], [0.0, 4.0]]), np.array([[2.0], [2.0]])).ravel().tolist()
    [1.0, 0.5]
    """
    if _gufuncs is not None:
        x = _gufuncs.solve(a, b, signature="dd->d")
        if _finite(x):
            return x
    return np.linalg.solve(a, b)
