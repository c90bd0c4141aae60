"""On-line estimation of actuator effectiveness: the settings, the paper's RLS of w, and the
null-space excitation.

The paper (section 4) identifies the effectiveness W = diag(w) of (6) by recursive least squares.
The measurement is the generalised force achieved over the last step, y = B diag(u) w (+ noise),
recovered from the plant's measurements by an observer with the nominal model. So the regression
is linear in w with the n x m regressor Phi = B diag(u).

:class:`RLSSettings` names the estimator and holds its tuning. The default estimator,
``"stabilised"`` (:mod:`pan_fmu.adaptation.stabilised`), is built to need no tuning on any
vehicle. :class:`EffectivenessRLS` is the paper's RLS as our scenarios of the paper run it
(``estimator = "paper"``):

    S = lambda I + Phi P Phi^T,   K = P Phi^T S^-1
    w <- Pi_[0,1](w + K (y - Phi w)),   P <- (P - K Phi P) / lambda

with forgetting lambda per call, the eigenvalues of P clipped to ``[p_min, p_max]`` (no
covariance wind-up when u carries no information; never a frozen estimator), the projection Pi
onto [0, 1] element by element, and a covariance reset to ``p0`` when the prediction error
stays above ``jump_threshold`` for ``jump_steps`` updates (a fault is a jump of w), the test
being relative to ||y|| plus a floor at the noise level. Its two weak points on other vehicles
are what the stabilised estimator removes: lambda per call makes the memory depend on the step,
and the projection element by element is not a projection in the metric P^-1 of the update, so
with a P far from diagonal an estimate at a bound (w = 1, a healthy actuator) can amplify its
rounding errors from one call to the next (seen on an X-octocopter: from 1e-17 to 1 in 4 s).

Actuators with equal columns of B diag(u) (the scalar plant's three, the vessel's twins 1-2 and
3-4, driven alike by the allocator) cannot be told apart from y. :class:`NullSpaceExcitation`
adds a small deterministic multi-sine to u along the null space of B diag(w_hat): if w_hat is
right it changes nothing in the achieved force, if it is wrong it shows in y. This is the
paper's "increasing the persistent excitation (PE) degree of signals" (Figures 10-11).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from pan_fmu.blocks import all_finite, as_positive, as_scalar, as_vector
from pan_fmu.compiled import eigh, jit, matmul, matvec, solve
from pan_fmu.plants.faults import check_effectiveness
from pan_fmu.plants.vessel import rotation

__all__ = ["ESTIMATORS", "BIAS_FRAMES", "RLSSettings", "EffectivenessRLS",
           "NullSpaceExcitation", "channel_scale", "max_step_in_box", "not_read_by"]

#: the estimators :class:`RLSSettings` can select: the default, RLS of w with forgetting over a
#: time span and stabilised covariance (:class:`pan_fmu.adaptation.stabilised.StabilisedRLS`);
#: the paper's RLS of w (and d), forgetting per call (:class:`EffectivenessRLS`); and the paper's
#: RLS that also identifies stuck actuators (:class:`pan_fmu.adaptation.stuck.StuckActuatorRLS`)
ESTIMATORS = ("stabilised", "paper", "stuck")
#: the frames :class:`RLSSettings` can model the bias d in: the paper's, d a force in the frame
#: of y (body-fixed on the vessel); or d = R(psi)^T d_e, d_e fixed in the earth frame
BIAS_FRAMES = ("body", "earth")
#: the settings only the stabilised estimator reads, and those only the paper's RLS (and the
#: stuck estimator built on it) reads; the others are read by every estimator
STABILISED_ONLY = ("memory", "p_limit", "jump_sigma")
PAPER_ONLY = ("forgetting", "p0", "p_min", "p_max", "jump_threshold", "jump_floor", "bias_drift")


def not_read_by(estimator: str) -> tuple[str, ...]:
    """The settings the estimator ``estimator`` does not read.

    Examples
    --------
    >>> not_read_by("paper")
    ('memory', 'p_limit', 'jump_sigma')
    """
    return PAPER_ONLY if estimator == "stabilised" else STABILISED_ONLY


@dataclass(frozen=True)
class RLSSettings:
    """Which estimator of the effectiveness w, and its tuning.

    ``estimator`` names the algorithm; each reads its own settings, and a setting of another
    estimator must keep its default (a :class:`ValueError` names it otherwise, since it would
    have no effect). The defaults are the product's: they need no tuning on a new vehicle
    (docs/estimation.md). ``RLSSettings(estimator="paper")`` is the paper's RLS with the
    settings of the scalar scenario of section 4.1.

    Parameters
    ----------
    estimator : str
        One of :data:`ESTIMATORS`. ``"stabilised"`` (the default,
        :class:`pan_fmu.adaptation.stabilised.StabilisedRLS`): forgetting over ``memory``
        seconds whatever the step, a covariance that stays within ``p_limit`` by construction,
        an error that cannot grow with exact data, and a covariance reset when the prediction
        error stands out of its own noise. ``"paper"`` (:class:`EffectivenessRLS`): the
        paper's RLS, forgetting per call, eigenvalues of P clipped, a reset on a relative jump.
        ``"stuck"`` (:class:`pan_fmu.adaptation.stuck.StuckActuatorRLS`): the paper's RLS that
        also identifies an actuator stuck at an unknown position.
    memory : float
        Stabilised: the time constant (s) of the forgetting, lambda = exp(-h / memory) for a
        step of h seconds. Data older than a few memories are forgotten.
    p_limit : float
        Stabilised: the largest covariance, P <= p_limit I (in units of w squared). P starts
        there, returns there after a reset, and tends there along a direction the commands stop
        exciting; a large value lets new data move the estimate at once.
    jump_sigma : float
        Stabilised: a prediction error counts towards a jump by how far it stands out of the
        error's recent RMS, up to ``jump_sigma`` times it (> 1.5); ``jump_steps`` errors that
        far out in a row, or more errors less far out (a cumulative sum), reset P.
    forgetting : float
        Paper, stuck: lambda in (0, 1], applied at every call.
    p0 : float
        Paper, stuck: initial (and reset) covariance, p0 I.
    p_min, p_max : float
        Paper, stuck: bounds on the eigenvalues of P, 0 <= p_min <= p0 <= p_max.
    jump_threshold : float
        Paper, stuck: relative part of the jump test: a step counts as a jump when the
        prediction error satisfies ||y - Phi w|| > jump_threshold ||y|| + jump_floor.
    jump_floor : float
        Paper, stuck: absolute part of the jump test (units of y): the measurement noise level.
    jump_steps : int
        Consecutive jump steps that trigger a covariance reset (0 disables the reset).
    min_regressor : float
        Updates with ||B diag(u)||_F below this (units of y) carry no information and are
        skipped.
    estimate_bias : bool
        Also estimate a slowly varying force d in y = B diag(u) w + d (the vessel's current).
    bias_drift : float
        Paper: random-walk variance added to the d block of P at each update (scaled units), so
        d tracks a drifting force faster than w moves. (The stabilised estimator forgets d over
        ``memory`` as it forgets w.)
    bias_frame : str
        Where the bias d is a random walk, one of :data:`BIAS_FRAMES`: ``"body"`` (the paper's
        model: d is a force in the frame of y, the regressor's bias block is I) or ``"earth"``
        (d = R(psi)^T d_e with d_e, the earth-fixed current of (48), the random walk; the
        regressor's bias block is R(psi)^T of (54), and every update needs the heading psi).
        ``"earth"`` needs a planar vehicle, y = (surge, sway, yaw), and a bias
        (``estimate_bias``, or the ``"stuck"`` estimator, which always has one).

    Examples
    --------
    >>> RLSSettings().estimator, RLSSettings().memory
    ('stabilised', 5.0)
    >>> RLSSettings(forgetting=0.99)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: forgetting is a setting of the paper and stuck estimators, not of the ...
    """

    estimator: str = "stabilised"
    memory: float = 5.0
    p_limit: float = 1e4
    jump_sigma: float = 4.0
    forgetting: float = 0.98
    p0: float = 1.0
    p_min: float = 1e-4
    p_max: float = 1e3
    jump_threshold: float = 0.1
    jump_floor: float = 1e-6
    jump_steps: int = 3
    min_regressor: float = 1e-9
    estimate_bias: bool = False
    bias_drift: float = 0.0
    bias_frame: str = "body"

    def __post_init__(self):
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {', '.join(ESTIMATORS)}, got "
                             f"{self.estimator!r}")
        if not 0.0 < self.forgetting <= 1.0:
            raise ValueError(f"forgetting must be in (0, 1], got {self.forgetting!r}")
        as_positive("p0", self.p0)
        as_positive("p_max", self.p_max)
        if not 0.0 <= self.p_min <= self.p0 <= self.p_max:
            raise ValueError(
                f"p_min, p0, p_max must satisfy 0 <= p_min <= p0 <= p_max, got "
                f"{self.p_min!r}, {self.p0!r}, {self.p_max!r}"
            )
        as_positive("memory", self.memory)
        if not math.isfinite(self.memory):
            raise ValueError(f"memory must be finite, got {self.memory!r}")
        as_positive("p_limit", self.p_limit)
        if not 1.5 < self.jump_sigma < math.inf:
            raise ValueError(f"jump_sigma must be > 1.5 and finite, got {self.jump_sigma!r}")
        as_positive("jump_threshold", self.jump_threshold)
        if not self.jump_floor >= 0.0:
            raise ValueError(f"jump_floor must be >= 0, got {self.jump_floor!r}")
        if int(self.jump_steps) != self.jump_steps or self.jump_steps < 0:
            raise ValueError(f"jump_steps must be an integer >= 0, got {self.jump_steps!r}")
        if not self.bias_drift >= 0.0:
            raise ValueError(f"bias_drift must be >= 0, got {self.bias_drift!r}")
        if not self.min_regressor >= 0.0:
            raise ValueError(f"min_regressor must be >= 0, got {self.min_regressor!r}")
        if self.bias_frame not in BIAS_FRAMES:
            raise ValueError(f"bias_frame must be one of {', '.join(BIAS_FRAMES)}, got "
                             f"{self.bias_frame!r}")
        self._check_foreign()

    def for_estimator(self, estimator: str, **changes) -> RLSSettings:
        """These settings for another estimator: the settings every estimator reads are kept,
        those of the others take their defaults, then ``changes`` apply.

        Examples
        --------
        >>> paper = RLSSettings("paper", forgetting=0.99, estimate_bias=True)
        >>> stabilised = paper.for_estimator("stabilised")
        >>> stabilised.forgetting, stabilised.estimate_bias
        (0.98, True)
        """
        foreign = not_read_by(estimator) if (estimator == "stabilised") != (
            self.estimator == "stabilised") else ()
        kept = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name not in foreign}
        return RLSSettings(**{**kept, **_defaults(foreign), "estimator": estimator, **changes})

    def _check_foreign(self) -> None:
        """A setting the chosen estimator does not read must keep its default."""
        stabilised = self.estimator == "stabilised"
        for name in not_read_by(self.estimator):
            if getattr(self, name) != _DEFAULTS[name]:
                if stabilised:
                    raise ValueError(
                        f"{name} is a setting of the paper and stuck estimators, not of the "
                        f"stabilised one (it forgets over memory, in seconds); give estimator = "
                        f'"paper" with it, or leave it out')
                raise ValueError(
                    f"{name} is a setting of the stabilised estimator, not of the "
                    f"{self.estimator} one; leave it out, or choose estimator = \"stabilised\"")


#: every setting's default
_DEFAULTS = {f.name: f.default for f in dataclasses.fields(RLSSettings)}


def _defaults(names) -> dict:
    return {name: _DEFAULTS[name] for name in names}


class EffectivenessRLS:
    """Recursive least squares of the effectiveness w in y = B diag(u) w (+ d).

    With ``settings.estimate_bias`` the regression also estimates a slowly varying force d
    (n,) that the observer cannot separate from B W u, y = B diag(u) w + d: on the vessel that
    is the current k_b J^T b of (48), as large as the thrust. The regressor is then
    [B diag(u), I]; the null-space excitation, fast and zero-mean, tells w from the slow d.
    With ``settings.bias_frame = "earth"`` the random walk is the earth-fixed d_e of
    d = J(psi)^T d_e (the current of (48) is fixed in the earth frame, its force on the hull
    turns with the heading): the regressor is [B diag(u), J(psi)^T], psi the heading that
    :meth:`update` is given with y, so a turn is explained by the model and not learnt again.
    Internally y and B are divided by max|B|, so the covariance is in units of w whatever the
    force units.

    Parameters
    ----------
    B : array_like (n, m)
        Nominal control matrix.
    settings : RLSSettings, optional
    w0 : array_like (m,), optional
        Initial estimate in [0, 1]; default all ones (healthy).

    Examples
    --------
    >>> rls = EffectivenessRLS([[1.0, 1.0]], RLSSettings("paper", forgetting=1.0, p0=100.0))
    >>> for u in ([1.0, 0.0], [0.0, 1.0], [1.0, 1.0]):
    ...     w_hat = rls.update(u, [1.0 * u[0] + 0.5 * u[1]])
    >>> np.round(w_hat, 2)
    array([1. , 0.5])
    """

    def __init__(self, B, settings: RLSSettings | None = None, w0=None):
        B = np.array(B, dtype=float)
        if B.ndim != 2 or not np.all(np.isfinite(B)) or not np.any(B):
            raise ValueError(f"B must be a finite, nonzero 2-D array, got shape {B.shape}")
        self.B = B
        self.n, self.m = B.shape
        self.scale = float(np.max(np.abs(B)))
        self._Bs = B / self.scale
        self.settings = RLSSettings("paper") if settings is None else settings
        w = np.ones(self.m) if w0 is None else check_effectiveness("w0", w0, self.m)
        self.size = self.m + (self.n if self.settings.estimate_bias else 0)
        self.earth = self.settings.bias_frame == "earth"
        if self.earth and (self.n != 3 or self.size == self.m):
            raise ValueError(f"bias_frame 'earth' needs y = (surge, sway, yaw), n = 3, and a bias "
                             f"(estimate_bias); got n = {self.n}, estimate_bias "
                             f"{self.settings.estimate_bias}")
        self._turn = np.eye(self.n)  # J(psi)^T at the last heading: body from the bias frame
        self.theta = np.concatenate([w, np.zeros(self.size - self.m)])
        self.P = self.settings.p0 * np.eye(self.size)
        self.jump_count = 0
        self.resets = 0
        self._no_positions = np.zeros(self.m)
        self._no_positions.flags.writeable = False
        # constant parts of the update: the identity block of the regressor, and the arguments
        # of rls_step after u and y (lambda I and the drift among them), typed once
        self._phi = np.hstack([np.zeros((self.n, self.m)), np.eye(self.n)[:, : self.size - self.m]])
        s = self.settings
        self._tuning = (self.scale, float(s.forgetting), s.forgetting * np.eye(self.n),
                        s.bias_drift * np.eye(self.size - self.m), float(s.p0), float(s.p_min),
                        float(s.p_max), float(s.jump_threshold), float(s.jump_floor),
                        int(s.jump_steps), float(s.min_regressor))

    @property
    def w(self) -> np.ndarray:
        """The effectiveness estimate w_hat (m,), in [0, 1]."""
        return self.theta[: self.m].copy()

    @property
    def positions(self) -> np.ndarray:
        """Positions of stuck actuators (m,): zeros (read-only), the paper's model has no stuck
        actuator."""
        return self._no_positions

    @property
    def bias_state(self) -> np.ndarray:
        """The estimated random walk (n,), units of y: d, or d_e in the earth frame (zero
        without ``estimate_bias``)."""
        d = np.zeros(self.n)
        d[: self.size - self.m] = self.theta[self.m :] * self.scale
        return d

    @property
    def to_body(self) -> np.ndarray:
        """The rotation (n, n) from the bias frame into that of y at the last heading:
        J(psi)^T in the earth frame, I in the body frame."""
        return self._turn.copy()

    @property
    def bias(self) -> np.ndarray:
        """The estimate of d (n,), the force in y at the last heading, units of y (zero without
        ``estimate_bias``)."""
        return self._turn @ self.bias_state if self.earth else self.bias_state

    def absorb(self, force) -> None:
        """Add a force (n,) of the frame of y, at the last heading, to the estimate of d."""
        self.theta[self.m :] += (self._turn.T @ np.asarray(force, dtype=float))[
            : self.size - self.m] / self.scale

    def reset_covariance(self) -> None:
        """Reset P to p0 I (the estimate is kept)."""
        self.P = self.settings.p0 * np.eye(self.size)
        self.jump_count = 0
        self.resets += 1

    def update(self, u, y, psi: float | None = None, h: float = 1.0) -> np.ndarray:
        """Take one measurement y of the force produced by u; return the new estimate of w
        (``h``, the step, is not read: the paper's forgetting is per call).

        ``psi`` is the heading (rad) y was measured at, needed in the earth frame and ignored
        in the body frame. A non-finite ``u``, ``y`` or ``psi``, or a u with
        ||B diag(u)|| <= ``min_regressor``, is skipped (the estimate is kept). The arithmetic
        is :func:`rls_step`.
        """
        u = np.ascontiguousarray(u, dtype=float).reshape(self.m)
        y = np.ascontiguousarray(y, dtype=float).reshape(self.n)
        if not (all_finite(u) and all_finite(y)):
            return self.w
        if self.earth:
            if psi is None:
                raise ValueError("psi: the heading is needed with bias_frame 'earth'")
            if not np.isfinite(psi):
                return self.w
            self._turn = rotation(float(psi)).T
            self._phi[:, self.m :] = self._turn
        self.theta, self.P, self.jump_count, reset = rls_step(
            self.theta, self.P, self._phi, self._Bs, u, y, *self._tuning, self.jump_count)
        self.resets += reset
        return self.w


@jit
def rls_step(theta, P, phi0, Bs, u, y, scale, forgetting, forgetting_I, drift, p0, p_min, p_max,
             jump_threshold, jump_floor, jump_steps, min_regressor, jump_count):
    """One RLS update of ``theta = [w, d]`` and ``P``: ``(theta, P, jump_count, reset)``.

    The regressor is ``phi = [B diag(u), I] / max|B|`` (``phi0`` holds its constant identity
    block, ``Bs`` the scaled B); the error ``y / max|B| - phi theta``. A step whose error passes
    the jump test counts; ``jump_steps`` of them in a row reset P to ``p0 I`` before the update
    (``reset`` True). Then, with ``S = lambda I + phi P phi^T`` and ``K = P phi^T S^-1``:
    ``theta <- theta + K e`` with w projected onto [0, 1], ``P <- (P - K phi P) / lambda`` plus
    the drift on the d block, its eigenvalues clipped to ``[p_min, p_max]``. A regressor with
    ``||B diag(u)|| <= min_regressor`` changes nothing. Compiled with the kernels
    (:mod:`pan_fmu.compiled`).
    """
    m = Bs.shape[1]
    phi = phi0.copy()
    phi[:, :m] = Bs * u
    drive = phi[:, :m].ravel()  # B diag(u) / max|B|
    if scale * np.sqrt(drive.dot(drive)) <= min_regressor:
        return theta, P, jump_count, False
    error = y / scale - matvec(phi, theta)
    force_error = scale * error
    jump = (np.sqrt(force_error.dot(force_error))
            > jump_threshold * np.sqrt(y.dot(y)) + jump_floor)
    jump_count = jump_count + 1 if jump else 0
    reset = jump_steps > 0 and jump_count >= jump_steps
    if reset:
        P = p0 * np.eye(P.shape[0])
        jump_count = 0
    PphiT = matmul(P, phi.T)
    gain = np.ascontiguousarray(solve(forgetting_I + matmul(phi, PphiT), PphiT.T)).T
    theta = theta + matvec(gain, error)
    theta[:m] = np.minimum(np.maximum(theta[:m], 0.0), 1.0)
    P = (P - matmul(gain, PphiT.T)) / forgetting
    P[m:, m:] += drift
    values, vectors = eigh(0.5 * (P + P.T))
    P = matmul(vectors * np.minimum(np.maximum(values, p_min), p_max), vectors.T)
    return theta, P, jump_count, reset


def channel_scale(B, umin, umax) -> np.ndarray:
    """The largest force each channel of y can carry: ``c_i = sum_j |B_ij| max(|umin_j|,
    |umax_j|)`` (n,), the row's reach at full effectiveness.

    Divided by it, every channel of y and every row of B diag(u) is of order 1 at full command
    whatever its unit (N against N.m, arms of 0.1 or 30 m): no channel dominates an estimate
    because of its unit. A row of B that is all zero gets 1.

    Examples
    --------
    >>> channel_scale([[1.0, 1.0], [0.5, -0.5]], [0.0, 0.0], [1.0, 2.0]).tolist()
    [3.0, 1.5]
    """
    B = np.asarray(B, dtype=float)
    reach = np.maximum(np.abs(np.asarray(umin, dtype=float)), np.abs(np.asarray(umax, dtype=float)))
    scale = np.abs(B) @ np.broadcast_to(reach, (B.shape[1],))
    return np.where(scale > 0.0, scale, 1.0)


@jit
def max_step_in_box(u: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """The largest alpha in [0, 1] with lo <= u + alpha d <= hi (u itself inside the box).

    Examples
    --------
    >>> max_step_in_box(np.array([0.5]), np.array([1.0]), np.array([-1.0]), np.array([1.0]))
    0.5
    """
    alpha = 1.0
    for j in range(u.size):
        if d[j] > 0.0:
            alpha = min(alpha, (hi[j] - u[j]) / d[j])
        elif d[j] < 0.0:
            alpha = min(alpha, (lo[j] - u[j]) / d[j])
    return float(min(max(alpha, 0.0), 1.0))


@jit
def multisine(t: float, scale: np.ndarray, omega: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """``scale_j sin(omega_j t + phase_j)`` for every actuator j."""
    return scale * np.sin(omega * t + phase)


@jit
def excited(u: np.ndarray, null: np.ndarray, t: float, scale: np.ndarray, omega: np.ndarray,
            phase: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(u + d, d)``: ``d = alpha N N^T s(t)`` scaled into the box, ``u + d`` clipped to it.

    ``s(t)`` is the :func:`multisine`. The clip only removes the rounding of the sum: ``u + d``
    may pass a bound by it, never further. Compiled with the kernels (:mod:`pan_fmu.compiled`).
    """
    raw = matvec(null, matvec(null.T, multisine(t, scale, omega, phase)))
    d = max_step_in_box(u, raw, lo, hi) * raw
    return np.minimum(np.maximum(u + d, lo), hi), d


class NullSpaceExcitation:
    """A deterministic multi-sine along the null space of B diag(w_hat), kept within the box.

    The raw signal has one sine per actuator, ``s_j(t) = a_j sin(2 pi (j + 1) t / period +
    pi j / m)`` with a_j = ``amplitude`` times the half-range of actuator j; it is projected with
    the orthogonal projector N N^T onto the null space (N orthonormal: the projector, unlike N,
    does not depend on the SVD's choice of basis, so the signal is smooth in w_hat), then scaled
    by the largest factor in [0, 1] that keeps u + d within [umin, umax].

    Parameters
    ----------
    umin, umax : array_like (m,)
        Actuator bounds.
    amplitude : float
        Fraction of each actuator's half-range, in [0, 1]; 0 turns the excitation off.
    period : float
        Fundamental period (s) of the multi-sine.
    names : (str, str)
        How error messages call ``amplitude`` and ``period`` (the caller's parameter names).

    Examples
    --------
    >>> exc = NullSpaceExcitation([-5.0] * 3, [5.0] * 3, amplitude=0.1, period=2.0)
    >>> N = np.linalg.svd(np.ones((1, 3)))[2][1:].T
    >>> d = exc(0.3, np.zeros(3), N)
    >>> bool(abs(d.sum()) < 1e-12 and np.any(d != 0.0))
    True
    """

    def __init__(self, umin, umax, amplitude: float = 0.0, period: float = 2.0,
                 names: tuple[str, str] = ("amplitude", "period")):
        self.umin = as_vector("umin", umin)
        self.umax = as_vector("umax", umax, self.umin.size)
        self.m = self.umin.size
        self.amplitude = as_scalar(names[0], amplitude)
        if not 0.0 <= self.amplitude <= 1.0:
            raise ValueError(f"{names[0]} must be in [0, 1] (a fraction of the half-range), "
                             f"got {amplitude!r}")
        self.period = as_positive(names[1], period)
        index = np.arange(self.m)
        self._scale = self.amplitude * 0.5 * (self.umax - self.umin)
        self._omega = 2.0 * np.pi * (index + 1) / self.period
        self._phase = np.pi * index / self.m

    @property
    def enabled(self) -> bool:
        """False when the amplitude is 0."""
        return self.amplitude > 0.0

    @property
    def arguments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """The multi-sine's arguments of :func:`excited` (scale, omega, phase) and
        :attr:`enabled`."""
        return self._scale, self._omega, self._phase, self.enabled

    def signal(self, t: float) -> np.ndarray:
        """The raw multi-sine s(t), before projection."""
        return multisine(float(t), self._scale, self._omega, self._phase)

    def __call__(self, t: float, u: np.ndarray, null: np.ndarray) -> np.ndarray:
        """The excitation d to add to ``u`` at time t, for the null-space basis ``null`` (m, k).

        B diag(w_hat) d = 0 and umin <= u + d <= umax (for u within the box).
        """
        return self.excite(t, u, null)[1]

    def excite(self, t: float, u: np.ndarray, null: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(u + d, d)`` with d as :meth:`__call__`, ``u + d`` clipped exactly into the box."""
        if not self.enabled or null.shape[1] == 0:
            return u, np.zeros(self.m)
        return excited(u, null, float(t), self._scale, self._omega, self._phase, self.umin,
                       self.umax)
