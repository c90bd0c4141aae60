"""The over-actuated supply vessel of the paper's section 4.2 (model of Fossen), and its observer.

Everything here is in *bis* units (Fossen's normalisation (47)), except time at the interface of
the blocks, which is in seconds like every FMU of the project:

    eta = diag(L, L, 1) eta''              positions in vessel lengths, yaw in rad
    nu  = diag(sqrt(gL), sqrt(gL), sqrt(g/L)) nu''
    t   = sqrt(L/g) t''                    one bis time unit = sqrt(76.2 / 9.81) = 2.787 s

so the paper's sampling time 0.2785 s is 0.0999 bis units (0.1 bis to three digits) and its 557 s
are 200 bis units. The dynamics (48) with the matrices (51)-(55):

    d eta''/dt'' = J(psi) nu''
    M d nu''/dt'' + C(nu'') nu'' + D nu'' = B W u + k_b J(psi)^T b
    d b/dt''     = -T_b^-1 b + E_b q_b                              (49), (50)

State order surge, sway, yaw: B's first row holds the two main propellers. C(nu) (52) is the
rigid-body-plus-added-mass Coriolis matrix of M (skew-symmetric), written with the entries of M.

*Assumptions* (ours, SPEC 4.2): thrust is normalised, |u_j| <= 1; the bias starts at b = 0; the
white noise q_b has unit intensity and is band-limited to the communication step: one draw
N(0, I / h'') per step from ``numpy.random.default_rng(seed)``, held over the step (Simulink's
band-limited white noise). The same seed and step give the same current bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from pan_fmu.blocks import as_positive, as_scalar, as_step, as_vector
from pan_fmu.compiled import jit
from pan_fmu.plants.faults import FaultSchedule, vessel_faults
from pan_fmu.plants.scalar import ObserverOutputs

__all__ = [
    "BisScaling",
    "M_VESSEL",
    "D_VESSEL",
    "B_VESSEL",
    "VesselOutputs",
    "SupplyVessel",
    "VesselObserver",
    "rotation",
    "coriolis",
]

#: most RK4 steps per communication step (one step then costs about 40 ms)
MAX_SUBSTEPS = 1000
#: inertia with added mass, bis units (51)
M_VESSEL = np.array([[1.1274, 0.0, 0.0], [0.0, 1.8902, -0.0744], [0.0, -0.0744, 0.1278]])
#: linear damping, bis units (53)
D_VESSEL = np.array([[0.0414, 0.0, 0.0], [0.0, 0.1775, -0.0141], [0.0, -0.1073, 0.0568]])
#: thruster configuration, bis force per unit thrust (55)
B_VESSEL = 1e-3 * np.array(
    [
        [13.0, 13.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 11.6, 11.6, 6.0, 6.7],
        [0.0, 0.0, -4.6, -4.6, 2.7, 2.2],
    ]
)


@dataclass(frozen=True)
class BisScaling:
    """Fossen's bis normalisation (47) for a vessel of length L (m) under gravity g (m/s^2).

    Examples
    --------
    >>> bis = BisScaling()
    >>> round(bis.time, 4), round(0.2785 / bis.time, 4)
    (2.787, 0.0999)
    >>> bis.eta_to_si(np.array([2.0, 2.0, np.pi])).round(2)
    array([152.4 , 152.4 ,   3.14])
    """

    L: float = 76.2
    g: float = 9.81

    def __post_init__(self):
        as_positive("L", self.L)
        as_positive("g", self.g)

    @property
    def time(self) -> float:
        """Seconds per bis time unit, sqrt(L / g)."""
        return float(np.sqrt(self.L / self.g))

    @property
    def eta(self) -> np.ndarray:
        """SI per bis unit of eta: (L, L, 1)."""
        return np.array([self.L, self.L, 1.0])

    @property
    def nu(self) -> np.ndarray:
        """SI per bis unit of nu: (sqrt(gL), sqrt(gL), sqrt(g/L))."""
        speed = np.sqrt(self.g * self.L)
        return np.array([speed, speed, np.sqrt(self.g / self.L)])

    def eta_to_si(self, eta: np.ndarray) -> np.ndarray:
        """Positions in m and yaw in rad from bis eta''."""
        return self.eta * eta

    def nu_to_si(self, nu: np.ndarray) -> np.ndarray:
        """Velocities in m/s and rad/s from bis nu''."""
        return self.nu * nu


@jit
def rotation(psi: float) -> np.ndarray:
    """J(eta) of (54): body-fixed to earth-fixed rotation by the yaw angle psi."""
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@jit
def coriolis(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(nu) of (52), the skew-symmetric Coriolis-centripetal matrix of the inertia M.

    With M of (51) this is the printed [[0, 0, -1.8902 v + 0.0744 r], [0, 0, 1.1274 u],
    [1.8902 v - 0.0744 r, -1.1274 u, 0]], u = nu[0] surge, v = nu[1] sway, r = nu[2] yaw rate.
    """
    a = M[1, 1] * nu[1] + M[1, 2] * nu[2]
    b = M[0, 0] * nu[0]
    return np.array([[0.0, 0.0, -a], [0.0, 0.0, b], [a, -b, 0.0]])


@jit
def vessel_derivative(state, force, q, M, M_inv, D, k_b, bias_rate, bias_gain):
    """Right-hand side of (48)-(49) in bis time, for the thrust force B W u and noise q."""
    nu, b = state[3:6], state[6:9]
    J = rotation(state[2])
    rhs = force + k_b * (J.T @ b) - coriolis(M, nu) @ nu - D @ nu
    return np.concatenate((J @ nu, M_inv @ rhs, -bias_rate * b + bias_gain * q))


@jit
def vessel_rk4(state, dt, steps, force, q, M, M_inv, D, k_b, bias_rate, bias_gain):
    """``steps`` classical Runge-Kutta steps of length ``dt`` of (48)-(49), u and q held."""
    args = (force, q, M, M_inv, D, k_b, bias_rate, bias_gain)
    for _ in range(steps):
        k1 = vessel_derivative(state, *args)
        k2 = vessel_derivative(state + 0.5 * dt * k1, *args)
        k3 = vessel_derivative(state + 0.5 * dt * k2, *args)
        k4 = vessel_derivative(state + dt * k3, *args)
        state = state + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return state


class VesselOutputs(NamedTuple):
    """Outputs of :class:`SupplyVessel` in bis units, and the true effectiveness w (m,)."""

    eta: np.ndarray
    nu: np.ndarray
    w: np.ndarray


class SupplyVessel:
    """The 3-DOF supply vessel (48)-(55) with the current bias (49)-(50), faults (56).

    ``step(t, h, u)`` holds u over ``[t, t + h]`` (seconds) and integrates eta, nu and the bias b
    with fixed-step RK4 in bis time, ``substeps`` steps per communication step (split at fault
    instants).

    Parameters
    ----------
    M, D : array_like (3, 3)
        Inertia (51) and damping (53), bis units.
    B : array_like (3, m)
        Thruster configuration (55).
    k_b : float
        Gain of the current bias (50), 0.2.
    bias_rate, bias_gain : float
        Diagonal of T_b^-1 and of E_b (50), both 1e-3.
    eta0, nu0 : array_like (3,)
        Initial position and velocity, bis units.
    seed : int
        Seed of the current's white noise.
    faults : FaultSchedule, optional
        Default (56).
    scaling : BisScaling, optional
        L and g of the time conversion.
    substeps : int
        RK4 steps per communication step, 1 to :data:`MAX_SUBSTEPS`.

    Examples
    --------
    >>> vessel = SupplyVessel(seed=1)
    >>> out = vessel.step(0.0, 0.2785, np.ones(6))
    >>> bool(out.nu[0] > 0.0), out.w.tolist()
    (True, [1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    """

    def __init__(
        self,
        M=M_VESSEL,
        D=D_VESSEL,
        B=B_VESSEL,
        k_b: float = 0.2,
        bias_rate: float = 1e-3,
        bias_gain: float = 1e-3,
        eta0=(0.0, 0.0, 0.0),
        nu0=(0.0, 0.0, 0.0),
        seed: int = 0,
        faults: FaultSchedule | None = None,
        scaling: BisScaling | None = None,
        substeps: int = 1,
    ):
        self.M = _square("M", M)
        self.D = _square("D", D)
        self.B = np.array(B, dtype=float)
        if self.B.ndim != 2 or self.B.shape[0] != 3 or not np.all(np.isfinite(self.B)):
            raise ValueError(f"B must be a finite 3 x m matrix, got shape {self.B.shape}")
        self.m = self.B.shape[1]
        if np.linalg.cond(self.M) > 1e12:
            raise ValueError("M must be invertible (the inertia matrix (51)); it is singular or "
                             f"nearly so (condition number {np.linalg.cond(self.M):.3g})")
        self.M_inv = np.linalg.inv(self.M)
        self.k_b = as_scalar("k_b", k_b)
        self.bias_rate = as_scalar("bias_rate", bias_rate)
        self.bias_gain = as_scalar("bias_gain", bias_gain)
        self.faults = vessel_faults() if faults is None else faults
        if not isinstance(self.faults, FaultSchedule) or self.faults.m != self.m:
            raise ValueError(f"faults must be a FaultSchedule for {self.m} actuators")
        self.scaling = BisScaling() if scaling is None else scaling
        if not 1 <= int(substeps) <= MAX_SUBSTEPS:
            raise ValueError(f"substeps must be in [1, {MAX_SUBSTEPS}], got {substeps!r}")
        self.substeps = int(substeps)
        if isinstance(seed, bool) or int(seed) != seed or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.state = np.concatenate([as_vector("eta0", eta0, 3), as_vector("nu0", nu0, 3), [0] * 3])
        self._model = (self.M, self.M_inv, self.D, self.k_b, self.bias_rate, self.bias_gain)
        self.t = 0.0

    @property
    def eta(self) -> np.ndarray:
        """Position and yaw, bis units."""
        return self.state[0:3].copy()

    @property
    def nu(self) -> np.ndarray:
        """Body-fixed velocities, bis units."""
        return self.state[3:6].copy()

    @property
    def bias(self) -> np.ndarray:
        """The current bias b of (49) (earth-fixed)."""
        return self.state[6:9].copy()

    @property
    def outputs(self) -> VesselOutputs:
        """Current outputs: eta, nu (bis) and the true effectiveness w in force now."""
        return VesselOutputs(self.eta, self.nu, self.faults.effectiveness(self.t))

    def derivative(self, state: np.ndarray, force: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Right-hand side of (48)-(49) in bis time, for the thrust force B W u and noise q."""
        return vessel_derivative(state, force, q, *self._model)

    def step(self, t: float, h: float, u) -> VesselOutputs:
        """Hold ``u`` over ``[t, t + h]`` (s) and return the outputs at ``t + h``."""
        t, h = as_step(t, h)
        u = as_vector("u", u, self.m)
        h_bis = h / self.scaling.time
        q = self.rng.standard_normal(3) / np.sqrt(h_bis)
        state = self.state
        for start, length in self.faults.substeps(t, h):
            force = self.B @ self.faults.applied(start, u)
            dt = length / self.scaling.time / self.substeps
            state = vessel_rk4(state, dt, self.substeps, force, q, *self._model)
        self.state, self.t = state, t + h
        return self.outputs


def _square(name: str, value) -> np.ndarray:
    matrix = np.array(value, dtype=float)
    if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
        raise ValueError(f"{name} must be a finite 3 x 3 matrix, got shape {matrix.shape}")
    return matrix


class VesselObserver:
    """y over the last step from nu at both ends, with the nominal M, D and C(nu) of (48).

    Integrating (48) over the step with the trapezoidal rule:

        y = M (nu1 - nu0) / h'' + (D nu0 + C(nu0) nu0 + D nu1 + C(nu1) nu1) / 2

    which estimates the mean force B W u + k_b J^T b over the step. The current term is unknown to
    the observer and is part of its error, with the O(h^2) error of the quadrature; the plant's
    true B W u is never read.

    Parameters
    ----------
    M, D : array_like (3, 3)
        Nominal inertia and damping (bis).
    nu0 : array_like (3,)
        The measurement of nu before the first step (the plant's nu0).
    m : int
        Number of thrusters (length of the ``u`` input).
    scaling : BisScaling, optional
        For the step length in bis time.

    Examples
    --------
    >>> vessel, observer = SupplyVessel(bias_gain=0.0), VesselObserver()
    >>> u = np.full(6, 0.5)
    >>> out = vessel.step(0.0, 0.2785, u)
    >>> y = observer.step(0.0, 0.2785, out.eta, out.nu, u).y
    >>> bool(np.allclose(y, B_VESSEL @ u, atol=1e-6))
    True
    """

    def __init__(self, M=M_VESSEL, D=D_VESSEL, nu0=(0.0, 0.0, 0.0), m: int = 6, scaling=None):
        self.M = _square("M", M)
        self.D = _square("D", D)
        self.m = int(m)
        if self.m < 1:
            raise ValueError(f"m must be >= 1, got {m!r}")
        self.scaling = BisScaling() if scaling is None else scaling
        self.nu_prev = as_vector("nu0", nu0, 3)
        self._resistance_prev = self._resistance(self.nu_prev)  # that of nu_prev, kept
        self.y = np.zeros(3)

    @property
    def outputs(self) -> ObserverOutputs:
        """Current output y (zero before the first step)."""
        return ObserverOutputs(self.y.copy())

    def _resistance(self, nu: np.ndarray) -> np.ndarray:
        return self.D @ nu + coriolis(self.M, nu) @ nu

    def step(self, t: float, h: float, eta, nu, u) -> ObserverOutputs:
        """Take the measurements ``eta``, ``nu`` that end a step; return y over that step.

        ``eta`` and ``u`` are part of the FMU interface and are checked, but the quadrature needs
        only nu, so y does not depend on which u the master paired with the interval.
        """
        t, h = as_step(t, h)
        as_vector("eta", eta, 3)
        nu = as_vector("nu", nu, 3)
        as_vector("u", u, self.m)
        h_bis = h / self.scaling.time
        resistance = self._resistance(nu)
        drag = 0.5 * (self._resistance_prev + resistance)
        self.y = self.M @ (nu - self.nu_prev) / h_bis + drag
        self.nu_prev, self._resistance_prev = nu, resistance
        return self.outputs
