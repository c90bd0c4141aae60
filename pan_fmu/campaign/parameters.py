"""A run's settings as FMU parameter values, by SSP component and structured variable name.

The FMUs of ``models/`` take the fault schedule of the plant as a fixed-size table
(:mod:`pan_fmu.fmi.slave_tables`: ``fault_count``, ``fault_time[k]``, ``fault_w[k,j]``,
``fault_stuck[k,j]``, ``fault_value[k,j]``), the vessel's reference as ``ref_count``,
``ref_time[k]``, ``ref_eta[k,i]``, the scalar reference as ``ref_amplitude`` and ``ref_period``,
the current's seed as the plant's ``seed``, and the allocation method, the estimator and its
settings and the pairing of y with u that the master's algorithm implies as the allocator's
``method``, ``adaptive``, ``rls_*`` (every field of the scenario's ``RLSSettings``: another
estimator brings its own settings), ``excitation`` and ``measurement_delay``.
Rows of a table beyond its count keep the archive's values: the FMU ignores them.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from pan_fmu.adaptation.adaptive import MEASUREMENT_DELAY
from pan_fmu.fmi.slave import element_names

ParameterValues = dict[str, dict[str, Any]]


def _table(name: str, values: np.ndarray, cast: type) -> dict[str, Any]:
    """Structured element names of ``values`` -> their values as ``cast``."""
    return {key: cast(values[index]) for key, index in element_names(name, values.shape)}


def fault_table(faults: Any) -> dict[str, Any]:
    """The plant's fault-table parameters of a :class:`~pan_fmu.plants.faults.FaultSchedule`.

    Examples
    --------
    >>> from pan_fmu.plants.faults import vessel_faults
    >>> table = fault_table(vessel_faults())
    >>> table["fault_count"], table["fault_time[1]"], table["fault_w[1,2]"]
    (1, 61.3, 0.0)
    """
    return {
        "fault_count": int(faults.times.size),
        **_table("fault_time", faults.times, float),
        **_table("fault_w", faults.w_table, float),
        **_table("fault_stuck", faults.stuck_table, bool),
        **_table("fault_value", faults.stuck_value_table, float),
    }


def reference_table(reference: Any) -> dict[str, Any]:
    """The DP controller's reference-table parameters of a
    :class:`~pan_fmu.control.positioning.Reference`."""
    return {
        "ref_count": int(reference.times.size),
        **_table("ref_time", reference.times, float),
        **_table("ref_eta", reference.points, float),
    }


def run_parameters(scenario: Any, allocator: str, algorithm: str) -> ParameterValues:
    """The FMU parameters of one run of ``scenario`` (a :mod:`pan_fmu.scenarios` object).

    Parameters
    ----------
    scenario : ScalarScenario or VesselScenario
        With the run's faults, seed, reference, ``adaptive`` and ``excitation``.
    allocator : str
        The allocation method.
    algorithm : {"gauss-seidel", "jacobi"}
        The master's algorithm (sets the allocator's ``measurement_delay``).

    Returns
    -------
    dict
        Component name -> variable name -> value.
    """
    values: ParameterValues = {
        "plant": fault_table(scenario.faults),
        "allocator": {"method": allocator, "adaptive": bool(scenario.adaptive),
                      **{f"rls_{f.name}": getattr(scenario.rls, f.name)
                         for f in dataclasses.fields(scenario.rls)},
                      "excitation": float(scenario.excitation),
                      "measurement_delay": MEASUREMENT_DELAY[algorithm]},
    }
    if hasattr(scenario, "seed"):
        values["plant"]["seed"] = int(scenario.seed)
        values["controller"] = reference_table(scenario.reference)
    else:
        values["controller"] = {"ref_amplitude": float(scenario.reference_amplitude),
                                "ref_period": float(scenario.reference_period)}
    return values
