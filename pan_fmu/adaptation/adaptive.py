"""The adaptive allocator block: an allocation strategy, RLS of w and null-space excitation.

This is what the Allocator FMU wraps (paper Figure 1, "control allocator" fed by the fault
identification). One ``step(t, h, v, y)``:

1. pairs y (the force the observer recovered for the last interval) with the command that was
   applied over that interval, ``measurement_delay`` outputs ago, and updates the RLS estimate
   w_hat (:class:`~pan_fmu.adaptation.estimation.EffectivenessRLS`, or with
   ``rls.estimator = "stuck"`` :class:`~pan_fmu.adaptation.stuck.StuckActuatorRLS`, which also
   estimates the positions s_hat of stuck actuators) if ``adaptive``;
2. allocates v - B s_hat with B diag(w_hat) (:func:`pan_fmu.allocation.make_allocator`): the
   force of the stuck actuators is taken as given, the others produce the rest (the paper's
   estimator has s_hat = 0: v itself);
3. adds the excitation along the null space of B diag(w_hat)
   (:class:`~pan_fmu.adaptation.estimation.NullSpaceExcitation`), within the bounds;
4. returns u, w_hat, the integer status (:data:`pan_fmu.allocation.STATUS_CODES`), the
   iterations and s_hat, the outputs at t + h.

``measurement_delay`` is how many outputs ago the command that produced a call's y was output.
It depends on the loop and on the master's algorithm (docs/estimation.md): under Gauss-Seidel
(plant -> observer -> controller -> allocator) the y read at t_k is that of [t_k-1, t_k] under
the output of the last call: delay 1. Under Jacobi each link delays by one step: 3 for that
loop, 2 for plant -> controller -> allocator. ``"auto"``, the default, finds it from the data
and follows it (:class:`~pan_fmu.adaptation.delay.DelayDetector`); an integer fixes it.
"""

from __future__ import annotations

from collections import deque
from typing import NamedTuple

import numpy as np

from pan_fmu.adaptation.delay import DelayDetector
from pan_fmu.adaptation.estimation import NullSpaceExcitation, RLSSettings
from pan_fmu.adaptation.fused import covers, fused_step
from pan_fmu.adaptation.stuck import make_estimator
from pan_fmu.allocation import STATUS_CODES, make_allocator
from pan_fmu.blocks import as_step

__all__ = ["AllocatorOutputs", "AdaptiveAllocator", "MEASUREMENT_DELAY", "MAX_DELAY",
           "check_delay"]

#: ``measurement_delay`` of the paper's loop (plant -> observer -> controller -> allocator) for
#: each master algorithm
MEASUREMENT_DELAY = {"gauss-seidel": 1, "jacobi": 3}
#: the largest ``measurement_delay`` that may be given
MAX_DELAY = 100


def check_delay(value, name: str = "measurement_delay") -> int | str:
    """``value`` as a measurement delay: ``"auto"`` or an integer in [1, :data:`MAX_DELAY`].

    Examples
    --------
    >>> check_delay(3), check_delay("auto")
    (3, 'auto')
    >>> check_delay(0)
    Traceback (most recent call last):
    ...
    ValueError: measurement_delay must be "auto" or an integer in [1, 100], got 0
    """
    if value == "auto" and isinstance(value, str):
        return value
    integral = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if not integral or not 1 <= value <= MAX_DELAY:
        raise ValueError(f'{name} must be "auto" or an integer in [1, {MAX_DELAY}], got '
                         f"{value!r}")
    return int(value)


class AllocatorOutputs(NamedTuple):
    """Outputs of :class:`AdaptiveAllocator`."""

    u: np.ndarray
    w_hat: np.ndarray
    status: int
    iterations: int
    s_hat: np.ndarray
    delay: int


class AdaptiveAllocator:
    """Allocation with on-line effectiveness estimation: ``step(t, h, v, y) -> outputs``.

    Parameters
    ----------
    B : array_like (n, m)
        Nominal control matrix.
    umin, umax : array_like (m,) or float
        Actuator bounds.
    method : str
        Allocation strategy for :func:`~pan_fmu.allocation.make_allocator`.
    adaptive : bool
        Update w_hat by RLS; if False, w_hat stays ``w0``.
    rls : RLSSettings, optional
        Estimator tuning, and which estimator (``rls.estimator``: ``"paper"`` or ``"stuck"``).
    excitation : float
        Amplitude of the null-space excitation, fraction of the half-range (0: off).
    excitation_period : float
        Fundamental period of the excitation (s).
    measurement_delay : int or "auto"
        How many outputs ago the u that produced the y of a call was output (see module doc);
        ``"auto"`` (the default) finds it from the data.
    w0 : array_like (m,), optional
        Initial estimate, default ones.
    **options
        Passed to the allocation strategy.

    Examples
    --------
    >>> alloc = AdaptiveAllocator([[1.0, 1.0, 1.0]], -5.0, 5.0, method="pinv")
    >>> out = alloc.step(0.0, 0.1, [3.0], [0.0])
    >>> out.u.round(6).tolist(), out.status
    ([1.0, 1.0, 1.0], 0)
    """

    def __init__(
        self,
        B,
        umin,
        umax,
        method: str = "pan",
        adaptive: bool = True,
        rls: RLSSettings | None = None,
        excitation: float = 0.0,
        excitation_period: float = 2.0,
        measurement_delay: int | str = "auto",
        w0=None,
        **options,
    ):
        self.allocator = make_allocator(method, B, umin, umax, **options)
        self.n, self.m = self.allocator.n, self.allocator.m
        self.adaptive = bool(adaptive)
        self.estimator = make_estimator(self.allocator.B, rls, w0,
                                        (self.allocator.umin, self.allocator.umax))
        self.excitation = NullSpaceExcitation(
            self.allocator.umin, self.allocator.umax, excitation, excitation_period,
            names=("excitation", "excitation_period"),
        )
        delay = check_delay(measurement_delay)
        #: the delay in use; with "auto" it follows the detector
        self.delay = 1 if delay == "auto" else delay
        self.detector = (DelayDetector(self.allocator.B, self.allocator.umin, self.allocator.umax)
                         if delay == "auto" and self.adaptive else None)
        #: the steps are made by one compiled call (:mod:`pan_fmu.adaptation.fused`): the same
        #: numbers as the step's calls one by one
        self.fused = self.adaptive and covers(self.allocator, self.estimator)
        start = np.zeros(self.m)
        kept = self.detector.max_delay if self.detector else self.delay
        #: the last commands output, the newest last
        self.history = deque([start] * kept, maxlen=kept)
        self._outputs = AllocatorOutputs(start, self.estimator.w, 0, 0, self.estimator.positions,
                                         self.delay)

    @property
    def method(self) -> str:
        """The allocation strategy's registry name."""
        return self.allocator.name

    @property
    def outputs(self) -> AllocatorOutputs:
        """Current outputs (u = 0, w_hat = w0, status 0 before the first step)."""
        return self._outputs

    @property
    def command_of_y(self) -> np.ndarray:
        """The command the y of the next call is paired with (that of ``delay`` outputs ago)."""
        return self.history[-self.delay]

    @property
    def w_hat(self) -> np.ndarray:
        """The current effectiveness estimate (a copy)."""
        return self.estimator.w

    def step(self, t: float, h: float, v, y, psi: float | None = None) -> AllocatorOutputs:
        """Read v, y and the heading psi at t; return the command for t + h.

        ``psi`` (rad) is used only by an estimator with ``bias_frame = "earth"``: the measured
        heading the vessel's y was recovered at (the plant's eta[3], which the observer and
        the controller read too; under Gauss-Seidel that of the end of y's interval, under
        Jacobi one step later, a yaw of at most r h off).
        """
        t, h = as_step(t, h)
        if self.detector is not None:
            delay = self.detector.observe(y, h)
            if delay != self.delay:  # what the estimator learnt was paired wrongly
                self.delay = delay
                self.estimator.reset_covariance()
        y = self._measurement(t, y)
        if self.fused:
            w_hat, result, u = fused_step(self.allocator, self.estimator, self.excitation,
                                          self.command_of_y, t + h, v, y)
        else:
            w_hat, result, u = self._parts_step(t, h, v, y, psi)
        s_hat = self.estimator.positions
        self.history.append(u)
        if self.detector is not None:
            self.detector.record(u)
        self._outputs = AllocatorOutputs(u, w_hat, STATUS_CODES[result.status], result.iterations,
                                         s_hat, self.delay)
        return self._outputs

    def _measurement(self, t: float, y):
        """The y the estimator learns from at t: y itself, or NaNs (no measurement) for a y
        whose delay the detector could not check (before the delay is confirmed, the first
        after a gap)."""
        if self.detector is not None and not self.detector.trusted:
            return np.full(self.n, np.nan)
        return y

    def _parts_step(self, t: float, h: float, v, y, psi: float | None):
        """``(w_hat, result, u)`` of :meth:`step`, its parts called one by one: the update,
        the allocation of v - B s_hat, the excitation."""
        # a copy of the estimate
        w_hat = (self.estimator.update(self.command_of_y, y, psi, h) if self.adaptive
                 else self.estimator.w)
        s_hat = self.estimator.positions
        if any(s_hat.tolist()):  # the stuck actuators' force is given: allocate the rest
            v = np.asarray(v, dtype=float) - self.allocator.B @ s_hat
        result = self.allocator.allocate(v, w_hat)
        u = result.u
        if self.excitation.enabled and result.status != "invalid-input":
            # along the null space of B diag(w_hat) the allocator has just used
            u, _ = self.excitation.excite(t + h, u, self.allocator.last_factorisation.null)
        return w_hat, result, u
