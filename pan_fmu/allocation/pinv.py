"""Pseudo-inverse allocation with clipping, the simplest baseline (equation (11), then clip)."""

from __future__ import annotations

import numpy as np

from .base import Allocator, Factorisation


def pinv_solution(v: np.ndarray, fac: Factorisation, origin: np.ndarray) -> np.ndarray:
    """Return ``o + P_f (v - B_f o)``: the minimum-norm solution (11) about the box origin ``o``.

    Parameters
    ----------
    v : ndarray, shape (n,)
    fac : Factorisation
        Factors of ``B_f``.
    origin : ndarray, shape (m,)
        :func:`~pan_fmu.allocation.base.box_origin` of the box.

    Returns
    -------
    ndarray, shape (m,)
        Not clipped.
    """
    return origin + fac.pinv @ (v - fac.Bf @ origin)


class PinvAllocator(Allocator):
    """``u = clip(P_f v)``: the minimum-norm solution (11), clipped into the box.

    Exact when ``P_f v`` is inside the box; otherwise the clipped ``u`` changes the direction of
    the achieved virtual control (status ``"fallback"``). Where the box excludes zero, ``u`` is
    measured from :func:`~pan_fmu.allocation.base.box_origin`.

    Examples
    --------
    >>> import numpy as np
    >>> a = PinvAllocator(np.array([[1.0, 1.0, 1.0]]), -5.0, 5.0)
    >>> a.allocate([3.0]).u
    array([1., 1., 1.])
    """

    name = "pinv"

    def _solve(self, v, fac: Factorisation, lo, hi):
        return pinv_solution(v, fac, self.origin(lo, hi)), None, 0  # clipped by the base class
