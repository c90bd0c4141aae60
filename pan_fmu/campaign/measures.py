"""The campaign's per-run metrics: :func:`pan_fmu.metrics.summarize` on fixed columns.

:func:`pan_fmu.metrics.summarize` gives, per fault, its effect against the run's fault-free
twin (peak and integral of the deviation, time back within tolerance) and one identification
time; a campaign whose cases have different numbers of faults needs the same columns on every
row, so the per-fault values are reduced to the worst one and to counts of faults whose effect
never ended or that were never identified (their time is ``inf``: still outside the tolerance at
the end of the fault's window), for the run's estimates as a whole and for the faulty
actuators' own (``actuator identified``). A case with no fault costs nothing: every value is 0.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pan_fmu.campaign.report import Headline

#: tracked result fields of each scenario (as in the scenarios' ``tracked()``) and their units
TRACKED = {
    "scalar": (("plant.x", "x", "s"),),
    "vessel": (("plant.eta[1]", "x", "bis s"), ("plant.eta[2]", "y", "bis s"),
               ("plant.eta[3]", "psi", "rad s")),
}
#: unit of the deviation from the fault-free twin (the worst tracked output)
DEVIATION_UNIT = {"scalar": "-", "vessel": "bis or rad"}
#: metrics of :func:`pan_fmu.metrics.summarize` kept as they are
KEPT = ("violations", "max excess", "alloc err rms", "alloc err max", "w err final")
#: reductions of the per-fault times
REDUCED = ("deviation peak max", "deviation iae max", "deviation back max (s)",
           "identified max (s)", "deviation not back", "not identified",
           "actuator identified max (s)", "actuator not identified")


def metric_names(scenario: str) -> tuple[str, ...]:
    """The metric columns of ``summary.csv`` for ``scenario``.

    Examples
    --------
    >>> metric_names("scalar")[:3]
    ('iae plant.x', 'deviation peak max', 'deviation iae max')
    """
    return (*(f"iae {field}" for field, _, _ in TRACKED[scenario]), *REDUCED, *KEPT)


def headlines(scenario: str) -> tuple[Headline, ...]:
    """The metrics of the report: tracking error, the faults' effect, bound violations,
    identification (of every estimate of the run, and of the faulty actuators' own)."""
    return (
        *(Headline(f"iae {field}", f"IAE {label}", unit) for field, label, unit in
          TRACKED[scenario]),
        Headline("deviation peak max", "fault's peak deviation", DEVIATION_UNIT[scenario]),
        Headline("deviation back max (s)", "fault's effect over after", "s"),
        Headline("violations", "bound violations", "commands"),
        Headline("identified max (s)", "identification time", "s"),
        Headline("actuator identified max (s)", "faulty actuator identified", "s"),
    )


def _worst(summary: dict[str, float], prefix: str) -> tuple[float, int]:
    times = np.array([v for k, v in summary.items() if k.startswith(prefix)], dtype=float)
    if times.size == 0:
        return 0.0, 0
    return float(times.max()), int(np.count_nonzero(np.isinf(times)))


def run_metrics(result: np.ndarray, scenario: Any, names: tuple[str, ...],
                twin: np.ndarray | None = None) -> dict[str, float]:
    """The campaign metrics ``names`` of one run's ``result`` (FMPy's format).

    Parameters
    ----------
    result : numpy.ndarray
        The run's trajectories: ``time``, ``controller.v[i]``, ``allocator.u[j]``,
        ``allocator.w_hat[j]``, ``plant.w[j]`` and the tracked outputs.
    scenario : ScalarScenario or VesselScenario
        The scenario the run simulated (faults, tolerances, bounds).
    names : tuple of str
        :func:`metric_names` of the scenario.
    twin : numpy.ndarray, optional
        The same run with the faults removed; needed when the scenario has faults.

    Returns
    -------
    dict
        Name -> value, exactly ``names``.

    Raises
    ------
    ValueError
        If the scenario has faults and no ``twin`` is given.
    """
    from pan_fmu.metrics import summarize

    if twin is None:
        if scenario.faults.times.size:
            raise ValueError("twin: a run with faults needs its fault-free twin")
        twin = result
    full = summarize(result, scenario, twin)
    peak, _ = _worst(full, "deviation peak ")
    integral, _ = _worst(full, "deviation iae ")
    back, not_back = _worst(full, "deviation back ")
    identified, not_identified = _worst(full, "identified ")
    own, own_not = _worst(full, "actuator identified ")
    full.update({"deviation peak max": peak, "deviation iae max": integral,
                 "deviation back max (s)": back, "identified max (s)": identified,
                 "deviation not back": not_back, "not identified": not_identified,
                 "actuator identified max (s)": own, "actuator not identified": own_not})
    return {name: float(full[name]) for name in names}
