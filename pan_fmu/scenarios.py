"""The paper's two examples as frozen dataclasses: every parameter, its value, its source.

Values are the paper's where it prints them; the others are marked *assumption*
right where they are defined. ``scenario.blocks(allocator)`` builds the four blocks of the
closed loop (plant, observer, controller, allocator) and ``scenario.connections`` says how they
are wired, input <- output, with the FMU variable names; :mod:`pan_fmu.loop` steps them.

Examples
--------
>>> scenario = ScalarScenario()
>>> sorted(scenario.blocks("pinv"))
['allocator', 'controller', 'observer', 'plant']
>>> VesselScenario().steps
2000
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from pan_fmu.adaptation.adaptive import MEASUREMENT_DELAY, AdaptiveAllocator
from pan_fmu.adaptation.estimation import RLSSettings
from pan_fmu.blocks import whole_steps
from pan_fmu.control.positioning import DPController, Reference, paper_reference
from pan_fmu.control.scalar import ScalarController, SquareWave
from pan_fmu.plants.faults import FaultSchedule, scalar_faults, vessel_faults
from pan_fmu.plants.scalar import ScalarObserver, ScalarPlant
from pan_fmu.plants.vessel import (
    B_VESSEL,
    D_VESSEL,
    M_VESSEL,
    BisScaling,
    SupplyVessel,
    VesselObserver,
)

__all__ = ["ScalarScenario", "VesselScenario", "SCENARIOS", "ORDER"]

#: the Gauss-Seidel order, from the connection graph broken at the plant
ORDER = ("plant", "observer", "controller", "allocator")


class _Scenario:
    """What both scenarios share: step count, the allocator block, variants."""

    def replace(self, **changes):
        """A copy with some parameters changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    @property
    def steps(self) -> int:
        """Number of communication steps to ``stop_time``."""
        return whole_steps(self.stop_time, self.step)

    def make_allocator(self, allocator: str, algorithm: str | None = None, **options):
        """The adaptive allocator block with this scenario's B, bounds and estimator settings;
        its ``measurement_delay`` that of ``algorithm`` in this loop, or found from the data
        (``"auto"``, as the Allocator FMU's default) without one."""
        if algorithm is not None and algorithm not in MEASUREMENT_DELAY:
            raise ValueError(f"algorithm must be one of {sorted(MEASUREMENT_DELAY)}")
        return AdaptiveAllocator(
            self.B_matrix,
            self.umin,
            self.umax,
            method=allocator,
            adaptive=self.adaptive,
            rls=self.rls,
            excitation=self.excitation,
            excitation_period=self.excitation_period,
            measurement_delay=MEASUREMENT_DELAY.get(algorithm, "auto"),
            **options,
        )

    def blocks(self, allocator: str = "pan", algorithm: str = "gauss-seidel", **options) -> dict:
        """The four blocks, fresh, by SSP component name.

        Parameters
        ----------
        allocator : str
            Allocation strategy name (pan, pinv, rpi, direct, qp).
        algorithm : str
            ``gauss-seidel`` or ``jacobi``: sets the allocator's ``measurement_delay``.
        **options
            Passed to the allocation strategy.
        """
        return {
            "plant": self.make_plant(),
            "observer": self.make_observer(),
            "controller": self.make_controller(),
            "allocator": self.make_allocator(allocator, algorithm, **options),
        }


@dataclass(frozen=True)
class ScalarScenario(_Scenario):
    """Section 4.1: unstable scalar plant with three redundant actuators, faults (45).

    Paper values: A = 1.2, B = [1 1 1], |u_i| <= 5 (46), feedback gain -2.2, faults (45).
    """

    A: float = 1.2
    B: tuple[float, ...] = (1.0, 1.0, 1.0)
    umin: float = -5.0
    umax: float = 5.0
    gain: float = -2.2
    faults: FaultSchedule = field(default_factory=scalar_faults)
    x0: float = 0.0
    #: *assumption*: continuous plant, exact ZOH over a 0.1 s communication step (ours)
    step: float = 0.1
    #: *assumption*: stop at 500 s (the paper's figures' span)
    stop_time: float = 500.0
    #: *assumption*: square-wave reference +-2; the period 70 s puts the faults 5 s after a
    #: switch (175 s, 315 s), so each fault strikes a settled loop with 30 s before the next switch
    reference_amplitude: float = 2.0
    reference_period: float = 70.0
    adaptive: bool = True
    #: *assumption* (ours): the paper's RLS and its tuning; y is exact here, so fast forgetting
    #: is safe
    rls: RLSSettings = field(
        default_factory=lambda: RLSSettings("paper", forgetting=0.98, p0=1.0,
                                            jump_threshold=0.1)
    )
    #: *assumption* (ours): excitation 5% of the half-range (0.25), fundamental period 2 s
    excitation: float = 0.05
    excitation_period: float = 2.0
    #: metrics: |x - r| below which the loop has recovered; |w_hat - w| for "identified"
    recovery_tol: float = 0.05
    identification_tol: float = 0.05
    #: metrics: |x - x_twin| below which a fault's effect is over (the fault-free twin's x)
    deviation_tol: float = 0.05

    @property
    def B_matrix(self) -> np.ndarray:
        """B as the 1 x m matrix of the allocation problem."""
        return np.array([self.B], dtype=float)

    @property
    def reference(self) -> SquareWave:
        """r(t)."""
        return SquareWave(self.reference_amplitude, self.reference_period)

    @property
    def connections(self) -> dict[tuple[str, str], tuple[str, str]]:
        """(component, input) <- (component, output), with FMU base names."""
        return {
            ("plant", "u"): ("allocator", "u"),
            ("observer", "x"): ("plant", "x"),
            ("observer", "u"): ("allocator", "u"),
            ("controller", "x"): ("plant", "x"),
            ("allocator", "v"): ("controller", "v"),
            ("allocator", "y"): ("observer", "y"),
        }

    def make_plant(self) -> ScalarPlant:
        return ScalarPlant(self.A, self.B, self.x0, self.faults)

    def make_observer(self) -> ScalarObserver:
        return ScalarObserver(self.A, self.x0, len(self.B))

    def make_controller(self) -> ScalarController:
        return ScalarController(self.gain, self.A, self.reference)

    def tracked(self) -> dict[str, callable]:
        """Result field -> its reference r(t), for the tracking metrics."""
        reference = self.reference
        return {"plant.x": reference}

    def events(self) -> np.ndarray:
        """Instants where the reference or the faults switch, within the run."""
        half = 0.5 * self.reference_period
        switches = np.arange(half, self.stop_time, half)
        return np.union1d(switches, self.faults.times)


@dataclass(frozen=True, eq=False)
class VesselScenario(_Scenario):
    """Section 4.2: the supply vessel with six thrusters and ocean current, faults (56).

    Paper values: L = 76.2 m, m = 6.4e6 kg, M, D, C, J, B of (51)-(55), T_b^-1 = E_b = 1e-3 I,
    k_b = 0.2 (50), K_v = 0.75 I, K_eta = 0.063 I, Ts = 0.2785 s, reference (58), fault (56).
    """

    M: np.ndarray = field(default_factory=lambda: M_VESSEL.copy())
    D: np.ndarray = field(default_factory=lambda: D_VESSEL.copy())
    B: np.ndarray = field(default_factory=lambda: B_VESSEL.copy())
    scaling: BisScaling = field(default_factory=BisScaling)
    k_b: float = 0.2
    bias_rate: float = 1e-3
    bias_gain: float = 1e-3
    #: *assumption*: the current's white noise is seeded; same seed, same run bit for bit
    seed: int = 0
    faults: FaultSchedule = field(default_factory=vessel_faults)
    #: *assumption*: |u_j| <= 1, normalised thrust (ours). Confirmed with the real chain
    #: (PAN + RLS + excitation, seed 0): eta(557 s) = (1.925, 2.021, 3.142), a thrust saturated
    #: on 7.5% of the steps; without the current (1.999, 1.991, 3.127), 6.8% (a first check
    #: with the true W and no current: about 8%)
    umin: float = -1.0
    umax: float = 1.0
    K_v: float = 0.75
    K_eta: float = 0.063
    #: *assumption*: the set-points of (58) are in bis units (ours)
    reference: Reference = field(default_factory=paper_reference)
    step: float = 0.2785
    #: 2000 steps of 0.2785 s
    stop_time: float = 557.0
    #: *assumption* (ours): one RK4 step per communication step (0.1 bis), as in our first
    #: check of the scenario (no current, the true W given to PAN)
    substeps: int = 1
    adaptive: bool = True
    #: *assumption* (ours): the paper's RLS and its tuning. The observer's y carries the current
    #: k_b J^T b, as large as the thrust: the RLS also estimates it as a drifting bias
    #: (``estimate_bias``, ``bias_drift``); the eigenvalues of P stay in [1e-3, 10] (no wind-up
    #: along the directions the slow demand cannot tell from the bias)
    rls: RLSSettings = field(
        default_factory=lambda: RLSSettings(
            estimator="paper",
            forgetting=0.99,
            p0=10.0,
            p_min=1e-3,
            p_max=10.0,
            jump_threshold=0.3,
            jump_steps=3,
            estimate_bias=True,
            bias_drift=0.5,
        )
    )
    #: *assumption* (ours): excitation 10% of the half-range, fundamental period 20 steps
    excitation: float = 0.1
    excitation_period: float = 5.57
    #: metrics: |eta - eta_d| (bis) below which the vessel holds its set-point; |w_hat - w|.
    #: (57) has no integral action: the current leaves a steady offset of k_b b / (K_v K_eta),
    #: about 0.04 bis per 1e-2 of bias, hence 0.15 bis (11 m)
    recovery_tol: float = 0.15
    identification_tol: float = 0.1
    #: metrics: |eta - eta_twin| (bis, rad) below which a fault's effect is over. The twin has
    #: the same current, so no steady offset remains to allow for: 0.02 bis is 1.5 m
    deviation_tol: float = 0.02

    @property
    def B_matrix(self) -> np.ndarray:
        """B (3 x 6)."""
        return np.asarray(self.B, dtype=float)

    @property
    def connections(self) -> dict[tuple[str, str], tuple[str, str]]:
        """(component, input) <- (component, output), with FMU base names."""
        return {
            ("plant", "u"): ("allocator", "u"),
            ("observer", "eta"): ("plant", "eta"),
            ("observer", "nu"): ("plant", "nu"),
            ("observer", "u"): ("allocator", "u"),
            ("controller", "eta"): ("plant", "eta"),
            ("controller", "nu"): ("plant", "nu"),
            ("allocator", "v"): ("controller", "v"),
            ("allocator", "y"): ("observer", "y"),
            ("allocator", "psi"): ("plant", "eta[3]"),
        }

    def make_plant(self) -> SupplyVessel:
        return SupplyVessel(
            self.M,
            self.D,
            self.B,
            self.k_b,
            self.bias_rate,
            self.bias_gain,
            seed=self.seed,
            faults=self.faults,
            scaling=self.scaling,
            substeps=self.substeps,
        )

    def make_observer(self) -> VesselObserver:
        return VesselObserver(self.M, self.D, m=self.B_matrix.shape[1], scaling=self.scaling)

    def make_controller(self) -> DPController:
        return DPController(self.K_v, self.K_eta, self.reference)

    def tracked(self) -> dict[str, callable]:
        """Result field -> its reference, for the tracking metrics (eta[1..3])."""
        return {f"plant.eta[{k + 1}]": _axis(self.reference, k) for k in range(3)}

    def events(self) -> np.ndarray:
        """Instants where the reference or the faults switch, within the run."""
        switches = self.reference.times[self.reference.times > 0.0]
        return np.union1d(switches, self.faults.times)


class _axis:
    """One component of a vector reference, as a picklable callable."""

    def __init__(self, reference, index: int):
        self.reference, self.index = reference, index

    def __call__(self, t: float) -> float:
        return float(self.reference(t)[self.index])


#: scenario name -> class
SCENARIOS = {"scalar": ScalarScenario, "vessel": VesselScenario}
