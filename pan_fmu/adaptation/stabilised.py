"""The default estimator of w: RLS with stabilised forgetting over a time span, projected in its
own metric, reset when its prediction error stands out of its noise.

The regression is the paper's, y = B diag(u) w (+ d), section 4, written per channel in units of
the channel's reach (:func:`~pan_fmu.adaptation.estimation.channel_scale`):
z = y / c, Phi = diag(c)^-1 B diag(u), so that every channel weighs alike whatever its unit.
The estimator keeps the information matrix R (the inverse of the covariance P) and updates, at
a call with a step of h seconds,

    lambda = exp(-h / memory),   R0 = I / p_limit
    R <- lambda R + (1 - lambda) R0 + Phi^T Phi
    theta <- argmin over the box of ||theta - theta_free||_R,
             theta_free = theta + R^-1 Phi^T (z - Phi theta)

(Kulhavy's stabilised, or regularised, exponential forgetting). Three properties follow, each
by construction and for any B, box and step:

* **The memory is in seconds.** lambda depends on h, so the estimator forgets the same past at
  10 Hz as at 1 kHz.
* **No wind-up.** Started at R = R0, R stays >= R0 (P <= p_limit I) and <= R0 + the data of the
  last few memories: along a direction the commands stop exciting, P tends to p_limit and no
  further; it never freezes either.
* **An error that cannot grow with exact data.** With y = B diag(u) w exact and w in the box,
  the error e = theta - w satisfies e_k^T R_k e_k <= e_(k-1)^T R_(k-1) e_(k-1) whatever u is
  (the allocator picks u from the estimate itself): the update is a contraction in the metric
  R, and the projection onto the box in that same metric (a small QP, :func:`project_box`)
  cannot increase the distance to a w inside the box. The paper's projection element by
  element can (:class:`~pan_fmu.adaptation.estimation.EffectivenessRLS`).

A fault is a jump of w; forgetting alone would take a few memories to learn it. The estimator
keeps the RMS of its prediction error (its noise level, in units of c) and a cumulative sum of
how far each error stands out of it, capped at ``jump_sigma`` times the RMS per call; when the sum
reaches ``jump_steps`` capped errors (three errors of 4 RMS in a row, or about 40 errors of 2
RMS), R is reset to R0 and the data after the fault take over at once. After a reset, another
waits until an error falls back within the noise or one memory has passed. The noise level
starts from the first :data:`WARMUP_SAMPLES` informative calls and has a floor of
:data:`NOISE_FLOOR` of each channel's reach, the level of exact data.

Directions no command excites are not identified: the estimate keeps its value along them. That
is the case of actuators with equal columns of B diag(u) driven alike (twin thrusters under a
pseudo-inverse), which the null-space excitation (:class:`~pan_fmu.adaptation.estimation.
NullSpaceExcitation`) tells apart.

Examples
--------
>>> B = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]])
>>> rls = StabilisedRLS(B, bounds=(-1.0, 1.0))
>>> rng = np.random.default_rng(0)
>>> for _ in range(20):
...     u = rng.uniform(-1.0, 1.0, 3)
...     w_hat = rls.update(u, B @ (np.array([1.0, 0.5, 0.0]) * u), h=0.01)
>>> np.round(w_hat, 3).tolist()
[1.0, 0.5, 0.0]
"""

from __future__ import annotations

import numpy as np

from pan_fmu.adaptation.estimation import RLSSettings, channel_scale
from pan_fmu.blocks import all_finite
from pan_fmu.compiled import jit, matmul, matvec, solve
from pan_fmu.plants.faults import check_effectiveness
from pan_fmu.plants.vessel import rotation

__all__ = ["StabilisedRLS", "stabilised_step", "project_box", "NOISE_FLOOR", "WARMUP_SAMPLES"]

#: floor of the prediction error's RMS, a fraction of each channel's reach: exact data
NOISE_FLOOR = 1e-6
#: informative calls from which the noise level starts, before the first jump test
WARMUP_SAMPLES = 10
#: the cumulative sum of the jump test grows by (error / RMS)^2 less this at every call
CUSUM_REFERENCE = 2.0
#: indices into the estimator's statistics array
_NOISE, _CUSUM, _SAMPLES, _SINCE, _ARMED = range(5)


@jit
def project_box(a: np.ndarray, R: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``argmin ||x - a||_R`` over ``lo <= x <= hi`` (R symmetric positive definite).

    A primal active-set method: the elements out of the box are fixed at their bounds, the
    others solved for; an element fixed at a bound is freed again when the gradient says the
    minimum lies inside. Exact in a few iterations for the sizes of an allocator (m <= 20 or
    so); after ``3 m + 3`` iterations (never seen) the clip of its last iterate. Unbounded
    elements have ``lo = -inf``, ``hi = inf``.

    Examples
    --------
    >>> R = np.array([[2.0, 1.0], [1.0, 2.0]])
    >>> project_box(np.array([1.5, 0.5]), R, np.zeros(2), np.ones(2)).tolist()
    [1.0, 0.75]
    """
    x = np.minimum(np.maximum(a, lo), hi)
    m = a.size
    fixed = (a < lo) | (a > hi)
    if not fixed.any():
        return x
    for _ in range(3 * m + 3):
        free = np.flatnonzero(~fixed)
        held = np.flatnonzero(fixed)
        if free.size:
            R_ff = np.empty((free.size, free.size))
            rhs = np.zeros((free.size, 1))
            for i in range(free.size):
                for j in range(free.size):
                    R_ff[i, j] = R[free[i], free[j]]
                for j in range(held.size):
                    rhs[i, 0] += R[free[i], held[j]] * (x[held[j]] - a[held[j]])
            step = solve(R_ff, rhs)
            for i in range(free.size):
                x[free[i]] = a[free[i]] - step[i, 0]
        out = ~fixed & ((x < lo) | (x > hi))
        if out.any():
            x = np.where(out, np.minimum(np.maximum(x, lo), hi), x)
            fixed = fixed | out
            continue
        gradient = matvec(R, x - a)
        worst, release = 0.0, -1
        for j in range(m):
            wrong = (x[j] <= lo[j] and gradient[j] < 0.0) or (x[j] >= hi[j] and gradient[j] > 0.0)
            if fixed[j] and wrong and abs(gradient[j]) > worst:
                worst, release = abs(gradient[j]), j
        if release < 0:
            return x
        fixed[release] = False
    return np.minimum(np.maximum(x, lo), hi)


@jit
def stabilised_step(theta, R, Bn, B, u, z, h, memory, r0, lo, hi, stats, jump_sigma, jump_steps,
                    min_regressor):
    """One update of :class:`StabilisedRLS`: ``(theta, R, reset)``; ``stats`` in place.

    ``Bn`` is the scaled B, ``z`` the scaled y; ``stats`` the noise level, the cumulative sum,
    the informative calls, the time since the last reset and whether a reset is armed. A u with
    ``||B diag(u)||_F <= min_regressor``, or a y whose prediction error overflows, changes
    nothing. Compiled with the kernels
    (:mod:`pan_fmu.compiled`).
    """
    drive = (B * u).ravel()
    if np.sqrt(drive.dot(drive)) <= min_regressor:
        return theta, R, False
    n = Bn.shape[0]
    phi = Bn * u
    error = z - matvec(phi, theta)
    q = error.dot(error) / n
    if not np.isfinite(q):  # a y beyond any force the actuators make: not a measurement
        return theta, R, False
    forget = np.exp(-h / memory)
    stats[_SAMPLES] += 1.0
    stats[_SINCE] += h
    if stats[_SAMPLES] <= WARMUP_SAMPLES:
        stats[_NOISE] = q if stats[_SAMPLES] == 1.0 else forget * stats[_NOISE] + (1.0 - forget) * q
    else:
        variance = stats[_NOISE] + NOISE_FLOOR * NOISE_FLOOR
        cap = jump_sigma * jump_sigma
        stats[_CUSUM] = max(0.0, stats[_CUSUM] + min(q / variance, cap) - CUSUM_REFERENCE)
        stats[_NOISE] = forget * stats[_NOISE] + (1.0 - forget) * min(q, cap * variance)
        if stats[_CUSUM] == 0.0:
            stats[_ARMED] = 1.0
    if stats[_SINCE] >= memory:
        stats[_ARMED] = 1.0
    size = theta.size
    reset = (jump_steps > 0 and stats[_ARMED] == 1.0
             and stats[_CUSUM] >= jump_steps * (jump_sigma * jump_sigma - CUSUM_REFERENCE))
    if reset:
        R = r0 * np.eye(size)
        stats[_CUSUM] = 0.0
        stats[_ARMED] = 0.0
        stats[_SINCE] = 0.0
    R = forget * R + matmul(phi.T, phi)
    for i in range(size):
        R[i, i] += (1.0 - forget) * r0
    R = 0.5 * (R + R.T)
    free = theta + solve(R, matmul(phi.T, error.reshape(n, 1)))[:, 0]
    return project_box(free, R, lo, hi), R, reset


class StabilisedRLS:
    """RLS of w with stabilised forgetting over ``memory`` seconds (see the module docstring):
    the default estimator, ``RLSSettings(estimator="stabilised")``.

    With ``estimate_bias`` y carries a slowly varying force d the actuators do not make,
    y = B diag(u) w + d (the vessel's current): w is then learnt from the *changes* of y and u
    between calls, y_k - y_(k-1) = B diag(u_k - u_(k-1)) w + (d_k - d_(k-1)), in which d all but
    cancels, so d cannot be traded against w when the commands are as slow as d; d itself is
    the mean of y - B diag(u) w_hat over the memory (in the earth frame of a planar vehicle with
    ``bias_frame = "earth"``, turned by the heading psi). The guarantees of the module docstring
    hold for the changes as they do for y.

    Parameters
    ----------
    B : array_like (n, m)
        Nominal control matrix.
    settings : RLSSettings, optional
        Its ``memory``, ``p_limit``, ``jump_sigma``, ``jump_steps``, ``min_regressor``,
        ``estimate_bias`` and ``bias_frame``.
    w0 : array_like (m,), optional
        Initial estimate in [0, 1]; default all ones (healthy).
    bounds : (array_like, array_like), optional
        (umin, umax) of the actuators, for the channels' scale; default +-1.

    Attributes
    ----------
    theta : ndarray (m,)
        The estimate of w.
    R : ndarray (m, m)
        Its information matrix (the inverse of P).
    resets : int
        Covariance resets so far.
    """

    def __init__(self, B, settings: RLSSettings | None = None, w0=None, bounds=None):
        B = np.array(B, dtype=float)
        if B.ndim != 2 or not np.all(np.isfinite(B)) or not np.any(B):
            raise ValueError(f"B must be a finite, nonzero 2-D array, got shape {B.shape}")
        self.B = B
        self.n, self.m = B.shape
        self.settings = RLSSettings() if settings is None else settings
        s = self.settings
        umin, umax = (-1.0, 1.0) if bounds is None else bounds
        self.scale = channel_scale(B, umin, umax)
        self._Bn = B / self.scale[:, None]
        self.differenced = bool(s.estimate_bias)
        self.earth = s.bias_frame == "earth"
        if self.earth and (self.n != 3 or not self.differenced):
            raise ValueError(f"bias_frame 'earth' needs y = (surge, sway, yaw), n = 3, and a bias "
                             f"(estimate_bias); got n = {self.n}, estimate_bias {s.estimate_bias}")
        self._turn = np.eye(self.n)  # J(psi)^T at the last heading: body from the bias frame
        self.theta = (np.ones(self.m) if w0 is None
                      else check_effectiveness("w0", w0, self.m).astype(float))
        self._r0 = 1.0 / s.p_limit
        self.R = self._r0 * np.eye(self.m)
        self.stats = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
        self.resets = 0
        self._no_positions = np.zeros(self.m)
        self._no_positions.flags.writeable = False
        self._lo, self._hi = np.zeros(self.m), np.ones(self.m)
        #: the last call's scaled y and command, for the changes (NaN: none yet, or a gap)
        self._last_z, self._last_u = np.full(self.n, np.nan), np.zeros(self.m)
        self._bias_state = np.zeros(self.n)  # d, or d_e in the earth frame, units of y

    @property
    def w(self) -> np.ndarray:
        """The effectiveness estimate w_hat (m,), in [0, 1]."""
        return self.theta.copy()

    @property
    def P(self) -> np.ndarray:
        """The covariance, the inverse of :attr:`R`."""
        return np.linalg.inv(self.R)

    @property
    def positions(self) -> np.ndarray:
        """Positions of stuck actuators (m,): zeros (read-only), this model has none."""
        return self._no_positions

    @property
    def bias_state(self) -> np.ndarray:
        """The estimated slow force (n,), units of y: d, or d_e in the earth frame (zero
        without ``estimate_bias``)."""
        return self._bias_state.copy()

    @property
    def to_body(self) -> np.ndarray:
        """The rotation (n, n) from the bias frame into that of y at the last heading."""
        return self._turn.copy()

    @property
    def bias(self) -> np.ndarray:
        """The estimate of d (n,), the force in y at the last heading, units of y."""
        return self._turn @ self._bias_state if self.earth else self.bias_state

    def predict(self, u) -> np.ndarray:
        """The force (n,) the estimate expects from the command u: B diag(u) w_hat + d_hat."""
        return self.B @ (np.asarray(u, dtype=float) * self.theta) + self.bias

    def reset_covariance(self) -> None:
        """Reset P to p_limit I (the estimate is kept)."""
        self.R = self._r0 * np.eye(self.m)
        self.stats[_CUSUM] = 0.0
        self.resets += 1

    def update(self, u, y, psi: float | None = None, h: float = 1.0) -> np.ndarray:
        """Take one measurement y of the force produced by u over a step of h seconds; return
        the new estimate of w.

        ``psi`` is the heading (rad) y was measured at, needed in the earth frame. A non-finite
        ``u``, ``y`` or ``psi``, or a u with ||B diag(u)|| <= ``min_regressor`` (of the change of
        u with ``estimate_bias``), is skipped (the estimate is kept). The arithmetic is
        :func:`stabilised_step`.
        """
        u = np.ascontiguousarray(u, dtype=float).reshape(self.m)
        y = np.ascontiguousarray(y, dtype=float).reshape(self.n)
        z = y / self.scale
        if not (all_finite(u) and all_finite(z)):
            self._last_z[:] = np.nan
            return self.w
        if self.earth:
            if psi is None:
                raise ValueError("psi: the heading is needed with bias_frame 'earth'")
            if not np.isfinite(psi):
                self._last_z[:] = np.nan
                return self.w
            self._turn = rotation(float(psi)).T
        if self.differenced:
            change_u, change_z = u - self._last_u, z - self._last_z
            self._last_u, self._last_z = u, z
            if not all_finite(change_z):
                return self.w
            self._learn(change_u, change_z, h)
            self._follow_bias(u, y, h)
        else:
            self._learn(u, z, h)
        return self.w

    def _learn(self, u: np.ndarray, z: np.ndarray, h: float) -> None:
        s = self.settings
        self.theta, self.R, reset = stabilised_step(
            self.theta, self.R, self._Bn, self.B, u, z, float(h),
            float(s.memory), self._r0, self._lo, self._hi, self.stats, float(s.jump_sigma),
            int(s.jump_steps), float(s.min_regressor))
        self.resets += reset

    def _follow_bias(self, u: np.ndarray, y: np.ndarray, h: float) -> None:
        """d <- the mean over the memory of y - B diag(u) w_hat (in the bias frame)."""
        forget = np.exp(-h / self.settings.memory)
        residual = self._turn.T @ (y - self.B @ (u * self.theta))
        self._bias_state = forget * self._bias_state + (1.0 - forget) * residual
