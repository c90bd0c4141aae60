"""Which earlier command a measurement y belongs to: the measurement delay, found from the data.

The estimator learns w from pairs (u, y): y the force the plant produced under the command u.
In a co-simulation y reaches the allocator some calls after the command that produced it was
output: one call when the master runs plant, observer, controller and allocator in that order
(Gauss-Seidel), one more per link in a loop where every FMU reads its inputs from the last
exchange (Jacobi: three for plant -> observer -> controller -> allocator, two for
plant -> controller -> allocator), more with filters or delays of a user's own. Paired with the
wrong command, a healthy vehicle looks faulty and the estimate goes wrong.

:class:`DelayDetector` finds the delay d in 1..``max_delay`` as the one whose commands explain
the *changes* of y best: for each candidate it keeps

    J_d = sum_k lambda^(t - t_k) ||e_k,d||^2,
    e_k,d = diag(c)^-1 ((y_k - y_(k-1)) - B diag(w_hat) (u_(k-d) - u_(k-d-1)))

with the estimator's current w_hat, c the channels' reach
(:func:`~pan_fmu.adaptation.estimation.channel_scale`) and lambda a forgetting over ``memory``
seconds. Changes, not values, so that a slowly varying force the model does not hold (a current,
a stuck actuator's offset, a bias of the observer) cancels. The delay in use moves to the best
candidate when that one's J is below :data:`SWITCH_RATIO` of the current one's (and the
difference is above the level of exact data); while the commands stand still every candidate
explains y alike, and pairing with any of them teaches the estimator the same. The detector is
checked on every call, so a delay that changes (a master switched to another algorithm) is
followed.

Examples
--------
>>> B = np.array([[1.0, 1.0]])
>>> detector = DelayDetector(B, [-1.0, -1.0], [1.0, 1.0])
>>> commands = [np.array([np.sin(k), np.cos(2.0 * k)]) for k in range(12)]
>>> for k in range(3, 12):  # y is the force of the command output two calls earlier
...     delay = detector.observe(B @ commands[k - 2], commands[:k], np.ones(2), 0.01)
>>> delay
2
"""

from __future__ import annotations

import numpy as np

from pan_fmu.adaptation.estimation import channel_scale
from pan_fmu.compiled import jit, matvec

__all__ = ["DelayDetector", "MAX_AUTO_DELAY", "SWITCH_RATIO", "delay_scores"]

#: the largest delay the detector considers
MAX_AUTO_DELAY = 8
#: a candidate takes over when its score is below this fraction of the current delay's
SWITCH_RATIO = 0.25
#: scores closer than this (units of the channels' reach, squared) are a tie: exact data
SCORE_FLOOR = 1e-12
#: time constant (s) of the scores' forgetting
DETECTION_MEMORY = 2.0


@jit
def delay_scores(scores: np.ndarray, change: np.ndarray, Bn: np.ndarray, w: np.ndarray,
                 commands: np.ndarray, forget: float) -> None:
    """Update ``scores[d - 1]`` in place for every candidate delay d (see module doc).

    ``change`` is the scaled change of y, ``commands`` the last ``len(scores) + 1`` commands,
    the newest last. Compiled with the kernels (:mod:`pan_fmu.compiled`).
    """
    newest = commands.shape[0] - 1
    for d in range(1, scores.size + 1):
        step = commands[newest - d + 1] - commands[newest - d]
        error = change - matvec(Bn, w * step)
        scores[d - 1] = forget * scores[d - 1] + error.dot(error)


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
    """

    def __init__(self, B, umin, umax, max_delay: int = MAX_AUTO_DELAY,
                 memory: float = DETECTION_MEMORY, delay: int = 1):
        B = np.asarray(B, dtype=float)
        self.scale = channel_scale(B, umin, umax)
        self._Bn = B / self.scale[:, None]
        self.max_delay = int(max_delay)
        self.memory = float(memory)
        self.delay = int(delay)
        self.scores = np.zeros(self.max_delay)
        self._last = np.full(B.shape[0], np.nan)

    @property
    def commands_needed(self) -> int:
        """How many of the last commands :meth:`observe` reads."""
        return self.max_delay + 1

    def observe(self, y, commands, w_hat, h: float) -> int:
        """Score y against the last commands; return the delay to pair y with.

        Parameters
        ----------
        y : array_like (n,)
            The measurement of this call; a non-finite one is skipped (and the next change of
            y is not taken across it).
        commands : sequence of array_like (m,)
            The commands output so far, the newest last (at least :attr:`commands_needed`;
            fewer at the start are taken as zeros before the first).
        w_hat : array_like (m,)
            The effectiveness estimate before this call's update.
        h : float
            The step (s).
        """
        z = np.asarray(y, dtype=float) / self.scale
        if not np.isfinite(z).all():
            self._last[:] = np.nan
            return self.delay
        change, self._last = z - self._last, z
        if not np.isfinite(change).all():
            return self.delay
        recent = np.zeros((self.commands_needed, self._Bn.shape[1]))
        tail = list(commands)[-self.commands_needed:]
        if tail:
            recent[self.commands_needed - len(tail):] = tail
        delay_scores(self.scores, change, self._Bn, np.asarray(w_hat, dtype=float), recent,
                     float(np.exp(-h / self.memory)))
        best = int(np.argmin(self.scores)) + 1
        current = self.scores[self.delay - 1]
        if (best != self.delay and self.scores[best - 1] < SWITCH_RATIO * current
                and current - self.scores[best - 1] > SCORE_FLOOR):
            self.delay = best
        return self.delay
