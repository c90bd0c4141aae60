"""The adaptive step of PAN with the paper's estimator, in one compiled call.

One step of :class:`~pan_fmu.adaptation.adaptive.AdaptiveAllocator` is five kernels: the RLS
update of w_hat and its covariance (:func:`~pan_fmu.adaptation.estimation.rls_step`), the SVD of
the new ``B diag(w_hat)`` (:func:`~pan_fmu.allocation.base.svd_factors`, equations (9)-(14)),
PAN's search (:func:`~pan_fmu.allocation._search.pan_kernel`, (11)-(43)), the check of its
answer (:func:`~pan_fmu.allocation.base.clipped_answer`) and the null-space excitation
(:func:`~pan_fmu.adaptation.estimation.excited`). Called one by one from Python, the calls
between them (argument checks, the factorisation cache, statuses, NumPy conversions) cost as
much as the kernels.

:func:`pan_rls_step` runs the five in one call, in the same order, on the same arrays: the same
numbers bit for bit, compiled or not. :func:`fused_step` is that call for an adaptive allocator
whose parts it covers (:func:`covers`: PAN without rate limits, the paper's estimator in the
frame of y). It leaves to the objects what the kernels leave to Python: the cache of
factorisations, PAN's rescues (the exact LP, the fallback (44)) and the answer to a non-finite
estimate, each by the method the step would call.
"""

from __future__ import annotations

import numpy as np

from pan_fmu.adaptation.estimation import EffectivenessRLS, NullSpaceExcitation, excited, rls_step
from pan_fmu.allocation import _search
from pan_fmu.allocation.base import (
    AllocationResult,
    clipped_answer,
    earned_status,
    is_exact,
    svd_factors,
    verified,
)
from pan_fmu.allocation.pan import PANAllocator
from pan_fmu.compiled import jit

__all__ = ["covers", "fused_step", "pan_rls_step"]


def covers(allocator, estimator) -> bool:
    """Whether :func:`fused_step` can make the steps of this allocator and estimator: PAN
    (:class:`~pan_fmu.allocation.pan.PANAllocator`) without rate limits, and the paper's RLS
    (:class:`~pan_fmu.adaptation.estimation.EffectivenessRLS`) with its bias, if any, in the
    frame of y."""
    return (type(allocator) is PANAllocator and allocator.box()[0] is allocator.umin
            and type(estimator) is EffectivenessRLS and not estimator.earth)


@jit
def pan_rls_step(theta, P, phi0, Bs, u_prev, y, scale, forgetting, forgetting_I, drift, p0,
                 p_min, p_max, jump_threshold, jump_floor, jump_steps, min_regressor, jump_count,
                 B, v, lo, hi, literal, max_steps, work, t, sine_scale, omega, phase, excite):
    """RLS update, factorisation, PAN, check and excitation of one adaptive step.

    The arguments are those of :func:`~pan_fmu.adaptation.estimation.rls_step` (``u_prev``
    the command y was produced by), then of PAN (``B``, ``v``, the box, ``literal``,
    ``max_steps``, ``work``), then of the excitation at time ``t`` (``excite`` False: none).
    A non-finite ``u_prev`` or ``y`` leaves the estimate as it is.

    Returns
    -------
    tuple
        ``(theta, P, jump_count, reset)`` of the RLS; ``w``, the new estimate; ``factors``,
        :func:`~pan_fmu.allocation.base.svd_factors` of ``B diag(w)`` (rank -1 and nothing
        else computed when ``w`` is not finite); PAN's ``code``, ``steps``, ``u`` and whether
        its answer is exact; the checked ``u``, ``achieved``, ``finite`` and ``exact`` of
        :func:`~pan_fmu.allocation.base.clipped_answer`; the excited command.
    """
    reset = False
    if np.isfinite(u_prev).all() and np.isfinite(y).all():
        theta, P, jump_count, reset = rls_step(
            theta, P, phi0, Bs, u_prev, y, scale, forgetting, forgetting_I, drift, p0, p_min,
            p_max, jump_threshold, jump_floor, jump_steps, min_regressor, jump_count)
    n, m = B.shape
    w = theta[:m].copy()
    u, achieved = np.zeros(m), np.zeros(n)
    code, steps, exact = _search.INVALID, 0, False
    if np.isfinite(w).all():
        factors = svd_factors(B, w)
        Bf, pinv, null = factors[0], factors[1], factors[2]
        code, steps = _search.pan_kernel(v, Bf, pinv, null, lo, hi, literal, max_steps, u,
                                         achieved, work)
        exact = is_exact(v, achieved)
    else:
        factors = (B * w, np.zeros((m, n)), np.zeros((m, 0)), -1)
        Bf, null = factors[0], factors[2]
    checked, achieved, finite, checked_exact = clipped_answer(u, Bf, lo, hi, v)
    command = checked
    if excite and null.shape[1] > 0:
        command = excited(checked, null, t, sine_scale, omega, phase, lo, hi)[0]
    return (theta, P, jump_count, reset, w, factors, code, steps, u, exact, checked, achieved,
            finite, checked_exact, command)


def fused_step(allocator: PANAllocator, estimator: EffectivenessRLS,
               excitation: NullSpaceExcitation, u_prev: np.ndarray, t: float, v, y):
    """The adaptive step's update of ``estimator`` and ``allocator.allocate(v, w_hat)`` with
    the excitation at ``t`` added, as the step makes them one by one (:func:`covers` holds).

    Returns
    -------
    w_hat : ndarray (m,)
    result : AllocationResult
        The allocation, as :meth:`~pan_fmu.allocation.base.Allocator.allocate` returns it.
    command : ndarray (m,)
        Its ``u`` with the excitation (``u`` itself for an ``"invalid-input"`` status).
    """
    v = allocator._runtime_vector(v, allocator.n, "v")
    y = np.ascontiguousarray(y, dtype=float).reshape(estimator.n)
    lo, hi = allocator.umin, allocator.umax
    (estimator.theta, estimator.P, estimator.jump_count, reset, w_hat, factors, code, steps, u,
     exact, checked, achieved, finite, checked_exact, command) = pan_rls_step(
        estimator.theta, estimator.P, estimator._phi, estimator._Bs, u_prev, y,
        *estimator._tuning, estimator.jump_count, allocator.B, v, lo, hi, allocator.literal,
        allocator.max_steps, allocator._work, t, *excitation.arguments)
    estimator.resets += reset
    if factors[3] < 0:  # a NaN or Inf estimate: the allocator answers it
        result = allocator.allocate(v, w_hat)
        return w_hat, result, result.u
    fac = allocator._last_fac = allocator._factorised(w_hat, factors)
    answer, status, iterations = allocator._answer(code == _search.EXACT and not exact, code,
                                                   steps, u, v, fac, lo, hi)
    if answer is u:  # the kernel's own answer, checked by the kernel
        status = earned_status(status, finite, checked_exact, v, achieved, fac.Bf, lo, hi)
        if status == "invalid-input":  # a NaN or Inf in v: no excitation
            command = checked
    else:  # a rescue, checked and excited as the step does it
        checked, achieved, status = verified(answer, status, fac.Bf, lo, hi, v)
        command = excitation.excite(t, checked, fac.null)[0]
    allocator.u_prev = checked
    return w_hat, AllocationResult(checked, status, achieved, iterations), command
