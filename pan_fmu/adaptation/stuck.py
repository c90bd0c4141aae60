"""Stuck actuators: the RLS of w that also identifies an actuator stuck at an unknown position.

A stuck actuator j applies a fixed value s_j whatever it is commanded (a jammed thruster pitch,
a frozen valve): its contribution to the generalised force is B_j s_j instead of B_j w_j u_j.
The paper's model y = B diag(u) w cannot represent it. Written per actuator as an affine model,

    y = B diag(u) w + B s (+ d),   w_j = 0 and s_j = its position if j is stuck, s_j = 0 if not,

the two parts are not identifiable alike:

* **w is.** A stuck actuator does not respond to its command: the null-space excitation moves
  u_j, y does not follow, and the RLS of the paper drives w_hat_j to 0 (the excitation is what
  makes this identifiable; the twins of equal columns are told apart by it too). A complete
  failure (w_j = 0) is the same fault as a stuck one at s_j = 0. The paper's RLS gets there
  slowly on the vessel: its bias d drifts fast (to follow the current), so d takes most of
  each prediction error and w learns only from what d cannot follow. A second, *fast* RLS on
  the same data, with a bias that barely drifts and a shorter memory (``FAST_FORGETTING``,
  ``FAST_DRIFT``), sees a non-responding actuator within seconds; it only decides (w_fast_j <=
  ``w_low`` for ``FAST_STEPS`` updates while the paper's w_hat_j is already falling, <=
  ``w_measure``) and its estimates are never output. Both RLS fall only as fast as their
  bounded covariance lets them; a *response test* on the data themselves decides sooner
  (:meth:`StuckActuatorRLS.response`): over the last ``RESPONSE_STEPS`` updates, the force
  along B_j that the estimates do not give to the other actuators is regressed on u_j less
  its mean; when the fitted gain is within ``w_low`` of 0 beyond doubt (a Student interval
  of the gain, with the residuals' own noise level and serial correlation, inside [-w_low,
  w_low]) while w_hat_j is falling, j is not responding. When either test decides, the
  paper's w_hat_j is set to 0, the value the model gives a stuck actuator, and the RLS goes
  on from there (if j does respond it drives w_hat_j back up).
* **s is not, from y alone.** B s lies in the range of B: with m > n actuators any s in the
  null space of B is invisible, and on the vessel the estimated slow force d (the current)
  spans the whole range, so B s and d are one and the same constant to the regression. Two
  things make s identifiable here. First, the offset is attributed only to actuators that do
  not respond (found as above): s_j is then one number along the column B_j. Second, a
  stick is a step while the current drifts slowly: the step of the unexplained force
  D = d_hat + B s_hat (the stuck actuators' force already found is taken out of d_hat and
  given to the RLS, y - B s_hat), from before the stick to when actuator j is found not
  responding, is B_j (s_j - w_hat_j u_j) plus the drift of the current over that interval, so

      s_hat_j = B_j^T (D - D_ref,j) / ||B_j||^2 + w_hat_j u_j,

  D_ref,j being the value of D ``lookback`` updates before the last update at which j was still
  seen responding by both RLS (w_hat_j and w_fast_j >= ``w_high``): the stick happened after
  it, and the lookback keeps the part of the step that D had already absorbed while w_hat_j
  fell to ``w_high`` out of D_ref,j. The fast RLS matters when w_hat_j stays high for a while
  after the stick, as for a thruster stuck while saturated, which the excitation cannot move.
  The relation holds whatever w_hat_j has reached, so s_hat_j is the mean of its values over
  the updates from w_hat_j <= ``w_measure`` on, and it is frozen when j is found stuck (the
  later drift of the current is the current's, not the actuator's). Its error is the drift of
  the current over the interval: small while the vessel holds its heading, large when it turns
  meanwhile if d is modelled in the body frame (the current is fixed in the earth frame, its
  force on the hull turns with the heading). With ``bias_frame = "earth"`` D is kept in the
  earth frame, D = d_e + J(psi) B s_hat, and the step is turned into the body frame at the
  heading of the measurement, J(psi)^T (D - D_ref,j): a turn is then no step.
  docs/stuck-actuators.md measures both. Two stuck actuators with equal columns and
  the same onset are one offset along that column and cannot be told apart; stuck at
  different times, each step is its own.

:class:`StuckActuatorRLS` is the paper's :class:`~pan_fmu.adaptation.estimation.EffectivenessRLS`
with the bias d always estimated (on the scalar plant it holds B s and nothing else), the fast
RLS beside it, and that bookkeeping; each RLS update itself is the paper's. Its ``positions``
are s_hat (0 for a responding actuator); the adaptive allocator allocates v - B s_hat among the
responding actuators (:class:`~pan_fmu.adaptation.adaptive.AdaptiveAllocator`). An actuator found
responding again (w_hat_j >= ``w_high``) is no longer taken as stuck.

:func:`make_estimator` builds the estimator that ``RLSSettings.estimator`` names.
"""

from __future__ import annotations

import dataclasses
from collections import deque

import numpy as np
from scipy.special import stdtrit

from pan_fmu.adaptation.estimation import EffectivenessRLS, RLSSettings
from pan_fmu.adaptation.stabilised import StabilisedRLS

__all__ = ["StuckActuatorRLS", "make_estimator"]

#: w_hat_j at or below which actuator j does not respond (and may hold an offset)
W_LOW = 0.1
#: w_hat_j at or above which actuator j responds (it is not stuck)
W_HIGH = 0.9
#: updates between the reference of the unexplained force and the last one that saw j respond
LOOKBACK = 36
#: w_hat_j at or below which the position of j is measured (averaged until j is found stuck)
W_MEASURE = 0.8
#: updates over which the position of j is measured, from the first at or below W_MEASURE
MEASURE_STEPS = 36
#: updates after the fall to W_MEASURE beyond which a stuck actuator's position is unknown (0)
STALE_STEPS = 324
#: forgetting factor of the fast shadow RLS that tells a non-responding actuator early
FAST_FORGETTING = 0.95
#: consecutive updates with the fast estimate at or below W_LOW that find an actuator stuck
FAST_STEPS = 18
#: the fast RLS's bias drift, a fraction of the RLS's
FAST_DRIFT = 0.02
#: updates in the window of the response test: 10 s on the vessel, as MEASURE_STEPS, at least
#: one full period of its excitation's fundamental (20 updates), so that u_j's excitation is in
#: the window whatever its phase; at most 34 degrees of freedom for the residuals
RESPONSE_STEPS = 36
#: false alarm probability of each one-sided bound of the response test, per window: that of
#: the 3-sigma rule (Gaussian tail beyond 3), taken with the Student t quantile of the
#: window's effective degrees of freedom
RESPONSE_ALPHA = 1.35e-3


class StuckActuatorRLS:
    """RLS of w in y = B diag(u) w + B s + d, s the positions of stuck actuators (see module doc).

    Parameters
    ----------
    B : array_like (n, m)
        Nominal control matrix.
    settings : RLSSettings, optional
        Tuning of the RLS; ``estimate_bias`` is taken as True whatever it says.
    w0 : array_like (m,), optional
        Initial estimate in [0, 1]; default all ones.
    bounds : (array_like, array_like), optional
        (umin, umax): a position estimate is clipped to them; default unbounded.
    w_low, w_measure, w_high : float
        Thresholds on w_hat_j of "not responding" (stuck), of "measure the position" and of
        "responding", 0 <= w_low <= w_measure <= w_high <= 1, w_low < w_high.
    lookback : int
        Updates between D_ref,j and the last update at which j responded (>= 1).

    Examples
    --------
    A plant of three equal actuators, the third stuck at 2 from the 30th update on; the
    estimator's command varies as an excitation would:

    >>> settings = RLSSettings("stuck", forgetting=0.98, bias_drift=1.0)
    >>> rls = StuckActuatorRLS([[1.0, 1.0, 1.0]], settings, lookback=5)
    >>> rng = np.random.default_rng(0)
    >>> for k in range(200):
    ...     u = 1.0 + 0.3 * rng.standard_normal(3)
    ...     applied = u.copy()
    ...     if k >= 30:
    ...         applied[2] = 2.0
    ...     w_hat = rls.update(u, [applied.sum()])
    >>> np.round(w_hat, 1).tolist(), np.round(rls.positions, 1).tolist()
    ([1.0, 1.0, 0.0], [0.0, 0.0, 2.0])
    """

    def __init__(self, B, settings: RLSSettings | None = None, w0=None, bounds=None,
                 w_low: float = W_LOW, w_high: float = W_HIGH, lookback: int = LOOKBACK,
                 w_measure: float = W_MEASURE):
        settings = RLSSettings("stuck") if settings is None else settings
        self.rls = EffectivenessRLS(B, dataclasses.replace(settings, estimate_bias=True), w0)
        self.fast = EffectivenessRLS(B, dataclasses.replace(
            settings, estimate_bias=True, forgetting=min(settings.forgetting, FAST_FORGETTING),
            bias_drift=settings.bias_drift * FAST_DRIFT), w0)
        self.settings = settings
        self.B, self.n, self.m = self.rls.B, self.rls.n, self.rls.m
        if not (0.0 <= w_low <= w_measure <= w_high <= 1.0 and w_low < w_high):
            raise ValueError(f"w_low, w_measure, w_high must satisfy 0 <= w_low <= w_measure <= "
                             f"w_high <= 1, w_low < w_high, got {w_low!r}, {w_measure!r}, "
                             f"{w_high!r}")
        if int(lookback) != lookback or lookback < 1:
            raise ValueError(f"lookback must be an integer >= 1, got {lookback!r}")
        self.w_low, self.w_measure, self.w_high = float(w_low), float(w_measure), float(w_high)
        lo, hi = (-np.inf, np.inf) if bounds is None else bounds
        self.lower = np.broadcast_to(np.asarray(lo, dtype=float), (self.m,)).copy()
        self.upper = np.broadcast_to(np.asarray(hi, dtype=float), (self.m,)).copy()
        norms = np.einsum("ij,ij->j", self.B, self.B)
        # B_j^T / ||B_j||^2 per row j (a zero column has no position to find: 0)
        self._project = np.divide(self.B.T, norms[:, None], out=np.zeros((self.m, self.n)),
                                  where=norms[:, None] > 0.0)
        start = self.rls.bias
        self._history = deque([start] * int(lookback), maxlen=int(lookback))
        self._reference = np.tile(start, (self.m, 1))
        self.stuck = np.zeros(self.m, dtype=bool)
        self._positions = np.zeros(self.m)
        # the sum and the count of the position's values measured so far, per actuator
        self._sum = np.zeros(self.m)
        self._count = np.zeros(self.m)
        # consecutive updates with the fast estimate at or below w_low, per actuator
        self._quiet = np.zeros(self.m)
        # updates since w_hat_j fell to w_measure, per actuator
        self._falling = np.zeros(self.m)
        # the last RESPONSE_STEPS (u, y, J(psi)^T) of the response test, a ring, and its fill
        self._window_u = np.zeros((RESPONSE_STEPS, self.m))
        self._window_y = np.zeros((RESPONSE_STEPS, self.n))
        self._window_turn = np.tile(np.eye(self.n), (RESPONSE_STEPS, 1, 1))
        self._filled = 0

    @property
    def w(self) -> np.ndarray:
        """The effectiveness estimate w_hat (m,), in [0, 1]."""
        return self.rls.w

    @property
    def bias(self) -> np.ndarray:
        """The estimate of d (n,) at the last heading: the slow force, without the force
        B s_hat of the actuators found stuck (given to the RLS)."""
        return self.rls.bias

    @property
    def positions(self) -> np.ndarray:
        """s_hat (m,): the position of each actuator taken as stuck, 0 for the others."""
        return self._positions.copy()

    @property
    def resets(self) -> int:
        """Covariance resets of the RLS so far."""
        return self.rls.resets

    def reset_covariance(self) -> None:
        """Reset the covariance of both RLS (the estimates are kept)."""
        self.rls.reset_covariance()
        self.fast.reset_covariance()

    def update(self, u, y, psi: float | None = None, h: float = 1.0) -> np.ndarray:
        """Take one measurement y of the force produced by u; return the new estimate of w
        (``h``, the step, is not read: the paper's forgetting is per call).

        Both RLS updates are the paper's (:meth:`EffectivenessRLS.update
        <pan_fmu.adaptation.estimation.EffectivenessRLS.update>`), of y - B s_hat (the stuck
        actuators' force is given); then each actuator's state (responding, neither, stuck)
        and position follow from w_hat, the fast estimate, the response test and d_hat (module
        doc). ``psi`` is the heading, for ``bias_frame = "earth"``. A non-finite ``u``, ``y``
        or ``psi`` is skipped, as the RLS skips it (and the response test's window too).
        """
        given = self.B @ self._positions
        own = np.asarray(y, dtype=float).reshape(self.n) - given
        w = self.rls.update(u, own, psi)
        fast = self.fast.update(u, own, psi)
        u = np.asarray(u, dtype=float).reshape(self.m)
        if not (np.isfinite(u).all() and np.isfinite(own).all()
                and (not self.rls.earth or np.isfinite(psi))):
            return w
        turn = self.rls.to_body
        slot = self._filled % RESPONSE_STEPS
        self._window_u[slot], self._window_y[slot], self._window_turn[slot] = u, own + given, turn
        self._filled += 1
        # the unexplained force, in the bias frame: d_hat and the stuck actuators' force
        force = self.rls.bias_state + turn.T @ given
        responding = w >= self.w_high
        self._reference[responding & (fast >= self.w_high)] = self._history[0]
        self._history.append(force)
        released = self.stuck & responding
        if released.any():  # their force is the bias's again
            self._give_back(self.B[:, released] @ self._positions[released])
        self.stuck[released], self._positions[released] = False, 0.0
        self._sum[responding], self._count[responding] = 0.0, 0.0
        self._falling[responding] = 0.0
        falling = ~self.stuck & (w <= self.w_measure)
        self._falling[falling] += 1.0
        measure = falling & (self._count < MEASURE_STEPS)
        if measure.any():
            change = force - self._reference[measure]
            if self.rls.earth:  # the step of d_e, into the frame of y at this heading
                change = change @ turn.T
            step = np.einsum("ji,ji->j", self._project[measure], change)
            self._sum[measure] += step + w[measure] * u[measure]
            self._count[measure] += 1.0
        self._quiet = np.where(fast <= self.w_low, self._quiet + 1.0, 0.0)
        decided = self._quiet >= FAST_STEPS
        if falling.any():  # the response test decides only for a falling actuator
            decided = decided | self.not_responding()
        found = ~self.stuck & ((w <= self.w_low) | (falling & decided))
        if found.any():
            self.rls.theta[: self.m][found] = 0.0
            w = self.rls.w
            fresh = self._falling[found] <= STALE_STEPS
            position = np.where(fresh, self._sum[found] / np.maximum(self._count[found], 1.0), 0.0)
            self._positions[found] = np.clip(position, self.lower[found], self.upper[found])
            self.stuck[found] = True
            self._give_back(-self.B[:, found] @ self._positions[found])
        return w

    def response(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The response test over the window: the gains g (m,), their standard errors (m,)
        and the residuals' effective degrees of freedom (m,).

        Over the last ``RESPONSE_STEPS`` updates k, the part of the measured force along the
        column B_j that the model with the current estimates does not give to the others,

            z_jk = B_j^T (y_k - B diag(u_k) w_hat - J(psi_k)^T d_hat - B s_hat) / ||B_j||^2
                   + w_hat_j u_jk,

        is regressed on u_jk, both less their window means (the slow force the estimates
        miss, constant over the window, drops out): z_jk = g_j u_jk + c_j + e_jk. g_j is what
        actuator j gives per unit of its command: w_j if the others' estimates are right,
        0 if j does not respond. Its standard error is sigma_j / sqrt(sum_k (u_jk - mean)^2),
        sigma_j^2 the residuals' variance, times sqrt((1 + r) / (1 - r)) with r >= 0 the
        product of the lag-1 autocorrelations of the residuals and of u_j (the AR(1)
        approximation of serially correlated samples; the slow errors of the estimates make
        the residuals so): it is small only when u_j has moved enough, against the noise of
        the data themselves. The effective degrees of freedom are RESPONSE_STEPS (1 - r) /
        (1 + r) - 2. Gains and errors are NaN and the degrees 0 until the window is full; the
        error is infinite where u_j has not moved.

        Returns
        -------
        gain, error, freedom : ndarray (m,)
        """
        if self._filled < RESPONSE_STEPS:
            return np.full(self.m, np.nan), np.full(self.m, np.nan), np.zeros(self.m)
        order = (np.arange(RESPONSE_STEPS) + self._filled) % RESPONSE_STEPS  # oldest first
        w, U = self.rls.w, self._window_u[order]
        error = (self._window_y[order] - self.B @ self._positions - (U * w) @ self.B.T
                 - self._window_turn[order] @ self.rls.bias_state)
        z = error @ self._project.T + U * w
        du, dz = U - U.mean(axis=0), z - z.mean(axis=0)
        energy = np.einsum("kj,kj->j", du, du)
        moved = energy > 0.0
        gain = np.divide(np.einsum("kj,kj->j", du, dz), energy, out=np.zeros(self.m),
                         where=moved)
        residual = dz - gain * du
        # serially correlated residuals and command (AR(1) approximation, r their lag-1
        # autocorrelations): the gain's variance is larger by (1 + r_e r_u) / (1 - r_e r_u)
        # and the window holds RESPONSE_STEPS (1 - r_e r_u) / (1 + r_e r_u) independent
        # samples; never counted as better than white
        product = np.clip(_lag_correlation(residual) * _lag_correlation(du), 0.0, 1.0)
        samples = RESPONSE_STEPS * (1.0 - product) / (1.0 + product)
        variance = np.einsum("kj,kj->j", residual, residual) / (RESPONSE_STEPS - 2)
        spread = np.divide(variance * RESPONSE_STEPS, energy * samples,
                           out=np.full(self.m, np.inf), where=moved & (samples > 0.0))
        return gain, np.sqrt(spread), samples - 2.0

    def not_responding(self) -> np.ndarray:
        """Actuators (m,) whose response gain is near 0 beyond doubt: the interval of t
        standard errors about g_j lies within [-w_low, w_low], t the Student quantile of
        1 - ``RESPONSE_ALPHA`` for the window's effective degrees of freedom
        (:meth:`response`; two one-sided tests of |w_j| >= w_low, each rejected at
        ``RESPONSE_ALPHA``). False for all until the window is full."""
        gain, error, freedom = self.response()
        usable = freedom > 0.0
        quantile = stdtrit(np.where(usable, freedom, 1.0), 1.0 - RESPONSE_ALPHA)
        return usable & (np.abs(gain) + quantile * error <= self.w_low)

    def _give_back(self, force: np.ndarray) -> None:
        """Add a force of the frame of y to both RLS's bias estimates (a stuck actuator's force
        leaves d_hat when its position is taken as given, and returns when it responds)."""
        self.rls.absorb(force)
        self.fast.absorb(force)


def _lag_correlation(x: np.ndarray) -> np.ndarray:
    """The lag-1 autocorrelation of each column of x (k, m), samples in time order (0 for a
    column of zeros)."""
    power = np.einsum("kj,kj->j", x, x)
    lagged = np.einsum("kj,kj->j", x[1:], x[:-1])
    return np.divide(lagged, power, out=np.zeros(x.shape[1]), where=power > 0.0)


def make_estimator(B, settings: RLSSettings | None = None, w0=None, bounds=None):
    """The estimator ``settings.estimator`` names: ``"stabilised"`` (the default) a
    :class:`~pan_fmu.adaptation.stabilised.StabilisedRLS`, ``"paper"`` an
    :class:`~pan_fmu.adaptation.estimation.EffectivenessRLS`, ``"stuck"`` a
    :class:`StuckActuatorRLS`; ``bounds`` = (umin, umax) scale the stabilised estimator's
    channels and clip the stuck one's positions.

    Examples
    --------
    >>> type(make_estimator([[1.0, 1.0]], RLSSettings(estimator="stuck"))).__name__
    'StuckActuatorRLS'
    >>> type(make_estimator([[1.0, 1.0]], RLSSettings(estimator="paper"))).__name__
    'EffectivenessRLS'
    >>> type(make_estimator([[1.0, 1.0]])).__name__
    'StabilisedRLS'
    """
    settings = RLSSettings() if settings is None else settings
    if settings.estimator == "stuck":
        return StuckActuatorRLS(B, settings, w0, bounds)
    if settings.estimator == "paper":
        return EffectivenessRLS(B, settings, w0)
    return StabilisedRLS(B, settings, w0, bounds)
