"""PAN, the pseudo inverse along the null space (Tohidi, Khaki Sedigh & Buzorgnia 2016).

The search itself, equations (11)-(43), is the kernel of :mod:`pan_fmu.allocation._search`
(compiled by numba when present); this module adds the two ways out the kernel leaves to the
caller: the singularity fallback (44) on DAQP and the exact LP finish after a stall.
"""

from __future__ import annotations

import numpy as np

from . import _search
from .base import Allocator, Factorisation, box_origin, exact_status
from .direct import min_linf_lp
from .qp import Q_WEIGHT, R_WEIGHT, check_weights, solve_qp44, unit_scale

_STATUS = {_search.EXACT: "exact", _search.SCALED: "scaled", _search.INVALID: "invalid-input"}


class PANAllocator(Allocator):
    """PAN: pseudo-inverse, then steps along the null space of ``B diag(w)`` (11)-(44).

    Parameters
    ----------
    B, umin, umax, **options
        As :class:`~pan_fmu.allocation.base.Allocator` (rate limits included).
    literal : bool, optional
        False (default): the shipped PAN, which detects the stall of the literal search (an
        element that should leave ``s`` never does) and lets such elements leave ``s``; it is
        exact on every attainable demand. True: the paper read literally (no element leaves
        ``s``, at most ``m - k'`` steps, an inconsistent ``N_fs`` with ``k <= m - k'`` is a
        singularity and goes to (44)).
    max_steps : int, optional
        Cap of the shipped variant's steps before it finishes with the exact LP (HiGHS);
        default ``4 m + 8``.
    q_weight, r_weight : float, optional
        Weights of the singularity fallback (44), as :class:`~pan_fmu.allocation.qp.QPAllocator`.

    Notes
    -----
    The search stops as soon as the largest normalised signal reaches its bound (41), so the
    result uses the actuators' capacity rather than minimising the l-infinity norm further
    (in the example, ``u_p = (5.6, 2.8, 0)`` is brought to ``(5, 4, 0)``).

    Statuses: ``"exact"`` (``B_f u = v``), ``"scaled"`` (infeasible demand, (42)-(43): ``u`` is
    scaled along ``v`` about the box origin, direction kept), ``"fallback"`` (``v`` outside the
    range of ``B_f``, or the literal variant's singularity: the QP (44)).

    Examples
    --------
    >>> import numpy as np
    >>> a = PANAllocator(np.array([[1.0, 1.0, 1.0]]), -5.0, 5.0)
    >>> r = a.allocate([7.0], w=[1.0, 0.5, 0.0])
    >>> r.status, r.u
    ('exact', array([5., 4., 0.]))
    >>> a.allocate([20.0], w=[1.0, 0.5, 0.0]).status
    'scaled'
    """

    name = "pan"

    def __init__(
        self,
        B,
        umin,
        umax,
        *,
        literal: bool = False,
        max_steps: int | None = None,
        q_weight: float = Q_WEIGHT,
        r_weight: float = R_WEIGHT,
        **options,
    ):
        super().__init__(B, umin, umax, **options)
        self.literal = bool(literal)
        self.max_steps = 4 * self.m + 8 if max_steps is None else int(max_steps)
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        self._work = np.empty(_search.workspace_size(self.n, self.m))
        self._qp = (*check_weights(q_weight, r_weight), unit_scale(self.B))

    def _solve_safe(self, v, fac: Factorisation, lo, hi):
        """Run the kernel, which checks ``v`` itself; its rescues when it says so."""
        u, achieved = np.empty(self.m), np.empty(self.n)
        code, steps = _search.pan_kernel(
            v, fac.Bf, fac.pinv, fac.null, lo, hi, self.literal, self.max_steps, u, achieved,
            self._work,
        )
        return self._answer(code == _search.EXACT and exact_status(v, achieved) != "exact",
                            code, steps, u, v, fac, lo, hi)

    def _answer(self, inexact: bool, code: int, steps: int, u, v, fac: Factorisation, lo, hi):
        """The kernel's answer as ``(u, status, iterations)``: its own, or a rescue where it
        says so (or where ``inexact``: the kernel's exact answer misses v by rounding)."""
        status = _STATUS.get(code)
        if inexact:
            code = _search.STALLED  # rounding left the residual above the tolerance: the LP
        elif status is not None:
            return u, status, steps
        return self._rescue(code, steps, v, fac, lo, hi)

    def _rescue(self, code: int, steps: int, v, fac: Factorisation, lo, hi):
        """The two ways out of the kernel: the exact LP after a stall, the fallback (44)."""
        if code == _search.STALLED:
            u_lp, t, it = min_linf_lp(fac.Bf, v, lo, hi)
            if u_lp is not None:
                if t <= 1.0:
                    return u_lp, "exact", steps + it
                origin = box_origin(lo, hi)
                return origin + (u_lp - origin) / t, "scaled", steps + it
        u_qp, it, _ = solve_qp44(fac.Bf, v, lo, hi, *self._qp)
        return u_qp, "fallback", steps + it
