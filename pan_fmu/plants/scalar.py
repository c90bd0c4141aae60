"""The paper's unstable scalar plant (section 4.1) and its observer.

The plant is dx/dt = A x + B W(t) u with A = 1.2, B = [1 1 1] (the paper's example after
Casavola & Garone), faults (45). *Assumption* (ours): the plant is continuous-time and
integrated exactly under a zero-order hold of u over each communication step (the closed form
of the matrix exponential of the augmented system, what python-control's ``c2d(..., "zoh")``
computes; a test checks they agree, and ``ScalarPlant.system`` gives the python-control
StateSpace; python-control itself is imported only there, so the FMUs need just NumPy). The
paper's discrete reading x(t+1) = 1.2 x + B W u with gain -2.2 would make the closed loop
x(t+1) = -x(t) only marginally stable.

The blocks share the contract of docs/closed-loop.md "Timing convention" (see
:mod:`pan_fmu.blocks`); the controller that closes the loop is
:class:`pan_fmu.control.scalar.ScalarController`:

* :class:`ScalarPlant` ``step(t, h, u) -> (x, w)``
* :class:`ScalarObserver` ``step(t, h, x, u) -> (y,)``: y = B W u over the last interval, recovered
  exactly from two measurements of x by inverting the nominal ZOH model.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from pan_fmu.blocks import as_scalar, as_step, as_vector
from pan_fmu.plants.faults import FaultSchedule, scalar_faults

__all__ = [
    "ScalarPlant",
    "ScalarObserver",
    "PlantOutputs",
    "ObserverOutputs",
    "zoh",
]


class PlantOutputs(NamedTuple):
    """Outputs of :class:`ScalarPlant`: the state x and the true effectiveness w (m,)."""

    x: float
    w: np.ndarray


class ObserverOutputs(NamedTuple):
    """Outputs of an observer: y (n,), the generalised force achieved over the last step."""

    y: np.ndarray


def zoh(A: float, B: np.ndarray, h: float) -> tuple[float, np.ndarray]:
    """Exact zero-order-hold discretisation of dx/dt = A x + B u over a step h.

    For a scalar A the exponential of the augmented matrix [[A, B], [0, 0]] h, which
    ``control.c2d(sys, h, "zoh")`` computes by SciPy's ``expm``, has the closed form
    ``Ad = exp(A h)``, ``Bd = (exp(A h) - 1) / A * B`` (``h B`` for A = 0), evaluated here with
    ``exp`` and ``expm1``: the same numbers to the last bit or two, without a LAPACK call
    (which in OpenBLAS wakes a worker thread that then spins on a second core).

    Returns
    -------
    Ad : float
        exp(A h).
    Bd : ndarray (m,)
        (exp(A h) - 1) / A * B.

    Examples
    --------
    >>> Ad, Bd = zoh(1.2, np.ones(3), 0.1)
    >>> round(Ad, 6), np.round(Bd, 6)
    (1.127497, array([0.106247, 0.106247, 0.106247]))
    """
    B = np.reshape(np.asarray(B, dtype=float), -1)
    gain = math.expm1(A * h) / A if A != 0.0 else h
    return math.exp(A * h), gain * B


class _ZohCache:
    """(Ad, Bd) per step length, so a block never rediscretises for a step length seen before."""

    def __init__(self, A: float, B: np.ndarray):
        self.A, self.B = A, B
        self._table: dict[float, tuple[float, np.ndarray]] = {}

    def __call__(self, h: float) -> tuple[float, np.ndarray]:
        if h not in self._table:
            self._table[h] = zoh(self.A, self.B, h)
        return self._table[h]


class ScalarPlant:
    """The unstable scalar plant dx/dt = A x + B W(t) u, exact under ZOH (paper (6), (45)).

    Parameters
    ----------
    A : float
        State coefficient (1.2 in the paper).
    B : array_like, shape (m,)
        Input row ([1, 1, 1]).
    x0 : float
        Initial state.
    faults : FaultSchedule, optional
        Effectiveness and stuck actuators over time; default (45). Steps are split at fault
        instants inside them, so the result does not depend on where faults fall in the grid.

    Examples
    --------
    >>> plant = ScalarPlant(x0=1.0)
    >>> plant.outputs.x
    1.0
    >>> round(plant.step(0.0, 0.1, np.zeros(3)).x, 6)
    1.127497
    """

    def __init__(self, A: float = 1.2, B=(1.0, 1.0, 1.0), x0: float = 0.0, faults=None):
        self.A = as_scalar("A", A)
        self.B = as_vector("B", B)
        self.m = self.B.size
        self.faults = scalar_faults() if faults is None else faults
        if not isinstance(self.faults, FaultSchedule) or self.faults.m != self.m:
            raise ValueError(f"faults must be a FaultSchedule for {self.m} actuators")
        self.x = as_scalar("x0", x0)
        self.t = 0.0
        self._zoh = _ZohCache(self.A, self.B)

    @property
    def system(self):
        """The healthy plant as a continuous-time python-control ``StateSpace`` (output x)."""
        import control

        return control.ss(self.A, self.B.reshape(1, -1), 1.0, 0.0)

    @property
    def outputs(self) -> PlantOutputs:
        """Current outputs: x and the true effectiveness w in force now."""
        return PlantOutputs(self.x, self.faults.effectiveness(self.t))

    def step(self, t: float, h: float, u) -> PlantOutputs:
        """Hold ``u`` over ``[t, t + h]`` and return the outputs at ``t + h``."""
        t, h = as_step(t, h)
        u = as_vector("u", u, self.m)
        x = self.x
        for start, length in self.faults.substeps(t, h):
            Ad, Bd = self._zoh(length)
            x = Ad * x + float(Bd @ self.faults.applied(start, u))
        self.x, self.t = x, t + h
        return self.outputs


class ScalarObserver:
    """y over the last step from two measurements of x, inverting the nominal ZOH model exactly.

    With x(t + h) = exp(A h) x(t) + (exp(A h) - 1)/A * y, y = B W u being the force achieved over
    the step, ``y = (x(t + h) - exp(A h) x(t)) A / (exp(A h) - 1)``. Only A (the nominal model) and
    the measurements enter; never the plant's B W u.

    Parameters
    ----------
    A : float
        Nominal state coefficient.
    x0 : float
        The measurement before the first step (the plant's x0).
    m : int
        Number of actuators (length of the ``u`` input).

    Examples
    --------
    >>> plant, observer = ScalarPlant(x0=0.5), ScalarObserver(x0=0.5)
    >>> x = plant.step(0.0, 0.1, [1.0, 1.0, 1.0]).x
    >>> np.round(observer.step(0.0, 0.1, x, [1.0, 1.0, 1.0]).y, 12)
    array([3.])
    """

    def __init__(self, A: float = 1.2, x0: float = 0.0, m: int = 3):
        self.A = as_scalar("A", A)
        self.m = int(m)
        if self.m < 1:
            raise ValueError(f"m must be >= 1, got {m!r}")
        self.x_prev = as_scalar("x0", x0)
        self.y = np.zeros(1)
        self._zoh = _ZohCache(self.A, np.ones(1))

    @property
    def outputs(self) -> ObserverOutputs:
        """Current output y (zero before the first step)."""
        return ObserverOutputs(self.y.copy())

    def step(self, t: float, h: float, x: float, u) -> ObserverOutputs:
        """Take the measurement ``x`` that ends a step of length ``h``; return y over that step.

        ``u`` (the allocator's command, part of the FMU interface) is checked but not needed: the
        exact inversion uses the measurements only, so y is the same whichever u the master
        paired with the interval (Gauss-Seidel or Jacobi).
        """
        as_step(t, h)
        x = as_scalar("x", x)
        as_vector("u", u, self.m)
        Ad, Bd = self._zoh(h)
        self.y = np.array([(x - Ad * self.x_prev) / Bd[0]])
        self.x_prev = x
        return self.outputs
