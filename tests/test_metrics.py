"""Metrics on hand-made results in FMPy's format (known answers)."""

from __future__ import annotations

import numpy as np
import pytest

from pan_fmu.campaign.measures import metric_names, run_metrics
from pan_fmu.metrics import (
    actuator_identification_times,
    allocation_error,
    bound_violations,
    columns,
    fault_effects,
    fault_peaks,
    identification_times,
    settle_time,
    summarize,
    tracking_iae,
    twin_deviation,
)
from pan_fmu.plants.faults import FaultEvent, FaultSchedule
from pan_fmu.scenarios import ScalarScenario


def _result(time=None, **fields):
    time = np.arange(0.0, 10.01, 0.5) if time is None else time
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


def _stuck_then_lost(s_hat_1, w_hat_1=lambda t: np.where(t < 4.0, 1.0, 0.0)):
    """Actuator 1 stuck at 0.3 (effectiveness 0.5: position 0.15) at 2 s, actuator 2 lost to
    0.5 at 7 s; actuator 2's w_hat, healthy until 7 s, sits at 0.8 from 3 s: the run's
    estimates as a whole are never within 0.1 before the second fault."""
    faults = FaultSchedule.from_events(2, [FaultEvent(2.0, 0, 0.5, stuck_at=0.3),
                                           FaultEvent(7.0, 1, 0.5)])
    result = _result(**{"allocator.w_hat[1]": w_hat_1, "allocator.s_hat[1]": s_hat_1,
                        "allocator.w_hat[2]": lambda t: np.where(t < 3.0, 1.0, 0.55),
                        "allocator.s_hat[2]": 0.0})
    return result, faults


def test_a_stuck_actuator_is_identified_by_its_own_estimates_before_a_second_fault():
    """Its w_hat at 0 from 4 s and its s_hat at the position w s = 0.15 from 5 s: identified
    3 s after the stick, though the healthy actuator 2 keeps the run unidentified (inf)."""
    result, faults = _stuck_then_lost(lambda t: np.where(t < 5.0, 0.0, 0.15))
    assert identification_times(result, [2.0, 7.0], 0.1, faults) == [np.inf, 0.0]
    assert actuator_identification_times(result, [2.0, 7.0], 0.1, faults) == [{0: 3.0},
                                                                              {1: 0.0}]
    # the position is what counts too, in units of the bound: 0.3 is the stuck value, not the
    # position w s; with a bound of 2 its error 0.15 is within 0.1 of it
    wrong = _stuck_then_lost(lambda t: np.where(t < 5.0, 0.0, 0.3))[0]
    assert actuator_identification_times(wrong, [2.0, 7.0], 0.1, faults)[0] == {0: np.inf}
    assert actuator_identification_times(wrong, [2.0, 7.0], 0.1, faults, 2.0)[0] == {0: 2.0}
    # within the tolerance for good: a w_hat back at 1 over 5.5-6 s resets the time
    relapse = _stuck_then_lost(lambda t: np.where(t < 5.0, 0.0, 0.15),
                               lambda t: np.where((t < 4.0) | ((t >= 5.5) & (t < 6.5)), 1, 0.0))
    assert actuator_identification_times(relapse[0], [2.0, 7.0], 0.1, faults)[0] == {0: 4.5}
    # reached only after the second fault: never identified
    late = _stuck_then_lost(lambda t: np.where(t < 7.5, 0.0, 0.15))[0]
    assert actuator_identification_times(late, [2.0, 7.0], 0.1, faults)[0] == {0: np.inf}
    assert actuator_identification_times(late, [2.0], 0.1, faults) == [{0: 5.5}]
    with pytest.raises(ValueError, match="fault_times"):
        actuator_identification_times(result, [2.5], 0.1, faults)


def _scalar_run(scenario: ScalarScenario, stop: float) -> np.ndarray:
    """A run of the scalar scenario to ``stop`` that tracks perfectly and never identifies
    the faults (w_hat stays 1 while the plant's w changes at each fault)."""
    time = np.arange(round(stop / scenario.step) + 1) * scenario.step
    fields = {"plant.x": lambda t: np.array([scenario.reference(s) for s in t]),
              "controller.v[1]": 0.0}
    for j in (1, 2, 3):
        fields |= {f"allocator.u[{j}]": 0.0, f"allocator.w_hat[{j}]": 1.0,
                   f"plant.w[{j}]": lambda t, j=j: [scenario.faults.effectiveness(s)[j - 1]
                                                    for s in t]}
    return _result(time, **fields)


@pytest.mark.parametrize(("stop", "reported"), [(100.0, 0), (180.0, 0), (180.5, 1), (320.0, 1),
                                                (320.1, 2)])
def test_summarize_leaves_out_the_faults_outside_the_run(stop, reported):
    """Faults (45) at 180 s and 320 s: one at or after the last row is not in the run (not
    'recovered in 0 s'); one before it is, and here is never identified (inf)."""
    scenario = ScalarScenario().replace(stop_time=stop)
    result = _scalar_run(scenario, stop)
    summary = summarize(result, scenario, twin=result)
    per_fault = [key.rsplit(" ", 1)[0] if key.endswith(")") else key for key in summary
                 if key.split()[0] in ("deviation", "tracking", "identified", "actuator")]
    assert per_fault == [f"{name} {k}" for k in range(1, reported + 1)
                         for name in ("deviation peak", "deviation iae", "deviation back",
                                      "tracking peak", "tracking back", "identified",
                                      "actuator identified")]
    for k in range(1, reported + 1):
        assert summary[f"tracking back {k} (s)"] == 0.0  # x on its reference throughout
        assert summary[f"deviation back {k} (s)"] == 0.0  # the twin is the run itself
        assert summary[f"identified {k} (s)"] == np.inf
        assert summary[f"actuator identified {k} (s)"] == np.inf
    campaign = run_metrics(result, scenario, metric_names("scalar"), twin=result)
    assert campaign["not identified"] == reported and campaign["deviation not back"] == 0
    assert campaign["actuator not identified"] == reported
    assert campaign["identified max (s)"] == (np.inf if reported else 0.0)
    assert campaign["actuator identified max (s)"] == campaign["identified max (s)"]


def test_fault_effects_on_a_constructed_case():
    """A fault at 2 s deviates the run from its twin by a triangle 0 -> 1 -> 0 over 2..6 s, a
    second fault at 8 s leaves a step of 0.3 to the end: peaks, integrals, times back."""
    twin = _result(**{"plant.x": lambda t: np.sin(t)})
    bump = np.interp(twin["time"], [2.0, 4.0, 6.0], [0.0, 1.0, 0.0]) + 0.3 * (twin["time"] >= 8.0)
    result = _result(**{"plant.x": np.sin(twin["time"]) - bump})
    deviation = twin_deviation(result, twin, ["plant.x"])
    assert deviation == pytest.approx(bump, abs=1e-12)
    first, second = fault_effects(result["time"], deviation, [2.0, 8.0], 0.25)
    assert (first.peak, second.peak) == (pytest.approx(1.0), pytest.approx(0.3))
    assert first.integral == pytest.approx(2.0)  # the triangle's area
    assert second.integral == pytest.approx(0.6)  # 0.3 over 8..10 s
    assert first.back == pytest.approx(3.5)  # 0.25 reached at 5.5 s: the row 5.5 is within
    assert second.back == np.inf  # still 0.3 at the end


def test_twin_deviation_needs_the_same_time_grid():
    result = _result(**{"plant.x": 0.0})
    with pytest.raises(ValueError, match="twin"):
        twin_deviation(result, _result(np.arange(0.0, 5.01, 0.5), **{"plant.x": 0.0}),
                       ["plant.x"])


def test_campaign_metrics_of_a_faulty_run_need_its_twin():
    scenario = ScalarScenario().replace(stop_time=200.0)
    with pytest.raises(ValueError, match="twin"):
        run_metrics(_scalar_run(scenario, 200.0), scenario, metric_names("scalar"))


def test_summarize_takes_the_deviation_tolerance_for_deviation_back_not_the_recovery_one():
    """The vessel's two tolerances differ (deviation 0.02, recovery 0.15): a run whose
    deviation from its twin decays from 0.3 at the fault (180 s) by 0.01 per second is back
    within 0.02 after 28 s, within 0.15 after 15 s; "deviation back" must say 28."""
    scenario = ScalarScenario().replace(stop_time=250.0, deviation_tol=0.02, recovery_tol=0.15)
    twin = _scalar_run(scenario, 250.0)
    result = twin.copy()
    after = np.clip(result["time"] - 180.0, 0.0, None)
    result["plant.x"] += np.where(result["time"] >= 180.0, np.maximum(0.3 - 0.01 * after, 0.0),
                                  0.0)
    summary = summarize(result, scenario, twin=twin)
    assert summary["deviation back 1 (s)"] == pytest.approx(28.1)
    assert summary["deviation peak 1"] == pytest.approx(0.3)
