"""PAN's normalised search, equations (11)-(43), as one kernel.

The kernel is compiled by numba where it is installed and runs uncompiled otherwise, the same
source giving the same numbers (:mod:`pan_fmu.compiled`; uncompiled it costs about 0.1 ms per call
on the vessel instead of a few microseconds).

Geometry (the paper's notation around (23)-(31) is loose; this is its intent). Every ``u`` with
``B_f u = v`` is ``u_p + N_f z`` (equations (12)-(15)). The normalised signal of actuator ``q`` is
``g_q = u_q / u_b_q`` with ``u_b_q`` the bound on the side of ``u_q`` (equations (16)-(18)), and
``h = max_q g_q`` (19); ``s`` holds the indices at ``h`` (20). A step moves along the null space so
that every element of ``s`` falls at the same normalised rate, with the minimum-norm ``z``
(equations (22)-(32)): with ``A_s = U_s^-1 N_fs``, ``z = -pinv(A_s) 1``. The step ends when an
element outside ``s`` reaches ``h`` on either side of zero (the step lengths (33)-(35) and the
directionality correction (36)-(39)), or when ``s`` reaches the bound, ``h = 1`` (41). When ``s``
holds more elements than the null space can move, the demand is infeasible and ``u`` is scaled by
``1 / h`` ((42)-(43)).

The stall, and how the shipped variant avoids it. Read literally, an element never leaves
``s``: once ``A_s z = -1`` has no solution the paper declares the demand infeasible (more than
``m - k'`` elements) or singular (fallback (44)). But ``h`` may still decrease along a direction
in which some elements of ``s`` fall faster than others; those elements should leave ``s``. The
shipped variant then solves the small non-negative least-squares problem
``min ||[A_s^T; 1^T] lam - e||, lam >= 0``: a zero residual is the optimality certificate of the
min-max problem (Gordan's alternative: no direction decreases every element of ``s``), so ``h``
is the least normalised l-infinity norm and the demand is infeasible exactly when ``h > 1``; a
non-zero residual ``rho`` gives ``z = rho_z / rho_t`` with ``A_s z <= -1``, along which the
search goes on and the faster elements leave ``s``. With it, PAN is exact on every attainable
demand (tested against an LP oracle); the literal variant stays selectable.
"""

from __future__ import annotations

import numpy as np

from pan_fmu.compiled import jit as _jit

#: kernel outcome codes
EXACT, SCALED, SINGULAR, STALLED, NOT_IN_RANGE, INVALID = 0, 1, 2, 3, 4, 5

#: ``h <= 1 + BOUND_TOL`` counts as within the bounds (41)
BOUND_TOL = 1e-12
#: relative tolerance of membership of ``s`` (20) and of the equal-rate consistency test
SET_TOL = 1e-10
#: ``||rho||^2`` below this certifies that ``h`` cannot decrease (the optimum is reached)
STATIONARY_TOL = 1e-14
#: relative tolerance of ``v`` being in the range of ``B_f``
RANGE_TOL = 1e-10


@_jit
def normalise(u, lo, hi, g, ub):
    """Fill ``ub`` with the bounds (16) and ``g`` with the normalised signals (18); return h (19).

    Parameters
    ----------
    u, lo, hi : ndarray, shape (m,)
        Signals and their box, ``lo < 0 < hi``.
    g, ub : ndarray, shape (m,)
        Outputs.

    Returns
    -------
    float
        ``h = max g``.
    """
    h = 0.0
    for q in range(u.shape[0]):
        ub[q] = hi[q] if u[q] >= 0.0 else lo[q]
        g[q] = u[q] / ub[q]
        h = max(h, g[q])
    return h


@_jit
def _dot(a, b):
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * b[i]
    return acc


@_jit
def least_squares(C, use, b, x):
    """Fill ``x`` with ``argmin ||sum_i x_i C[i] - b||`` over the rows ``i`` where ``use[i]``.

    Modified Gram-Schmidt (twice) on the chosen rows of ``C`` (the columns of the usual
    ``M = C^T``); a row that depends on earlier ones, or is not chosen, gets ``x_i = 0``.

    Parameters
    ----------
    C : ndarray, shape (k, p)
    use : ndarray of bool, shape (k,)
    b : ndarray, shape (p,)
    x : ndarray, shape (k,)
        Output.
    """
    k, p = C.shape
    Q = np.empty((k, p))
    R = np.zeros((k, k))
    keep = np.zeros(k, dtype=np.bool_)
    for j in range(k):
        x[j] = 0.0
        if not use[j]:
            continue
        for c in range(p):
            Q[j, c] = C[j, c]
        for _ in range(2):
            for i in range(j):
                if keep[i]:
                    proj = _dot(Q[i], Q[j])
                    R[i, j] += proj
                    for c in range(p):
                        Q[j, c] -= proj * Q[i, c]
        nrm = np.sqrt(_dot(Q[j], Q[j]))
        if nrm > 1e-12 * max(np.sqrt(_dot(C[j], C[j])), 1e-300):
            keep[j] = True
            R[j, j] = nrm
            for c in range(p):
                Q[j, c] /= nrm
    for j in range(k - 1, -1, -1):
        if keep[j]:
            acc = _dot(Q[j], b)
            for i in range(j + 1, k):
                acc -= R[j, i] * x[i]
            x[j] = acc / R[j, j]


@_jit
def _residual(C, x, b, out):
    """``out = b - sum_i x_i C[i]``."""
    for c in range(b.shape[0]):
        out[c] = b[c]
    for i in range(C.shape[0]):
        for c in range(b.shape[0]):
            out[c] -= x[i] * C[i, c]


@_jit
def nnls(C, b, max_iter):
    """Lawson-Hanson non-negative least squares: ``argmin ||sum_i x_i C[i] - b||, x >= 0``.

    Parameters
    ----------
    C : ndarray, shape (k, p)
        Rows are the columns of the usual ``M``.
    b : ndarray, shape (p,)
    max_iter : int

    Returns
    -------
    ndarray, shape (k,)
    """
    k = C.shape[0]
    x = np.zeros(k)
    sub = np.zeros(k)
    res = np.empty(b.shape[0])
    passive = np.zeros(k, dtype=np.bool_)
    it = 0
    while it < max_iter:
        _residual(C, x, b, res)
        j, best = -1, 1e-13
        for i in range(k):
            grad = _dot(C[i], res)
            if not passive[i] and grad > best:
                best, j = grad, i
        if j < 0:
            break
        passive[j] = True
        while it < max_iter:
            it += 1
            least_squares(C, passive, b, sub)
            positive = True
            for i in range(k):
                positive = positive and (sub[i] > 0.0 or not passive[i])
            if positive:
                for i in range(k):
                    x[i] = sub[i]
                break
            alpha = 1.0
            for i in range(k):
                if passive[i] and sub[i] <= 0.0:
                    alpha = min(alpha, x[i] / (x[i] - sub[i]))
            for i in range(k):
                if passive[i]:
                    x[i] += alpha * (sub[i] - x[i])
                    if x[i] <= 1e-15:
                        x[i] = 0.0
                        passive[i] = False
    return x


@_jit
def descent_direction(A, z):
    """Fill ``z`` with a ``z`` of ``A z <= -1`` from the NNLS certificate (see module doc).

    Parameters
    ----------
    A : ndarray, shape (k, r)
        Rows ``N_f,i / u_b,i`` of the elements of ``s``.
    z : ndarray, shape (r,)
        Output.

    Returns
    -------
    bool
        ``stationary``: True when no direction decreases every element of ``s`` (``h`` is
        minimal); ``z`` is then zero.
    """
    k, r = A.shape
    C = np.ones((k, r + 1))  # rows (A_i, 1): the columns of [A^T; 1^T]
    for i in range(k):
        for c in range(r):
            C[i, c] = A[i, c]
    b = np.zeros(r + 1)
    b[r] = 1.0
    lam = np.empty(k)
    least_squares(C, np.ones(k, dtype=np.bool_), b, lam)  # unique certificate at a vertex
    if np.min(lam) < 0.0:
        lam = nnls(C, b, 8 * (k + r) + 8)
    rho = np.empty(r + 1)
    _residual(C, lam, b, rho)
    stationary = rho[r] <= STATIONARY_TOL
    for c in range(r):
        z[c] = 0.0 if stationary else rho[c] / rho[r]
    return stationary


@_jit
def equal_rate_direction(A, Q, y, rem, z):
    """Fill ``z`` with the minimum-norm solution of ``A z = -1`` (equations (23), (31)).

    Gram-Schmidt (twice, for orthogonality) on the rows of ``A``: ``A = L Q`` with orthonormal
    rows ``Q``, then forward substitution for ``y`` in ``L y = -1`` and ``z = Q^T y``, which is
    ``N_fs^T (N_fs N_fs^T)^-1 U_s (...)`` of (23) without forming the inverse. A row that
    depends on earlier ones only checks consistency, so a rank-deficient but consistent ``A``
    (twin thrusters with equal columns) is solved as well.

    Parameters
    ----------
    A : ndarray, shape (k, r)
    Q : ndarray, shape (r, r)
        Workspace.
    y, rem : ndarray, shape (r,)
        Workspace.
    z : ndarray, shape (r,)
        Output.

    Returns
    -------
    bool
        Whether ``A z = -1`` holds (consistency).
    """
    k, r = A.shape
    p = 0
    consistent = True
    for i in range(k):
        for c_ in range(r):
            rem[c_] = A[i, c_]
        for _ in range(2):
            for j in range(p):
                c = _dot(rem, Q[j])
                for c_ in range(r):
                    rem[c_] -= c * Q[j, c_]
        acc = 0.0
        size = 1.0
        for j in range(p):
            term = _dot(A[i], Q[j]) * y[j]
            acc += term
            size += abs(term)
        nrm = np.sqrt(_dot(rem, rem))
        if p < r and nrm > 1e-10 * np.sqrt(_dot(A[i], A[i])):
            for c_ in range(r):
                Q[p, c_] = rem[c_] / nrm
            y[p] = (-1.0 - acc) / nrm
            p += 1
        elif abs(1.0 + acc) > 10.0 * SET_TOL * size:
            consistent = False
    for c_ in range(r):
        z[c_] = 0.0
    for j in range(p):
        for c_ in range(r):
            z[c_] += y[j] * Q[j, c_]
    return consistent


@_jit
def step_length(u, d, lo, hi, h):
    """Return the step at which an element reaches the falling maximum ``h - t``.

    For each actuator and each side of zero the crossing time of ``(u_l + t d_l) / b`` with
    ``h - t`` is (34) on the side of ``u_l`` (``b = u_b,l``) and (38) on the other side
    (``b = u-bar_b,l``, the directionality correction (36)-(37)); the step is their minimum (35),
    (39). Elements at ``h`` (in ``s``) or moving away from the line are skipped.

    Returns
    -------
    float
        ``inf`` when no element reaches the line.
    """
    t_min = np.inf
    for q in range(u.shape[0]):
        for b in (hi[q], lo[q]):
            num = h - u[q] / b
            den = 1.0 + d[q] / b
            if num > SET_TOL * h and den > 1e-12:
                t_min = min(t_min, num / den)
    return t_min


@_jit
def _matvec(M, x, out, alpha, beta):
    """``out = beta * out + alpha * M @ x`` with plain loops (faster than BLAS at these sizes)."""
    for i in range(M.shape[0]):
        acc = 0.0
        for j in range(M.shape[1]):
            acc += M[i, j] * x[j]
        out[i] = alpha * acc + (beta * out[i] if beta != 0.0 else 0.0)


def workspace_size(n: int, m: int) -> int:
    """Length of the float workspace :func:`pan_kernel` needs for ``B_f`` of shape (n, m)."""
    return 2 * n + 7 * m + 2 * m * m + 3 * m


@_jit
def search(u, N, lo, hi, literal, max_steps, work):
    """Run PAN's steps (19)-(41) on ``u`` in place; return ``(code, steps, h)``.

    Parameters
    ----------
    u : ndarray, shape (m,)
        Starts as ``u_p``; ends as the allocated signals (before (43)'s scaling).
    N : ndarray, shape (m, r)
        Orthonormal null-space basis ``N_f``.
    lo, hi : ndarray, shape (m,)
        Box, ``lo < 0 < hi``.
    literal : bool
        The paper read literally: no element leaves ``s``, at most ``m - k'`` steps.
    max_steps : int
        Cap of the shipped variant's steps (then code ``STALLED``).
    work : ndarray
        Workspace of at least ``3 m + m r + r r + 3 r`` floats.

    Returns
    -------
    code : int
        ``EXACT``, ``SCALED`` (scale by ``1/h``, (43)), ``SINGULAR`` (literal only: fallback
        (44)) or ``STALLED``.
    steps : int
    h : float
        Normalised l-infinity norm of ``u`` at the end.
    """
    m, r = N.shape
    g, ub, d = work[:m], work[m : 2 * m], work[2 * m : 3 * m]
    at = 3 * m
    A = work[at : at + m * r].reshape(m, r)
    at += m * r
    Q = work[at : at + r * r].reshape(r, r)
    at += r * r
    y, rem, z = work[at : at + r], work[at + r : at + 2 * r], work[at + 2 * r : at + 3 * r]
    h = normalise(u, lo, hi, g, ub)
    steps = 0
    cap = r if literal else max_steps
    while h > 1.0 + BOUND_TOL:
        if r == 0 or steps >= cap:
            return (SCALED if literal or r == 0 else STALLED), steps, h
        steps += 1
        k = 0
        for q in range(m):  # the set s (20) and the rows U_s^-1 N_fs of (22)
            if g[q] >= h * (1.0 - SET_TOL):
                for c in range(r):
                    A[k, c] = N[q, c] / ub[q]
                k += 1
        if not equal_rate_direction(A[:k], Q, y, rem, z):
            if literal:
                return (SCALED if k > r else SINGULAR), steps, h
            if descent_direction(A[:k], z):
                return SCALED, steps, h
        _matvec(N, z, d, 1.0, 0.0)
        t_last = h - 1.0
        t = step_length(u, d, lo, hi, h)
        if t_last <= t:
            for q in range(m):
                u[q] += t_last * d[q]
            return EXACT, steps, 1.0
        for q in range(m):
            u[q] += t * d[q]
        h = normalise(u, lo, hi, g, ub)
    return EXACT, steps, h


@_jit
def pan_kernel(v, Bf, P, N, lo, hi, literal, max_steps, u, achieved, work):
    """Allocate ``v`` with PAN in the box ``[lo, hi]``; return ``(code, steps)``.

    Works about :func:`~pan_fmu.allocation.base.box_origin` ``o`` (zero where the box holds
    it): ``u_p = o + P_f (v - B_f o)`` (11), the search, then (43) on an infeasible demand.
    ``u`` is clipped into the box (a no-op up to rounding) and is finite. On a non-finite ``v``
    the code is ``INVALID`` and ``u`` the point of the box nearest to zero; on a ``v`` outside
    the range of ``B_f`` the code is ``NOT_IN_RANGE`` and ``u`` is the clipped ``u_p``.

    Parameters
    ----------
    v : ndarray, shape (n,)
    Bf, P, N : ndarray
        ``B diag(w)``, its pseudo-inverse and orthonormal null-space basis.
    lo, hi : ndarray, shape (m,)
        Box of this call, ``lo < hi``.
    literal : bool
    max_steps : int
    u : ndarray, shape (m,)
        Output: the allocated signals.
    achieved : ndarray, shape (n,)
        Output: ``B_f u``.
    work : ndarray
        Workspace of :func:`workspace_size` floats.

    Returns
    -------
    code : int
    steps : int
    """
    n, m = Bf.shape
    code, steps = INVALID, 0
    origin, lo_o, hi_o = work[:m], work[m : 2 * m], work[2 * m : 3 * m]
    vs, res = work[3 * m : 3 * m + n], work[3 * m + n : 3 * m + 2 * n]
    for q in range(m):
        origin[q] = 0.0 if lo[q] < 0.0 < hi[q] else 0.5 * (lo[q] + hi[q])
        lo_o[q] = lo[q] - origin[q]
        hi_o[q] = hi[q] - origin[q]
        u[q] = 0.0
    finite = True
    for i in range(n):
        finite = finite and np.isfinite(v[i])
    if finite:
        for i in range(n):
            vs[i] = v[i]
        _matvec(Bf, origin, vs, -1.0, 1.0)
        _matvec(P, vs, u, 1.0, 0.0)
        _matvec(Bf, u, res, 1.0, 0.0)
        err, size = 0.0, 0.0
        for i in range(n):
            err = max(err, abs(res[i] - vs[i]))
            size = max(size, abs(vs[i]), abs(res[i]))
        if err > RANGE_TOL * size:
            code = NOT_IN_RANGE
        else:
            code, steps, h = search(u, N, lo_o, hi_o, literal, max_steps, work[3 * m + 2 * n :])
            if code == SCALED:
                for q in range(m):
                    u[q] /= h
        for q in range(m):
            u[q] += origin[q]
    for q in range(m):
        u[q] = min(max(u[q], lo[q]), hi[q]) if np.isfinite(u[q]) else min(max(0.0, lo[q]), hi[q])
    _matvec(Bf, u, achieved, 1.0, 0.0)
    return code, steps
