"""Which earlier command a measurement y belongs to: the measurement delay, found from the data.

The estimator learns w from pairs (u, y): y the force the plant produced under the command u.
In a co-simulation y reaches the allocator some calls after the command that produced it was
output: one call when the master runs plant, observer, controller and allocator in that order
(Gauss-Seidel), one more per link in a loop where every FMU reads its inputs from the last
exchange (Jacobi: three for plant -> observer -> controller -> allocator, two for
plant -> controller -> allocator), more with filters or delays of a user's own. Paired with the
wrong command, a healthy vehicle looks faulty and the estimate goes wrong.

:class:`DelayDetector` finds the delay d in 1..``max_delay`` as the one whose commands explain
the *changes* of y best, with an effectiveness of their own: for each candidate it keeps the
least-squares fit over the recent calls

    J_d = min over w of sum_k lambda^(t - t_k) ||dz_k - Bn diag(w) du_(k,d)||^2,
    dz_k = diag(c)^-1 (y_k - y_(k-1)),   du_(k,d) = u_(k-d) - u_(k-d-1),   Bn = diag(c)^-1 B

with c the channels' reach (:func:`~pan_fmu.adaptation.estimation.channel_scale`) and lambda a
forgetting over ``memory`` seconds. Changes, not values, so that a slowly varying force the
model does not hold (a current, a stuck actuator's offset, a bias of the observer) cancels; a w
of its own per candidate, not the estimator's, so that an estimate learnt with a wrong delay
cannot hide the right one. The delay is *confirmed* the first time one candidate's J is below
:data:`SWITCH_RATIO` of every other's, the difference above the level of exact data
(:data:`SCORE_FLOOR`, relative to the changes of y), once the calls scored give at least twice
as many equations as a fit has unknowns (n per call, m unknowns): with fewer every candidate
fits,
and while the commands stand still every candidate explains y alike, so until then nothing is
known and the estimator learns nothing (the first calls of a start, a few). From then on the
delay in use moves to the best candidate when that one's J is below :data:`SWITCH_RATIO` of the
current one's, with the same floor; while the candidates tie, pairing with any of them teaches
the estimator the same. The detector is checked on every call, so a delay
that changes (a master switched to another algorithm) is followed; the adaptive allocator then
resets the estimator's covariance, since what it learnt was paired with the wrong commands.
Each call adds to the fits; the fits themselves (a small solve per candidate) are computed on
every call until a delay is confirmed, then :data:`FITS_PER_MEMORY` times per memory.

Examples
--------
>>> B = np.array([[1.0, 1.0]])
>>> detector = DelayDetector(B, [-1.0, -1.0], [1.0, 1.0])
>>> commands = [np.array([np.sin(k), np.cos(2.0 * k)]) for k in range(12)]
>>> for k in range(12):  # y is the force of the command output two calls earlier
...     delay = detector.observe(B @ commands[k - 2] if k >= 2 else [0.0], 0.01)
...     detector.record(commands[k])
>>> delay
2
"""

from __future__ import annotations

import numpy as np

from pan_fmu.adaptation.estimation import channel_scale
from pan_fmu.compiled import jit, matvec, solve

__all__ = ["DelayDetector", "MAX_AUTO_DELAY", "SWITCH_RATIO", "delay_information", "delay_scores"]

#: the largest delay the detector considers
MAX_AUTO_DELAY = 8
#: a candidate takes over when its score is below this fraction of the current delay's
SWITCH_RATIO = 0.25
#: scores closer than this fraction of the changes of y (their sum of squares) are a tie
SCORE_FLOOR = 1e-10
#: ridge of each candidate's fit, a fraction of its information's mean diagonal
RIDGE = 1e-9
#: time constant (s) of the scores' forgetting
DETECTION_MEMORY = 2.0
#: once a delay is confirmed, the scores are computed this many times per memory (every call
#: until then)
FITS_PER_MEMORY = 20


@jit
def delay_information(information: np.ndarray, fit: np.ndarray, gram: np.ndarray,
                      Bn: np.ndarray, commands: np.ndarray, last: np.ndarray, z: np.ndarray,
                      energy: float, forget: float) -> tuple[bool, float]:
    """Add the call of the scaled measurement ``z`` to every candidate's least-squares fit, in
    place (see module doc): ``(scored, energy)``.

    ``information`` (D, m, m) and ``fit`` (D, m) hold each candidate's sums of
    du^T Bn^T Bn du and du^T Bn^T dz, ``energy`` that of dz^T dz; ``gram`` is Bn^T Bn,
    ``commands`` the last D + 1 commands, the newest last, ``last`` the previous z (NaN after
    a gap), replaced by ``z``. A ``z`` with a NaN or Inf, or the first after one, is not
    scored. Compiled with the kernels (:mod:`pan_fmu.compiled`).
    """
    change = z - last
    last[:] = z
    if not np.isfinite(change).all():
        return False, energy
    count = fit.shape[0]
    newest = commands.shape[0] - 1
    projected = matvec(np.ascontiguousarray(Bn.T), change)
    for d in range(1, count + 1):
        step = commands[newest - d + 1] - commands[newest - d]
        information[d - 1] = forget * information[d - 1] + gram * np.outer(step, step)
        fit[d - 1] = forget * fit[d - 1] + step * projected
    return True, forget * energy + change.dot(change)


@jit
def delay_scores(information: np.ndarray, fit: np.ndarray, energy: float) -> np.ndarray:
    """Every candidate's residual J_d: ``energy - fit^T information^-1 fit``, the information
    with a small ridge (:data:`RIDGE`). Compiled with the kernels (:mod:`pan_fmu.compiled`)."""
    count, m = fit.shape
    scores = np.empty(count)
    for d in range(count):
        ridge = RIDGE * np.trace(information[d]) / m + 1e-300
        solution = solve(information[d] + ridge * np.eye(m), fit[d].copy().reshape(m, 1))[:, 0]
        scores[d] = max(energy - fit[d].dot(solution), 0.0)
    return scores


class DelayDetector:
    """Finds and follows the measurement delay (see module doc).

    Parameters
    ----------
    B : array_like (n, m)
        Nominal control matrix.
    umin, umax : array_like (m,)
        Actuator bounds (for the channels' scale).
    max_delay : int
        The largest delay considered.
    memory : float
        Time constant (s) of the scores' forgetting.
    delay : int
        The delay assumed until the data say otherwise.

    Attributes
    ----------
    delay : int
        The delay in use.
    scores : ndarray (max_delay,)
        J_d of every candidate.
    scored : bool
        Whether the last call's y was scored (not the first after a start or a gap in y, whose
        change is unknown).
    confirmed : bool
        Whether one candidate has stood out of all the others yet (see module doc).
    """

    def __init__(self, B, umin, umax, max_delay: int = MAX_AUTO_DELAY,
                 memory: float = DETECTION_MEMORY, delay: int = 1):
        B = np.asarray(B, dtype=float)
        self.scale = channel_scale(B, umin, umax)
        self._Bn = B / self.scale[:, None]
        self.max_delay = int(max_delay)
        self.memory = float(memory)
        self.delay = int(delay)
        m = B.shape[1]
        self._gram = self._Bn.T @ self._Bn
        self.scores = np.zeros(self.max_delay)
        self.energy = 0.0
        self._unfitted = 0.0  # time since the scores were last computed
        self._information = np.zeros((self.max_delay, m, m))
        self._fit = np.zeros((self.max_delay, m))
        self.scored = False
        self.confirmed = False
        self.calls_scored = 0
        #: calls scored before a delay can be confirmed: 2 m + n equations of n
        self.calls_needed = -(-(2 * m + B.shape[0]) // B.shape[0])
        self._last = np.full(B.shape[0], np.nan)
        #: the last max_delay + 1 commands recorded, the newest last (zeros before the first)
        self._commands = np.zeros((self.max_delay + 1, m))
        self._step, self._forget = 0.0, 1.0

    def record(self, u) -> None:
        """Take note of the command ``u`` just output (the newest of those y is scored
        against)."""
        self._commands[:-1] = self._commands[1:]
        self._commands[-1] = u

    def observe(self, y, h: float) -> int:
        """Score y against the commands recorded; return the delay to pair y with.

        Parameters
        ----------
        y : array_like (n,)
            The measurement of this call; a non-finite one is skipped (and the next change of
            y is not taken across it).
        h : float
            The step (s).
        """
        if h != self._step:
            self._step, self._forget = h, float(np.exp(-h / self.memory))
        z = np.asarray(y, dtype=float) / self.scale
        self.scored, self.energy = delay_information(
            self._information, self._fit, self._gram, self._Bn, self._commands, self._last, z,
            self.energy, self._forget)
        if not self.scored:
            return self.delay
        self.calls_scored += 1
        self._unfitted += h
        if self.confirmed and self._unfitted < self.memory / FITS_PER_MEMORY:
            return self.delay
        self._unfitted = 0.0
        self.scores = delay_scores(self._information, self._fit, self.energy)
        order = np.argsort(self.scores)
        best = int(order[0]) + 1
        rival = self.scores[self.delay - 1] if self.confirmed else self.scores[order[1]]
        if self.calls_scored >= self.calls_needed and self._stands_out(self.scores[best - 1],
                                                                        rival):
            self.delay, self.confirmed = best, True
        return self.delay

    @property
    def trusted(self) -> bool:
        """Whether the estimator may learn from the last call's y: scored, and the delay
        confirmed."""
        return self.scored and self.confirmed

    def _stands_out(self, score: float, rival: float) -> bool:
        return score < SWITCH_RATIO * rival and rival - score > SCORE_FLOOR * self.energy
