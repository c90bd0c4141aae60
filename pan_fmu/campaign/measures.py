"""The campaign's per-run metrics: :func:`pan_fmu.metrics.summarize` on fixed columns.

:func:`pan_fmu.metrics.summarize` gives one recovery and one identification time per fault; a
campaign whose cases have different numbers of faults needs the same columns on every row, so
the per-fault times are reduced to the worst one and to counts of faults never recovered or never
identified (their time is ``inf``: still outside the tolerance at the end of the fault's window).
A case with no fault has nothing to recover: both times are 0.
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
#: metrics of :func:`pan_fmu.metrics.summarize` kept as they are
KEPT = ("violations", "max excess", "alloc err rms", "alloc err max", "w err final")
#: reductions of the per-fault times
REDUCED = ("recovery max (s)", "identified max (s)", "not recovered", "not identified")


def metric_names(scenario: str) -> tuple[str, ...]:
    """The metric columns of ``summary.csv`` for ``scenario``.

    Examples
    --------
    >>> metric_names("scalar")[:3]
    ('iae plant.x', 'recovery max (s)', 'identified max (s)')
    """
    return (*(f"iae {field}" for field, _, _ in TRACKED[scenario]), *REDUCED, *KEPT)


def headlines(scenario: str) -> tuple[Headline, ...]:
    """The metrics of the report: tracking error, recovery, bound violations, identification."""
    return (
        *(Headline(f"iae {field}", f"IAE {label}", unit) for field, label, unit in
          TRACKED[scenario]),
        Headline("recovery max (s)", "recovery time", "s"),
        Headline("violations", "bound violations", "commands"),
        Headline("identified max (s)", "identification time", "s"),
    )


def _worst(summary: dict[str, float], prefix: str) -> tuple[float, int]:
    times = np.array([v for k, v in summary.items() if k.startswith(prefix)], dtype=float)
    if times.size == 0:
        return 0.0, 0
    return float(times.max()), int(np.count_nonzero(np.isinf(times)))


def run_metrics(result: np.ndarray, scenario: Any, names: tuple[str, ...]) -> dict[str, float]:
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

    Returns
    -------
    dict
        Name -> value, exactly ``names``.
    """
    from pan_fmu.metrics import summarize

    full = summarize(result, scenario)
    recovery, not_recovered = _worst(full, "recovery ")
    identified, not_identified = _worst(full, "identified ")
    full.update({"recovery max (s)": recovery, "identified max (s)": identified,
                 "not recovered": not_recovered, "not identified": not_identified})
    return {name: float(full[name]) for name in names}
