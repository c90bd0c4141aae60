"""Which measurements y the estimator may learn from: the guard of an Allocator FMU on its own.

The RLS of the effectiveness (:class:`~pan_fmu.adaptation.estimation.EffectivenessRLS`) trusts
y = B diag(u) w. Inside the paper's loop an observer computes it; an FMU on its own cannot know
whether anyone does. Two kinds of y would teach it something false:

* a **silent** y: exactly 0 in every component while the command that produced it, u, gives a
  regressor B diag(u) other than zero. That is what an input nobody connected reads (FMI inputs
  start at 0); an observer's y, noisy or carrying the current, is never exactly 0 under a
  nonzero command. Learnt from, it drives every estimate to 0 ("all actuators lost").
* an **implausible** y: larger than :data:`PLAUSIBLE_FACTOR` times the largest force the
  actuators can produce at full effectiveness, ``max_i sum_j |B_ij| max(|umin_j|, |umax_j|)``.
  A y of 1e308 overflows the update and turns the estimate into NaN for good.

:class:`GuardedAllocator` is the adaptive allocator with that guard: such a y is taken as no
measurement (as a NaN y is), so the estimate is frozen at its last value, and a notice says so
once, when y turns silent or implausible and when it carries a measurement again; the
estimate resumes from where it was. With ``adaptive`` off y is not read at all.

Examples
--------
>>> gate = MeasurementGate([[1.0, 1.0]], [-1.0, -1.0], [1.0, 1.0])
>>> gate.verdict([0.5, 0.5], [0.0]), gate.verdict([0.0, 0.0], [0.0]), gate.verdict([1, 0], [1e308])
('silent', None, 'implausible')
"""

from __future__ import annotations

import math

import numpy as np

from pan_fmu.adaptation.adaptive import AdaptiveAllocator

__all__ = ["PLAUSIBLE_FACTOR", "MeasurementGate", "GuardedAllocator"]

#: a y beyond this many times the largest attainable force is not a measurement
PLAUSIBLE_FACTOR = 1e3

_NOTICES = {
    "silent": "y is silent (exactly 0 under a nonzero command; is y connected?): the "
              "effectiveness estimate is frozen until y carries a measurement",
    "implausible": "y = {y} is beyond {bound:g}, {factor:g} times the largest force the actuators "
                   "can produce: the effectiveness estimate is frozen until y is plausible",
    None: "y carries a measurement again: the estimation resumes",
}


class MeasurementGate:
    """Classifies a measurement y of the force produced by the command u (see module doc).

    Parameters
    ----------
    B : array_like (n, m)
        Nominal control matrix.
    umin, umax : array_like (m,)
        Actuator bounds.
    """

    def __init__(self, B, umin, umax):
        self.B = np.asarray(B, dtype=float)
        reach = np.maximum(np.abs(np.asarray(umin, float)), np.abs(np.asarray(umax, float)))
        self.bound = PLAUSIBLE_FACTOR * float(np.max(np.abs(self.B) @ reach))

    def verdict(self, u, y) -> str | None:
        """``"silent"``, ``"implausible"`` or None (y is a measurement to learn from), for the
        y paired with the command u."""
        values = np.asarray(y, dtype=float).ravel().tolist()  # a few floats: Python is faster
        if not all(map(math.isfinite, values)):
            return None  # the estimator skips it itself
        if not any(values):
            return "silent" if (self.B * np.asarray(u, dtype=float)).any() else None
        return "implausible" if max(map(abs, values)) > self.bound else None


class GuardedAllocator(AdaptiveAllocator):
    """:class:`~pan_fmu.adaptation.adaptive.AdaptiveAllocator` whose estimator learns only from
    a y that :class:`MeasurementGate` admits; otherwise as the allocator it extends.

    Attributes
    ----------
    notices : list of (float, str)
        (t, message) of each change of the verdict on y; the FMU logs and clears them.
    """

    def __init__(self, B, umin, umax, **settings):
        super().__init__(B, umin, umax, **settings)
        self.gate = MeasurementGate(self.allocator.B, self.allocator.umin, self.allocator.umax)
        self.rejecting: str | None = None
        self.notices: list[tuple[float, str]] = []

    def _measurement(self, t: float, y):
        """As :meth:`AdaptiveAllocator._measurement`; a y the gate rejects, judged against the
        command it is paired with, counts as no measurement."""
        if self.adaptive:
            verdict = self.gate.verdict(self.command_of_y, y)
            if verdict != self.rejecting:
                y_text = np.array2string(np.asarray(y, dtype=float), precision=3)
                self.notices.append((t, _NOTICES[verdict].format(
                    y=y_text, bound=self.gate.bound, factor=PLAUSIBLE_FACTOR)))
                self.rejecting = verdict
            if verdict is not None:
                return np.full(self.n, np.nan)
        return super()._measurement(t, y)
