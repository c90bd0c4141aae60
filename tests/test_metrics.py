"""Metrics on hand-made results in FMPy's format (known answers)."""

from __future__ import annotations

import numpy as np
import pytest

from pan_fmu.metrics import (
    allocation_error,
    bound_violations,
    columns,
    fault_peaks,
    identification_times,
    settle_time,
    tracking_iae,
)


def _result(**fields):
    time = np.arange(0.0, 10.01, 0.5)
    dtype = [("time", float)] + [(name, float) for name in fields]
    result = np.zeros(time.size, dtype=dtype)
    result["time"] = time
    for name, values in fields.items():
        result[name] = values(time) if callable(values) else values
    return result


def test_tracking_iae_of_a_ramp_and_its_window():
    result = _result(**{"plant.x": lambda t: t})
    assert tracking_iae(result, {"plant.x": lambda t: 0.0}) == {"plant.x": pytest.approx(50.0)}
    window = tracking_iae(result, {"plant.x": lambda t: 0.0}, (0.0, 2.0))
    assert window["plant.x"] == pytest.approx(2.0)


def test_settle_time_cases():
    t = np.arange(10.0)
    assert settle_time(t, np.zeros(10), 0.0, 10.0, 0.1) == 0.0
    assert settle_time(t, np.ones(10), 0.0, 10.0, 0.1) == np.inf
    error = np.where(t < 4, 1.0, 0.0)
    assert settle_time(t, error, 2.0, 10.0, 0.1) == 2.0


def test_allocation_error_and_violations():
    fields = {"controller.v[1]": 3.0, "allocator.u[1]": 1.0, "allocator.u[2]": 4.0}
    fields |= {"plant.w[1]": 1.0, "plant.w[2]": 0.5}
    result = _result(**fields)
    assert allocation_error(result, [[1.0, 1.0]]) == pytest.approx(np.zeros(result.size))
    assert bound_violations(result, -2.0, 2.0) == (result.size, 2.0)
    assert bound_violations(result, -5.0, 5.0) == (0, 0.0)
    with pytest.raises(ValueError, match="controller.u"):
        columns(result, "controller.u")


def test_identification_and_peaks_per_fault():
    fields = {"allocator.w_hat[1]": lambda t: np.where(t < 3.0, 1.0, 0.0), "plant.w[1]": 0.0}
    fields |= {"plant.x": lambda t: np.where((t >= 2.0) & (t < 3.0), 0.7, 0.0)}
    result = _result(**fields)
    assert identification_times(result, [2.0, 6.0], 0.05) == [1.0, 0.0]
    assert fault_peaks(result, {"plant.x": lambda t: 0.0}, [2.0, 6.0], [2.0, 6.0]) == [0.7, 0.0]
