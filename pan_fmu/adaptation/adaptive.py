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

``measurement_delay`` depends on the master's algorithm (docs/closed-loop.md "Timing convention").
Under Gauss-Seidel (plant -> observer -> controller -> allocator) the y read at t_k is that of
[t_k, t_k+1] under the current output u(t_k), produced one call ago: delay 1. Under Jacobi each
link delays by one step: the observer's y read at t_k is that of [t_k-2, t_k-1], under the
output produced three calls ago: delay 3.
"""

from __future__ import annotations

from collections import deque
from typing import NamedTuple

import numpy as np

from pan_fmu.adaptation.estimation import NullSpaceExcitation, RLSSettings
from pan_fmu.adaptation.fused import covers, fused_step
from pan_fmu.adaptation.stuck import make_estimator
from pan_fmu.allocation import STATUS_CODES, make_allocator
from pan_fmu.blocks import as_step

__all__ = ["AllocatorOutputs", "AdaptiveAllocator", "MEASUREMENT_DELAY"]

#: ``measurement_delay`` for each master algorithm
MEASUREMENT_DELAY = {"gauss-seidel": 1, "jacobi": 3}


class AllocatorOutputs(NamedTuple):
    """Outputs of :class:`AdaptiveAllocator`."""

    u: np.ndarray
    w_hat: np.ndarray
    status: int
    iterations: int
    s_hat: np.ndarray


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
    measurement_delay : int
        How many outputs ago the u that produced the y of a call was output (see module doc).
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
        measurement_delay: int = 1,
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
        if int(measurement_delay) != measurement_delay or measurement_delay < 1:
            raise ValueError(f"measurement_delay must be an integer >= 1, got {measurement_delay}")
        #: the steps are made by one compiled call (:mod:`pan_fmu.adaptation.fused`): the same
        #: numbers as the step's calls one by one
        self.fused = self.adaptive and covers(self.allocator, self.estimator)
        start = np.zeros(self.m)
        self.history = deque([start] * int(measurement_delay), maxlen=int(measurement_delay))
        self._outputs = AllocatorOutputs(start, self.estimator.w, 0, 0, self.estimator.positions)

    @property
    def method(self) -> str:
        """The allocation strategy's registry name."""
        return self.allocator.name

    @property
    def outputs(self) -> AllocatorOutputs:
        """Current outputs (u = 0, w_hat = w0, status 0 before the first step)."""
        return self._outputs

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
        if self.fused:
            w_hat, result, u = fused_step(self.allocator, self.estimator, self.excitation,
                                          self.history[0], t + h, v, y)
        else:
            w_hat, result, u = self._parts_step(t, h, v, y, psi)
        s_hat = self.estimator.positions
        self.history.append(u)
        self._outputs = AllocatorOutputs(u, w_hat, STATUS_CODES[result.status], result.iterations,
                                         s_hat)
        return self._outputs

    def _parts_step(self, t: float, h: float, v, y, psi: float | None):
        """``(w_hat, result, u)`` of :meth:`step`, its parts called one by one: the update,
        the allocation of v - B s_hat, the excitation."""
        # a copy of the estimate
        w_hat = (self.estimator.update(self.history[0], y, psi) if self.adaptive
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
