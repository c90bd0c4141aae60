"""The settings of one run: scenario, allocator, adaptation, excitation, seed, faults, reference.

:class:`RunSettings` checks every choice where it is given (a ValueError names the setting) and
turns it into FMU parameters (allocator ``method``, ``adaptive``, ``excitation``; plant ``seed``
and fault table; controller reference) and master arguments (``stop_time``, ``algorithm``).

Examples
--------
>>> settings = RunSettings("vessel", "qp", seed=3, stop_time=27.85)
>>> settings.parameters()["allocator"]["method"]
'qp'
>>> RunSettings("scalar", "lp")
Traceback (most recent call last):
...
ValueError: allocator must be one of pan, pinv, rpi, direct, qp, not 'lp'
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

from pan_fmu.adaptation.estimation import BIAS_FRAMES, ESTIMATORS
from pan_fmu.allocation import ALLOCATORS as _STRATEGIES
from pan_fmu.blocks import whole_steps
from pan_fmu.build import ROOT
from pan_fmu.campaign.config import FAULT_KINDS, REFERENCE_KEYS
from pan_fmu.campaign.runners import estimator_changes, fault_schedule, reference_changes
from pan_fmu.campaign.sampling import Fault
from pan_fmu.fmi.integer import check_integer
from pan_fmu.loop import ALGORITHMS
from pan_fmu.scenarios import SCENARIOS, ScalarScenario, VesselScenario

#: the allocation methods, in the order of the figures' columns
ALLOCATORS = tuple(_STRATEGIES)
#: default folder of ``pan-fmu build``'s FMUs and scenario archives (the project's build/)
BUILD_DIR = ROOT / "build"
#: largest resolution of the figures (a 10 x 6 inch figure is then 6000 x 3600 pixels)
MAX_DPI = 600


@dataclass(frozen=True)
class RunSettings:
    """One co-simulation: a scenario, an allocator and the user's options.

    Parameters
    ----------
    scenario : {"scalar", "vessel"}
        The paper's example 4.1 or 4.2.
    allocator : {"pan", "pinv", "rpi", "direct", "qp"}
        The allocation method of the allocator FMU.
    adaptive : bool, optional
        RLS estimation of the effectiveness on (default) or off (the estimate then stays at its
        start value, W = I).
    excitation : float, optional
        Amplitude of the null-space excitation; default the scenario's; 0 turns it off.
    seed : int, optional
        Seed of the ocean current's noise (vessel; the scalar scenario has no noise).
    stop_time : float, optional
        End of the run (s); default the scenario's (500 s scalar, 557 s vessel). It is rounded
        to a whole number of communication steps.
    algorithm : {"gauss-seidel", "jacobi"}, optional
        The master's ordering of the FMUs in a step.
    faults : tuple of Fault, optional
        The plant's faults (the campaign's :class:`~pan_fmu.campaign.sampling.Fault`, actuators
        1-based); they replace the scenario's schedule ((45) scalar, (56) vessel). Default
        None: the scenario's.
    reference : tuple of (str, float), optional
        Reference overrides ``(key, value)``, keys of
        :data:`~pan_fmu.campaign.config.REFERENCE_KEYS` (scalar ``amplitude``, ``period``;
        vessel ``x``, ``y``, ``psi``: the final set-point), as in a campaign.
    estimator : str, optional
        The allocator's estimator, one of :data:`~pan_fmu.adaptation.estimation.ESTIMATORS`:
        ``"paper"`` (default: the scenario's own RLS and tuning), ``"stuck"``
        (docs/stuck-actuators.md) or ``"stabilised"`` (the estimator exported allocators use
        by default, with its defaults; docs/estimation.md).
    bias_frame : str, optional
        The frame of the estimator's bias, one of
        :data:`~pan_fmu.adaptation.estimation.BIAS_FRAMES`: ``"body"`` (default, the paper's)
        or ``"earth"`` (the vessel's current fixed in the earth frame; the vessel only).

    Examples
    --------
    >>> faults = (Fault.from_token("3:effectiveness:0@4"), Fault.from_token("1:stuck:2.5@6"))
    >>> model = RunSettings("scalar", faults=faults, reference=(("amplitude", 1.5),)).model
    >>> model.faults.times.tolist(), model.reference_amplitude
    ([4.0, 6.0], 1.5)
    """

    scenario: str
    allocator: str = "pan"
    adaptive: bool = True
    excitation: float | None = None
    seed: int = 0
    stop_time: float | None = None
    algorithm: str = "gauss-seidel"
    faults: tuple[Fault, ...] | None = None
    reference: tuple[tuple[str, float], ...] = ()
    estimator: str = "paper"
    bias_frame: str = "body"

    def __post_init__(self) -> None:
        _check_choice("scenario", self.scenario, tuple(SCENARIOS))
        _check_choice("allocator", self.allocator, ALLOCATORS)
        _check_choice("algorithm", self.algorithm, ALGORITHMS)
        _check_choice("estimator", self.estimator, ESTIMATORS)
        _check_choice("bias_frame", self.bias_frame, BIAS_FRAMES)
        if self.bias_frame == "earth" and self.scenario != "vessel":
            raise ValueError(f"bias_frame 'earth' needs a heading: the vessel only, not "
                             f"{self.scenario!r}")
        if self.excitation is not None and not 0 <= self.excitation <= 1:
            raise ValueError(f"excitation must be in [0, 1] (a fraction of the half-range), "
                             f"not {self.excitation!r}")
        check_integer("seed", self.seed, low=0)  # the plant FMU's Integer parameter
        if self.stop_time is not None and not (math.isfinite(self.stop_time)
                                               and self.stop_time > 0):
            raise ValueError(f"stop_time must be a finite number > 0 (s), not {self.stop_time!r}")
        for key, value in self.reference:
            _check_choice("reference key", key, REFERENCE_KEYS[self.scenario])
            if not math.isfinite(value):
                raise ValueError(f"reference {key} must be a finite number, not {value!r}")
        base = SCENARIOS[self.scenario]()
        for fault in self.faults or ():
            _check_fault(fault, base.B_matrix.shape[1], base.umin, base.umax)
        from pan_fmu.fmi.slave_tables import FAULT_ROWS

        if self.faults is not None and self.model.faults.times.size > FAULT_ROWS:
            raise ValueError(f"faults: the plant FMU's fault table has {FAULT_ROWS} rows, "
                             f"{self.model.faults.times.size} distinct fault times given")
        self.model.tracked()  # builds the schedule and the reference: their own checks run

    @property
    def model(self) -> ScalarScenario | VesselScenario:
        """The library's scenario with these settings (reference, bounds, faults, metrics)."""
        base = SCENARIOS[self.scenario]()
        changes: dict[str, object] = {"adaptive": self.adaptive,
                                      "stop_time": self.steps * base.step}
        if self.excitation is not None:
            changes["excitation"] = self.excitation
        changes.update(estimator_changes(base, self.estimator, self.bias_frame))
        if "seed" in {f.name for f in dataclasses.fields(base)}:
            changes["seed"] = self.seed
        if self.faults is not None:
            changes["faults"] = fault_schedule(self.faults, base.B_matrix.shape[1])
        changes.update(reference_changes(self.scenario, self.reference))
        return base.replace(**changes)

    @property
    def steps(self) -> int:
        """Number of communication steps of the run (at least one)."""
        base = SCENARIOS[self.scenario]()
        stop = base.stop_time if self.stop_time is None else self.stop_time
        return whole_steps(stop, base.step)

    def parameters(self) -> dict[str, dict[str, object]]:
        """FMU parameter values of this run, by component then variable.

        The allocator's ``method``, ``adaptive``, ``excitation`` and the ``measurement_delay``
        the master's algorithm implies; the plant's fault table and (vessel) current ``seed``;
        the controller's reference (:func:`pan_fmu.campaign.parameters.run_parameters`).
        """
        from pan_fmu.campaign.parameters import run_parameters

        return run_parameters(self.model, self.allocator, self.algorithm)

    def describe(self) -> dict[str, object]:
        """The settings as a table for the report (the faults and reference when given)."""
        model = self.model
        table: dict[str, object] = {
            "scenario": self.scenario, "allocator": self.allocator,
            "adaptive (RLS)": self.adaptive, "estimator": self.estimator,
            "bias frame": self.bias_frame,
            "excitation": float(model.excitation),
            "seed": self.seed if self.scenario == "vessel" else "- (no noise)",
            "stop time [s]": round(model.stop_time, 9), "step [s]": model.step,
            "algorithm": self.algorithm}
        if self.faults is not None:
            table["faults"] = " ".join(f.token() for f in self.faults) or "none"
        if self.reference:
            table["reference"] = " ".join(f"{k}={v:.12g}" for k, v in self.reference)
        return table


def _check_choice(name: str, value: object, choices: Sequence[str]) -> None:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}, not {value!r}")


def _check_fault(fault: Fault, m: int, umin: float, umax: float) -> None:
    """A fault the plant can take: actuator in 1..m, onset >= 0, an effectiveness fault's w in
    [0, 1] (equation (6)), a stuck position within the bounds."""
    token = fault.token()
    _check_choice(f"fault {token}: kind", fault.kind, FAULT_KINDS)
    if not 1 <= fault.actuator <= m:
        raise ValueError(f"fault {token}: actuator must be in 1..{m}, not {fault.actuator}")
    if not (math.isfinite(fault.time) and fault.time >= 0):
        raise ValueError(f"fault {token}: time must be a finite number >= 0 (s)")
    low, high = (0.0, 1.0) if fault.kind == "effectiveness" else (umin, umax)
    if not low <= fault.value <= high:
        raise ValueError(f"fault {token}: {fault.kind} value must be in [{low:g}, {high:g}], "
                         f"not {fault.value:g}")
