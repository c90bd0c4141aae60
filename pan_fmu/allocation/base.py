"""The allocator interface: argument checks, rate limits, the per-w factorisation cache, results.

Every strategy solves the same problem: given the control matrix ``B`` (n x m), the actuators'
box ``umin <= u <= umax`` and the effectiveness estimate ``w`` (the diagonal of ``W`` in equation
(6) of Tohidi et al. 2016), find ``u`` with ``B diag(w) u = v`` (equation (8)). A strategy only
implements :meth:`Allocator._solve`; this base class checks the arguments once, at construction,
turns NaN or Inf demands into a safe answer, narrows the box by the rate limits, caches the
factorisation of ``B_f = B diag(w)`` per ``w`` and builds the :class:`AllocationResult`.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import NamedTuple

import numpy as np

from pan_fmu.blocks import all_finite
from pan_fmu.compiled import jit, matmul, matvec, svd

#: status name -> the Integer an FMU reports
STATUS_CODES: dict[str, int] = {"exact": 0, "scaled": 1, "fallback": 2, "invalid-input": 3}

#: relative tolerance of "exact": ``||B_f u - v||_inf <= EXACT_RTOL * ||v||_inf``
EXACT_RTOL = 1e-9

#: relative singular-value threshold that decides the numerical rank of ``B_f``
RANK_RTOL = 1e-10


class AllocationResult(NamedTuple):
    """What one call of :meth:`Allocator.allocate` returns.

    Attributes
    ----------
    u : ndarray, shape (m,)
        Actuator commands, always finite and within the box of this call.
    status : str
        ``"exact"`` (``achieved == v``), ``"scaled"`` (``v`` unattainable; ``achieved`` is ``v``
        scaled down, direction kept), ``"fallback"`` (``v`` unattainable or the method gave up;
        ``achieved`` is a best effort in another direction) or ``"invalid-input"`` (NaN or Inf
        in ``v`` or ``w``; ``u`` is the point of the box nearest to zero: no effort, or with
        rate limits the fastest move towards it).
    achieved : ndarray, shape (n,)
        ``B diag(w) u``, the virtual control this ``u`` produces if ``w`` is right.
    iterations : int
        Steps of the method's search (PAN steps, RPI redistributions, solver iterations).
    """

    u: np.ndarray
    status: str
    achieved: np.ndarray
    iterations: int

    @property
    def status_code(self) -> int:
        """The status as the Integer of :data:`STATUS_CODES`."""
        return STATUS_CODES[self.status]


class Factorisation(NamedTuple):
    """SVD-based factors of ``B_f = B diag(w)``, computed once per ``w``.

    Attributes
    ----------
    Bf : ndarray, shape (n, m)
        ``B diag(w)``.
    pinv : ndarray, shape (m, n)
        Moore-Penrose pseudo-inverse ``P_f`` of ``B_f`` (equation (11), rank-safe).
    null : ndarray, shape (m, m - rank)
        Orthonormal basis ``N_f`` of the null space of ``B_f`` (equation (14)); orthonormal
        columns are the optimal choice of Lemma 2 and Remark 1 of the paper.
    rank : int
        Numerical rank ``k'`` of ``B_f`` (equation (9)).
    """

    Bf: np.ndarray
    pinv: np.ndarray
    null: np.ndarray
    rank: int


def factorise(B: np.ndarray, w: np.ndarray) -> Factorisation:
    """Return the :class:`Factorisation` of ``B diag(w)`` from one full SVD.

    Parameters
    ----------
    B : ndarray, shape (n, m)
        Control matrix.
    w : ndarray, shape (m,)
        Effectiveness, finite.

    Returns
    -------
    Factorisation

    Examples
    --------
    >>> f = factorise(np.array([[1.0, 1.0, 1.0]]), np.array([1.0, 1.0, 0.0]))
    >>> f.rank, f.null.shape
    (1, (3, 2))
    """
    return Factorisation(*svd_factors(B, w))


@jit
def svd_factors(B, w):
    """``(B diag(w), pinv, null, rank)`` from one full SVD (compiled with the kernels)."""
    Bf = B * w
    U, S, Vt = svd(Bf)
    tol = np.inf
    if S.size > 0 and S[0] > 0.0:
        tol = RANK_RTOL * S[0]
    rank = np.count_nonzero(S > tol)
    pinv = matmul(Vt[:rank].T / S[:rank], np.ascontiguousarray(U[:, :rank].T))
    null = np.ascontiguousarray(Vt[rank:].T)
    return Bf, pinv, null, int(rank)


def box_origin(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Return the point the normalised methods measure ``u`` from.

    The paper's normalisation (16)-(18) needs ``u^- < 0 < u^+``. Where a box excludes zero or
    has it on its edge (a one-sided actuator, or a rate-limited step), the search works about the
    box centre of that actuator instead; elsewhere about zero, as in the paper.

    Parameters
    ----------
    lo, hi : ndarray, shape (m,)
        The box of this call, ``lo < hi``.

    Returns
    -------
    ndarray, shape (m,)
    """
    return np.where((lo < 0.0) & (hi > 0.0), 0.0, 0.5 * (lo + hi))


def _vector(value, size: int, name: str) -> np.ndarray:
    """Return ``value`` as a finite float vector of ``size``; a scalar is broadcast."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or Inf)")
    return arr


def check_problem(B, umin, umax) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Check and convert the allocation problem's data.

    Parameters
    ----------
    B : array_like, shape (n, m)
        Control matrix, finite.
    umin, umax : array_like, shape (m,) or scalar
        Actuator bounds, finite, ``umin < umax``. Bounds that exclude zero are supported.

    Returns
    -------
    B, umin, umax : ndarray
        Float copies.

    Raises
    ------
    ValueError
        Naming the offending argument.
    """
    B = np.array(B, dtype=float, order="C")
    if B.ndim != 2 or B.shape[0] < 1 or B.shape[1] < 1:
        raise ValueError(f"B must be a 2-D array of shape (n, m), got shape {B.shape}")
    if not np.all(np.isfinite(B)):
        raise ValueError("B must be finite (no NaN or Inf)")
    m = B.shape[1]
    umin = _vector(umin, m, "umin").copy()
    umax = _vector(umax, m, "umax").copy()
    bad = np.flatnonzero(umin >= umax)
    if bad.size:
        raise ValueError(f"umin must be < umax, violated for actuator(s) {(bad + 1).tolist()}")
    return B, umin, umax


class Allocator:
    """Base class of every allocation strategy.

    Parameters
    ----------
    B : array_like, shape (n, m)
        Control matrix.
    umin, umax : array_like, shape (m,) or scalar
        Actuator bounds, ``umin < umax``; a box that excludes zero is supported.
    rate_min, rate_max : array_like, shape (m,) or scalar, optional
        Rate limits (units of u per second), ``rate_min < 0 < rate_max``; ``rate_min`` defaults
        to ``-rate_max``. With them, each call narrows the box to
        ``[max(umin, u_prev + rate_min dt), min(umax, u_prev + rate_max dt)]`` where ``u_prev``
        is the previous call's ``u`` (as QCAT's ``qp_sim`` does).
    dt : float, optional
        Time between calls, required with rate limits.
    u0 : array_like, shape (m,), optional
        ``u_prev`` before the first call; default the point of the box nearest to zero.
    cache_size : int, optional
        How many factorisations (one per distinct ``w``, least recently used dropped first)
        are kept; default 8.

    Notes
    -----
    An allocator remembers the last ``u`` (``u_prev``, for the rate limits; :meth:`reset`
    forgets it) and reuses work arrays: one instance serves one control loop, not several
    threads at once. Instances pickle with their state.
    """

    #: registry name of the strategy
    name = ""

    def __init__(
        self,
        B,
        umin,
        umax,
        *,
        rate_min=None,
        rate_max=None,
        dt: float | None = None,
        u0=None,
        cache_size: int = 8,
    ) -> None:
        self.B, self.umin, self.umax = check_problem(B, umin, umax)
        self.n, self.m = self.B.shape
        self._rates = self._check_rates(rate_min, rate_max, dt)
        self.dt = None if self._rates is None else float(dt)
        if int(cache_size) < 1:
            raise ValueError(f"cache_size must be >= 1, got {cache_size}")
        self.cache_size = int(cache_size)
        self._cache: OrderedDict[bytes, Factorisation] = OrderedDict()
        self._ones = np.ones(self.m)
        self._origin0 = box_origin(self.umin, self.umax)
        self._last_fac = self._factor(self._ones)
        self.reset(u0)

    def _check_rates(self, rate_min, rate_max, dt):
        if rate_max is None:
            if rate_min is not None:
                raise ValueError("rate_min needs rate_max")
            return None
        rate_max = _vector(rate_max, self.m, "rate_max")
        rate_min = -rate_max if rate_min is None else _vector(rate_min, self.m, "rate_min")
        if np.any(rate_max <= 0.0):
            raise ValueError("rate_max must be > 0")
        if np.any(rate_min >= 0.0):
            raise ValueError("rate_min must be < 0")
        if dt is None or not np.isfinite(dt) or dt <= 0.0:
            raise ValueError(f"dt must be a finite number > 0 with rate limits, got {dt}")
        return rate_min, rate_max

    def reset(self, u0=None) -> None:
        """Forget the previous ``u`` (rate limits start again from ``u0``).

        Parameters
        ----------
        u0 : array_like, shape (m,), optional
            Default: the point of ``[umin, umax]`` nearest to zero.
        """
        hold = np.clip(0.0, self.umin, self.umax)
        if u0 is not None:
            hold = np.clip(_vector(u0, self.m, "u0"), self.umin, self.umax)
        self.u_prev = hold

    # ----------------------------------------------------------------------------- factors
    def factorisation(self, w=None) -> Factorisation:
        """Return the cached :class:`Factorisation` of ``B diag(w)``.

        The closed loop can use ``factorisation(w).null`` as a cheap null-space basis of
        ``B diag(w)`` (for the persistent excitation of the estimator): it is the same object
        the allocator uses, computed once per distinct ``w``.

        Parameters
        ----------
        w : array_like, shape (m,), optional
            Effectiveness; default all ones.

        Returns
        -------
        Factorisation
        """
        return self._factor(self._ones if w is None else _vector(w, self.m, "w"))

    @property
    def last_factorisation(self) -> Factorisation:
        """The factorisation the last :meth:`allocate` call used (of ``w = 1`` before the first).

        After a call with a finite ``w`` it is ``factorisation(w)``, the same object, without
        looking it up again; after a call with a NaN or Inf ``w`` it is the previous one.
        """
        return self._last_fac

    def null_space(self, w=None) -> np.ndarray:
        """Return an orthonormal basis (m, m - rank) of the null space of ``B diag(w)``."""
        return self.factorisation(w).null

    def _factor(self, w: np.ndarray) -> Factorisation | None:
        """Return the factorisation for ``w`` (cached), or None if ``w`` is not finite."""
        key = w.tobytes()
        fac = self._cached(key)
        if fac is not None:
            return fac
        if not all_finite(w):
            return None
        return self._remember(key, factorise(self.B, w))

    def _factorised(self, w: np.ndarray, factors: tuple) -> Factorisation:
        """The factorisation of the finite ``w`` as :meth:`_factor` gives it, ``factors`` (the
        result of :func:`svd_factors` for this ``w``, computed by the caller) where the cache
        has none."""
        key = w.tobytes()
        fac = self._cached(key)
        return self._remember(key, Factorisation(*factors)) if fac is None else fac

    def _cached(self, key: bytes) -> Factorisation | None:
        """The cached factorisation under ``key`` (now the most recently used), or None."""
        fac = self._cache.get(key)
        if fac is not None:
            self._cache.move_to_end(key)  # least recently used goes first
        return fac

    def _remember(self, key: bytes, fac: Factorisation) -> Factorisation:
        """Cache ``fac`` under ``key``, dropping the least recently used beyond the size."""
        self._cache[key] = fac
        if len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return fac

    # ----------------------------------------------------------------------------- the call
    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the box ``(lo, hi)`` of the next call (the bounds narrowed by rate limits)."""
        if self._rates is None:
            return self.umin, self.umax
        rate_min, rate_max = self._rates
        lo = np.maximum(self.umin, self.u_prev + rate_min * self.dt)
        hi = np.minimum(self.umax, self.u_prev + rate_max * self.dt)
        return lo, hi

    def origin(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Return :func:`box_origin` of the box (precomputed for the box without rate limits)."""
        return self._origin0 if lo is self.umin and hi is self.umax else box_origin(lo, hi)

    def allocate(self, v, w=None) -> AllocationResult:
        """Allocate the virtual control ``v`` to the actuators.

        Parameters
        ----------
        v : array_like, shape (n,)
            Demanded virtual control (a scalar is accepted when n = 1).
        w : array_like, shape (m,), optional
            Effectiveness estimate, the diagonal of ``W``; default all ones.

        Returns
        -------
        AllocationResult

        Raises
        ------
        ValueError
            If ``v`` or ``w`` has the wrong shape (a programming error). NaN or Inf values are
            not errors: they give ``status="invalid-input"`` and the safe ``u`` nearest to zero.
        """
        v = self._runtime_vector(v, self.n, "v")
        w = self._ones if w is None else self._runtime_vector(w, self.m, "w")
        lo, hi = self.box()
        fac = self._factor(w)
        if fac is None:
            u, achieved, status, iterations = self._invalid(self._last_fac, lo, hi)
        else:
            self._last_fac = fac
            u, status, iterations = self._solve_in_box(v, w, fac, lo, hi)
            u, achieved, status = verified(u, status, fac.Bf, lo, hi, v)
        self.u_prev = u
        return AllocationResult(u, status, achieved, iterations)

    def _solve_in_box(self, v, w, fac: Factorisation, lo, hi) -> tuple[np.ndarray, str, int]:
        """The strategy's ``(u, status, iterations)``; actuators the box holds at one point.

        A rate limit can narrow an actuator's box to the single point ``u_prev`` (the
        normalisation (16)-(18) would divide by its zero width). Such actuators are given to the
        strategy as lost (``w_j = 0``, their effect ``B_f,j u_prev,j`` taken off ``v``) in a box
        around that point, and put back at it: the statuses stay those of the whole problem
        (the effect about the box origin is the same).
        """
        if lo is self.umin and hi is self.umax:  # no rate limit: umin < umax, nothing fixed
            return self._solve_safe(v, fac, lo, hi)
        fixed = lo >= hi
        if not fixed.any():
            return self._solve_safe(v, fac, lo, hi)
        pad = np.where(fixed, np.maximum(1.0, np.abs(lo)), 0.0)
        free = self._factor(np.where(fixed, 0.0, w))
        rest = v - fac.Bf[:, fixed] @ lo[fixed]
        u, status, iterations = self._solve_safe(rest, free, lo - pad, hi + pad)
        return np.where(fixed, lo, u), status, iterations

    @staticmethod
    def _runtime_vector(value, size: int, name: str) -> np.ndarray:
        arr = np.ascontiguousarray(value, dtype=float)
        if arr.shape != (size,):
            if arr.size != size:
                raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
            arr = arr.reshape(size)
        return arr

    @staticmethod
    def _invalid(fac: Factorisation, lo, hi):
        """The answer to a NaN or Inf input: the point of the box nearest to zero."""
        u = np.clip(0.0, lo, hi)
        return u, fac.Bf @ u, "invalid-input", 0

    def _solve_safe(self, v, fac: Factorisation, lo, hi) -> tuple[np.ndarray, str, int]:
        """Return the strategy's ``(u, status, iterations)``; NaN or Inf in ``v`` is answered
        without it (``"invalid-input"``, the point of the box nearest to zero).

        :meth:`allocate` then checks the answer (:func:`verified`): ``u`` clipped into the box,
        the status earned by the residual. A strategy may override this (PAN runs its kernel).
        """
        if not np.isfinite(v).all():
            return np.clip(0.0, lo, hi), "invalid-input", 0
        u, status, iterations = self._solve(v, fac, lo, hi)
        return u, status or "fallback", int(iterations)

    def _solve(
        self, v: np.ndarray, fac: Factorisation, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, str | None, int]:
        """Return ``(u, status, iterations)`` for a finite demand ``v`` in the box ``[lo, hi]``.

        ``status`` None: ``"exact"`` if ``u`` (clipped) achieves ``v``, else ``"fallback"``;
        a claimed status is checked too (:func:`verified`).
        """
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n={self.n}, m={self.m})"


def exact_status(v: np.ndarray, achieved: np.ndarray, otherwise: str = "fallback") -> str:
    """Return ``"exact"`` if ``achieved`` equals ``v`` to :data:`EXACT_RTOL`, else ``otherwise``.

    The tolerance is relative to ``||v||_inf``; ``v = 0`` is exact only when achieved exactly.
    """
    if not v.size:
        return "exact"
    # in Python floats: for the few elements of v, faster than four NumPy calls, the same value
    demanded = v.tolist()
    errors = [abs(a - d) for a, d in zip(achieved.tolist(), demanded, strict=True)]
    if math.isnan(sum(errors)):  # Python's max does not propagate NaN; the sum does
        return otherwise
    return "exact" if max(errors) <= EXACT_RTOL * max([abs(d) for d in demanded]) else otherwise


def is_scaled_down(v: np.ndarray, achieved: np.ndarray, effect: np.ndarray) -> bool:
    """True if ``achieved - effect = a (v - effect)`` with ``0 <= a < 1`` to :data:`EXACT_RTOL`.

    ``effect = B_f o`` is the virtual control of the box origin ``o`` (:func:`box_origin`): the
    direction a scaled answer keeps is that of ``v`` about it, (42)-(43).

    Examples
    --------
    >>> is_scaled_down(np.array([2.0, 4.0]), np.array([1.0, 2.0]), np.zeros(2))
    True
    >>> is_scaled_down(np.array([2.0, 4.0]), np.array([1.0, 2.5]), np.zeros(2))
    False
    """
    d, a = v - effect, achieved - effect
    size = np.max(np.abs(d), initial=0.0)
    if not size > 0.0 or not np.isfinite(size):
        return False
    d, a = d / size, a / size  # no overflow in the products below
    alpha = float(a @ d / (d @ d))
    return bool(0.0 <= alpha < 1.0 and np.max(np.abs(a - alpha * d)) <= EXACT_RTOL)


@jit
def is_exact(v: np.ndarray, achieved: np.ndarray) -> bool:
    """Whether ``achieved`` equals ``v`` as :func:`exact_status` judges it (compiled with the
    kernels)."""
    errors = np.abs(achieved - v)
    return not np.isnan(errors.sum()) and errors.max() <= EXACT_RTOL * np.abs(v).max()


@jit
def clipped_answer(u, Bf, lo, hi, v):
    """``u`` put into the box and its residual judged: ``(u, achieved, finite, exact)``.

    A NaN or Inf in ``u`` (``finite`` False) gives the point of the box nearest to zero; ``u``
    is clipped into ``[lo, hi]`` exactly; ``achieved = Bf u``; ``exact`` as
    :func:`exact_status`. Compiled with the kernels (:mod:`pan_fmu.compiled`).
    """
    finite = np.isfinite(u).all()
    u = np.minimum(np.maximum(u if finite else np.zeros_like(u), lo), hi)
    achieved = matvec(Bf, u)
    return u, achieved, finite, is_exact(v, achieved)


def verified(u: np.ndarray, status: str, Bf: np.ndarray, lo: np.ndarray, hi: np.ndarray,
             v: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
    """Return ``(u, achieved, status)`` with ``u`` in the box and the status it has earned.

    Whatever a strategy answered: a NaN or Inf ``u`` becomes the point of the box nearest to
    zero; ``u`` is clipped into ``[lo, hi]`` (exactly: no rounding may leave a bound);
    ``achieved = B_f u``; the status is then ``"exact"`` when the residual says so
    (:func:`exact_status`), ``"scaled"`` only if claimed and :func:`is_scaled_down` holds, and
    ``"fallback"`` otherwise; ``"invalid-input"`` is kept.

    Examples
    --------
    >>> Bf = np.array([[1.0, 1.0]])
    >>> verified(np.array([0.0, 0.0]), "scaled", Bf, -np.ones(2), np.ones(2), np.zeros(1))
    (array([0., 0.]), array([0.]), 'exact')
    >>> verified(np.array([1.0, 2.0]), "exact", Bf, -np.ones(2), np.ones(2), np.array([3.0]))[2]
    'fallback'
    """
    u, achieved, finite, exact = clipped_answer(np.ascontiguousarray(u, dtype=float), Bf, lo, hi, v)
    return u, achieved, earned_status(status, finite, exact, v, achieved, Bf, lo, hi)


def earned_status(status: str, finite: bool, exact: bool, v: np.ndarray, achieved: np.ndarray,
                  Bf: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> str:
    """The status of :func:`verified`, from the claimed ``status`` and what
    :func:`clipped_answer` found (``finite``, ``exact``, ``achieved``)."""
    if status == "invalid-input":
        return status
    if exact:
        return "exact"
    if finite and status == "scaled" and is_scaled_down(v, achieved, Bf @ box_origin(lo, hi)):
        return "scaled"
    return "fallback"
