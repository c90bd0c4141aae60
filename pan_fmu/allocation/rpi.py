"""Redistributed pseudo-inverse: the cascaded generalised inverse of QCAT's ``cgi_alloc``."""

from __future__ import annotations

import numpy as np

from .base import Allocator, Factorisation
from .pinv import pinv_solution


class RPIAllocator(Allocator):
    """Redistributed pseudo-inverse (Bordignon; QCAT ``cgi_alloc``).

    Start from the pseudo-inverse solution; while it leaves the box, clip the violating
    actuators to their bounds, take them out, and solve for the remaining ones with the
    pseudo-inverse of their columns and the demand that is left. Stops when the free actuators
    fit, none is left, or after ``max_iter`` redistributions.

    Parameters
    ----------
    B, umin, umax, **options
        As :class:`~pan_fmu.allocation.base.Allocator`.
    max_iter : int, optional
        Redistributions at most, default ``m``.

    Examples
    --------
    >>> a = RPIAllocator(np.array([[1.0, 1.0, 2.0]]), -1.0, 1.0)
    >>> r = a.allocate([3.5])
    >>> r.status, r.u
    ('exact', array([0.75, 0.75, 1.  ]))
    """

    name = "rpi"

    def __init__(self, B, umin, umax, *, max_iter: int | None = None, **options):
        super().__init__(B, umin, umax, **options)
        self.max_iter = self.m if max_iter is None else int(max_iter)
        if self.max_iter < 1:
            raise ValueError(f"max_iter must be >= 1, got {max_iter}")

    def _solve(self, v, fac: Factorisation, lo, hi):
        origin = self.origin(lo, hi)
        u = pinv_solution(v, fac, origin)
        free = np.ones(self.m, dtype=bool)
        iterations = 0
        while iterations < self.max_iter:
            out = free & ((u < lo) | (u > hi))
            if not out.any():
                break
            iterations += 1
            u[out] = np.clip(u[out], lo[out], hi[out])
            free &= ~out
            if not free.any():
                break
            Bfree = fac.Bf[:, free]
            rest = v - fac.Bf[:, ~free] @ u[~free] - Bfree @ origin[free]
            u[free] = origin[free] + np.linalg.pinv(Bfree, rcond=1e-10) @ rest
        return u, None, iterations  # clipped by the base class
