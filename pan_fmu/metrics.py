"""Metrics of a closed-loop run, from any result in FMPy's format with the standard field names.

The fields read are ``time``, ``controller.v[i]``, ``allocator.u[j]``, ``allocator.w_hat[j]``,
``plant.w[j]`` and the tracked outputs (``plant.x``; ``plant.eta[k]``), so the same functions
score the in-process loop (:mod:`pan_fmu.loop`), our co-simulation and a libcosim run. The
functions take plain arrays and callables; :func:`summarize` gathers them for a scenario.

What a fault costs is measured against the run's fault-free twin (the same scenario, seed,
reference and allocator with the faults removed): :func:`twin_deviation` and
:func:`fault_effects`. Before the first fault the two runs are the same run, so the deviation is
exactly zero there; the set-point approach, the reference switches and the ocean current cancel
out and what remains is the fault's effect alone.

All rows are compared at the same instant: under Gauss-Seidel u(t_k) is the allocation of
v(t_k), so ``v - B diag(w) u`` on one row is the allocation error of that step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "columns",
    "tracking_iae",
    "tracking_error",
    "sampled",
    "allocation_error",
    "bound_violations",
    "fault_truth",
    "estimation_error",
    "settle_time",
    "recovery_times",
    "fault_peaks",
    "identification_times",
    "faulty_actuators",
    "actuator_identification_times",
    "twin_deviation",
    "FaultEffect",
    "fault_effects",
    "faults_within",
    "position_scale",
    "summarize",
]

#: a fault closer than this many steps to the last row strikes at the end of the run
_AT_THE_END = 1e-9


def columns(result: np.ndarray, base: str) -> np.ndarray:
    """Stack the fields ``base[1]``, ``base[2]`` ... into an array of shape (rows, k).

    Examples
    --------
    >>> r = np.zeros(2, dtype=[("time", float), ("a.u[1]", float), ("a.u[2]", float)])
    >>> columns(r, "a.u").shape
    (2, 2)
    """
    names = []
    while f"{base}[{len(names) + 1}]" in (result.dtype.names or ()):
        names.append(f"{base}[{len(names) + 1}]")
    if not names:
        raise ValueError(f"result has no field {base}[1]")
    return np.column_stack([np.asarray(result[name], dtype=float) for name in names])


def tracking_iae(
    result: np.ndarray, tracked: dict, window: tuple[float, float] | None = None
) -> dict[str, float]:
    """Integral of the absolute tracking error per tracked field (trapezoidal rule).

    Parameters
    ----------
    result : structured ndarray
    tracked : dict
        Field name -> reference: r(t) (a callable), or its values on the rows (an array).
    window : (float, float), optional
        Integrate over ``start <= t <= end`` only; default the whole run.

    Returns
    -------
    dict
        Field name -> IAE (units of the field times seconds).
    """
    time = result["time"]
    keep = np.ones(time.size, bool) if window is None else (time >= window[0]) & (time <= window[1])
    return {
        name: float(np.trapezoid(np.abs(tracking_error(result, name, ref))[keep], time[keep]))
        for name, ref in tracked.items()
    }


def tracking_error(result: np.ndarray, name: str, reference) -> np.ndarray:
    """``field - r(t)`` on every row; ``reference``: r (a callable) or r on the rows (an array)."""
    r = reference if isinstance(reference, np.ndarray) else sampled(reference, result["time"])
    return np.asarray(result[name], dtype=float) - r


def sampled(reference, time: np.ndarray) -> np.ndarray:
    """The values of the reference r(t) (a callable) at the instants ``time``.

    Examples
    --------
    >>> sampled(lambda t: 2.0 * t, np.array([0.0, 0.5])).tolist()
    [0.0, 1.0]
    """
    return np.array([reference(t) for t in time])


def allocation_error(result: np.ndarray, B) -> np.ndarray:
    """||v - B diag(w) u||_2 on every row, w the plant's true effectiveness."""
    B = np.asarray(B, dtype=float)
    achieved = (columns(result, "allocator.u") * columns(result, "plant.w")) @ B.T
    return np.linalg.norm(columns(result, "controller.v") - achieved, axis=1)


def bound_violations(result: np.ndarray, umin, umax, tol: float = 1e-9) -> tuple[int, float]:
    """Count of (row, actuator) commands outside ``[umin - tol, umax + tol]``; the worst excess.

    Examples
    --------
    >>> r = np.zeros(1, dtype=[("time", float), ("allocator.u[1]", float)])
    >>> r["allocator.u[1]"] = 1.5
    >>> bound_violations(r, -1.0, 1.0)
    (1, 0.5)
    """
    u = columns(result, "allocator.u")
    excess = np.maximum(u - np.asarray(umax), np.asarray(umin) - u)
    return int(np.count_nonzero(excess > tol)), float(max(excess.max(), 0.0))


def fault_truth(faults, time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What an estimator should find on every row: the effectiveness and the stuck positions.

    A stuck actuator does not respond to its command: the effectiveness its command sees is 0,
    and it applies w_j s_j (its effectiveness times its stuck value) whatever it is commanded.
    A responding actuator has its w_j and position 0.

    Parameters
    ----------
    faults : FaultSchedule
        The run's schedule (:mod:`pan_fmu.plants.faults`).
    time : ndarray
        The rows' instants.

    Returns
    -------
    (ndarray, ndarray)
        w and s on every row, each of shape (rows, m).

    Examples
    --------
    >>> from pan_fmu.plants.faults import FaultEvent, FaultSchedule
    >>> stuck = FaultSchedule.from_events(2, [FaultEvent(1.0, 1, 1.0, stuck_at=0.3)])
    >>> w, s = fault_truth(stuck, np.array([0.0, 2.0]))
    >>> w.tolist(), s.tolist()
    ([[1.0, 1.0], [1.0, 0.0]], [[0.0, 0.0], [0.0, 0.3]])
    """
    w = np.ones((time.size, faults.m))
    s = np.zeros((time.size, faults.m))
    segments = np.searchsorted(faults.times, time, side="right") - 1
    for k in np.unique(segments[segments >= 0]):
        rows = segments == k
        w[rows], s[rows] = _segment_truth(faults, k)
    return w, s


def _segment_truth(faults, k: int) -> tuple[np.ndarray, np.ndarray]:
    """w and s of :func:`fault_truth` from ``faults.times[k]`` on (k = -1: before the first)."""
    if k < 0:
        return np.ones(faults.m), np.zeros(faults.m)
    stuck = faults.stuck_table[k]
    return (np.where(stuck, 0.0, faults.w_table[k]),
            np.where(stuck, faults.w_table[k] * faults.stuck_value_table[k], 0.0))


def estimation_error(result: np.ndarray, faults=None, position_scale: float = 1.0) -> np.ndarray:
    """max_j |w_hat_j - w_j| on every row; with ``faults``, stuck actuators counted too.

    Without ``faults`` w is the plant's ``plant.w[j]`` (a stuck actuator there keeps its w).
    With the run's ``faults`` (a FaultSchedule) the truth is :func:`fault_truth`: a stuck
    actuator should have w_hat_j = 0, and where the result has the estimated positions
    ``allocator.s_hat[j]`` the error is also max_j |s_hat_j - s_j| / ``position_scale`` (the
    position in units of the bound: the same tolerance then reads as a fraction of it).
    """
    if faults is None:
        return np.abs(columns(result, "allocator.w_hat") - columns(result, "plant.w")).max(axis=1)
    return _actuator_errors(result, faults, position_scale).max(axis=1)


def _actuator_errors(result: np.ndarray, faults, position_scale: float) -> np.ndarray:
    """max(|w_hat_j - w_j|, |s_hat_j - s_j| / position_scale) of every row and actuator, the
    truth of :func:`fault_truth` (the positions only where the result has ``s_hat``)."""
    w, s = fault_truth(faults, np.asarray(result["time"], dtype=float))
    error = np.abs(columns(result, "allocator.w_hat") - w)
    if "allocator.s_hat[1]" in (result.dtype.names or ()):
        error = np.maximum(error, np.abs(columns(result, "allocator.s_hat") - s) / position_scale)
    return error


def settle_time(time: np.ndarray, error: np.ndarray, start: float, end: float, tol: float) -> float:
    """Time from ``start`` until ``|error| <= tol`` for good within ``[start, end)``.

    Returns 0 if the error never exceeds ``tol`` in the window and ``inf`` if it still does on
    the window's last row (not settled).

    Examples
    --------
    >>> t = np.arange(10.0)
    >>> settle_time(t, np.array([0, 0, 5, 5, 1, 0, 0, 0, 0, 0.0]), 2.0, 10.0, 0.5)
    3.0
    """
    window = (time >= start) & (time < end)
    t, e = time[window], np.abs(error[window])
    above = np.flatnonzero(e > tol)
    if above.size == 0:
        return 0.0
    if above[-1] == e.size - 1:
        return float("inf")
    return float(t[above[-1] + 1] - start)


def _windows(fault_times, events, stop: float) -> list[tuple[float, float]]:
    """(fault time, next event after it or stop) for each fault."""
    events = np.asarray(events, dtype=float)
    spans = []
    for tf in fault_times:
        later = events[events > tf]
        spans.append((float(tf), float(later[0]) if later.size else stop))
    return spans


def _worst_tracking_error(result, tracked: dict) -> np.ndarray:
    return np.max([np.abs(tracking_error(result, n, r)) for n, r in tracked.items()], axis=0)


def recovery_times(result, tracked: dict, fault_times, events, tol: float) -> list[float]:
    """Per fault: time until every tracked field is within ``tol`` of its reference for good.

    The window of a fault ends at the next event (reference switch or fault), so a later
    set-point change is not mistaken for a slow recovery.
    """
    time = result["time"]
    worst = _worst_tracking_error(result, tracked)
    stop = float(time[-1]) + 1.0
    return [settle_time(time, worst, a, b, tol) for a, b in _windows(fault_times, events, stop)]


def fault_peaks(result, tracked: dict, fault_times, events) -> list[float]:
    """Per fault: the largest tracking error (any tracked field) in the fault's window.

    The "small jumps at the time that fault occurs" of the paper's Figure 8.
    """
    time = result["time"]
    worst = _worst_tracking_error(result, tracked)
    stop = float(time[-1]) + 1.0
    peaks = []
    for a, b in _windows(fault_times, events, stop):
        window = (time >= a) & (time < b)
        peaks.append(float(worst[window].max()) if window.any() else 0.0)
    return peaks


def identification_times(result, fault_times, tol: float, faults=None,
                         position_scale: float = 1.0) -> list[float]:
    """Per fault: time until the :func:`estimation_error` is <= tol for good (until the next
    fault); ``faults`` and ``position_scale`` as there (without them: max_j |w_hat_j - w_j|)."""
    time = result["time"]
    error = estimation_error(result, faults, position_scale)
    stop = float(time[-1]) + 1.0
    spans = _windows(fault_times, fault_times, stop)
    return [settle_time(time, error, a, b, tol) for a, b in spans]


def faulty_actuators(faults, k: int) -> np.ndarray:
    """The actuators (0-based) whose truth (:func:`fault_truth`) changes at ``faults.times[k]``.

    Examples
    --------
    >>> from pan_fmu.plants.faults import FaultEvent, FaultSchedule
    >>> two = FaultSchedule.from_events(3, [FaultEvent(1.0, 2, 0.5), FaultEvent(4.0, 0, 1.0, 0.2)])
    >>> faulty_actuators(two, 0).tolist(), faulty_actuators(two, 1).tolist()
    ([2], [0])
    """
    (w0, s0), (w1, s1) = _segment_truth(faults, k - 1), _segment_truth(faults, k)
    return np.flatnonzero((w0 != w1) | (s0 != s1))


def actuator_identification_times(result, fault_times, tol: float, faults,
                                  position_scale: float = 1.0) -> list[dict[int, float]]:
    """Per fault: for each actuator it strikes, the time until that actuator's own estimates
    are within ``tol`` of its truth for good, until the next fault.

    :func:`identification_times` waits for every estimate of the run, this one for the faulty
    actuator's alone: |w_hat_j - w_j| <= tol and |s_hat_j - s_j| / ``position_scale`` <= tol,
    the truth of :func:`fault_truth` (a stuck actuator: w_hat_j near 0 and s_hat_j near its
    position w_j s_j; the positions only where the result has ``allocator.s_hat[j]``). A fault
    whose actuator is not identified before the next fault is never identified (``inf``), as
    in :func:`settle_time`.

    Parameters
    ----------
    result : structured ndarray
        The run, with ``allocator.w_hat[j]`` (and ``allocator.s_hat[j]``).
    fault_times : array_like
        The onsets of the faults within the run, the first rows of ``faults.times``
        (:func:`faults_within`).
    tol : float
        The identification tolerance.
    faults : FaultSchedule
        The run's schedule.
    position_scale : float, optional
        The unit of the position errors (the largest bound).

    Returns
    -------
    list of dict
        Per fault, actuator (0-based, :func:`faulty_actuators`) -> time (s).

    Raises
    ------
    ValueError
        If a fault time is not one of the schedule's times.

    Examples
    --------
    Actuator 1 stuck at 0.3 at 1 s: its w_hat is 0 from 3 s and its s_hat 0.3 from 4 s, while
    actuator 2's w_hat, healthy, sits at 0.5 until a second fault at 6 s.

    >>> from pan_fmu.plants.faults import FaultEvent, FaultSchedule
    >>> faults = FaultSchedule.from_events(2, [FaultEvent(1.0, 0, 1.0, stuck_at=0.3),
    ...                                        FaultEvent(6.0, 1, 0.5)])
    >>> names = ["time", "allocator.w_hat[1]", "allocator.w_hat[2]", "allocator.s_hat[1]",
    ...          "allocator.s_hat[2]"]
    >>> r = np.zeros(9, dtype=[(name, float) for name in names])
    >>> r["time"] = np.arange(9.0)
    >>> r["allocator.w_hat[1]"] = np.where(r["time"] < 3.0, 1.0, 0.0)
    >>> r["allocator.w_hat[2]"] = np.where(r["time"] < 2.0, 1.0, 0.5)
    >>> r["allocator.s_hat[1]"] = np.where(r["time"] < 4.0, 0.0, 0.3)
    >>> actuator_identification_times(r, [1.0, 6.0], 0.1, faults)
    [{0: 3.0}, {1: 0.0}]
    >>> identification_times(r, [1.0, 6.0], 0.1, faults)
    [inf, 0.0]
    """
    time = result["time"]
    error = _actuator_errors(result, faults, position_scale)
    stop = float(time[-1]) + 1.0
    fault_times = np.asarray(fault_times, dtype=float)
    if not np.isin(fault_times, faults.times).all():
        raise ValueError(f"fault_times must be times of faults ({faults.times.tolist()}), got "
                         f"{fault_times.tolist()}")
    rows = np.searchsorted(faults.times, fault_times)
    return [{int(j): settle_time(time, error[:, j], a, b, tol)
             for j in faulty_actuators(faults, k)}
            for k, (a, b) in zip(rows, _windows(fault_times, fault_times, stop), strict=True)]


def twin_deviation(result: np.ndarray, twin: np.ndarray, fields) -> np.ndarray:
    """max over ``fields`` of |y - y_twin| on every row: the run against its fault-free twin.

    Parameters
    ----------
    result, twin : structured ndarray
        The run and the same run without its faults, on the same time grid.
    fields : iterable of str
        The tracked outputs (``plant.x``; ``plant.eta[1]`` ...).

    Returns
    -------
    ndarray
        The deviation on every row (units of the fields; several fields: the worst).

    Raises
    ------
    ValueError
        If the two runs are not on the same time grid.

    Examples
    --------
    >>> r = np.zeros(3, dtype=[("time", float), ("plant.x", float)])
    >>> r["time"], r["plant.x"] = [0.0, 1.0, 2.0], [0.0, 0.5, -1.0]
    >>> t = r.copy(); t["plant.x"] = 0.0
    >>> twin_deviation(r, t, ["plant.x"]).tolist()
    [0.0, 0.5, 1.0]
    """
    if result["time"].shape != twin["time"].shape or not np.array_equal(result["time"],
                                                                        twin["time"]):
        raise ValueError("twin: the fault-free twin must have the run's time grid "
                         f"({result['time'].size} rows vs {twin['time'].size})")
    return np.max([np.abs(np.asarray(result[f], dtype=float) - np.asarray(twin[f], dtype=float))
                   for f in fields], axis=0)


@dataclass(frozen=True)
class FaultEffect:
    """What one fault costs, against the fault-free twin, in the fault's window.

    Attributes
    ----------
    peak : float
        The largest deviation |y - y_twin| in the window.
    integral : float
        Its integral over the window's rows, trapezoidal rule (units of y times seconds).
    back : float
        Time (s) from the fault until the deviation is within the tolerance for good (until
        the window's end); 0 if it never leaves it, ``inf`` if it is still outside at the end.
    """

    peak: float
    integral: float
    back: float


def fault_effects(time: np.ndarray, deviation: np.ndarray, fault_times, tol: float
                  ) -> list[FaultEffect]:
    """Per fault: peak, integral and time back within ``tol`` of the deviation from the twin.

    The window of a fault runs from its onset to the next fault (or the end of the run): the
    twin has the reference switches too, so only faults end a window. The deviation after a
    later fault also holds what is left of the earlier ones (nothing, once they are back
    within ``tol``).

    Parameters
    ----------
    time : ndarray
        The rows' instants.
    deviation : ndarray
        :func:`twin_deviation` on the rows.
    fault_times : array_like
        The onsets, increasing (:func:`faults_within` the run).
    tol : float
        The tolerance of "back".

    Returns
    -------
    list of FaultEffect

    Examples
    --------
    >>> t = np.arange(10.0)
    >>> d = np.array([0, 0, 0, 2, 1, 0.1, 0, 0, 0, 0.0])
    >>> e = fault_effects(t, d, [2.0], 0.5)[0]
    >>> e.peak, round(e.integral, 9), e.back
    (2.0, 3.1, 3.0)
    """
    stop = float(time[-1]) + 1.0
    effects = []
    for a, b in _windows(fault_times, fault_times, stop):
        window = (time >= a) & (time < b)
        if not window.any():
            effects.append(FaultEffect(0.0, 0.0, 0.0))
            continue
        effects.append(FaultEffect(float(deviation[window].max()),
                                   float(np.trapezoid(deviation[window], time[window])),
                                   settle_time(time, deviation, a, b, tol)))
    return effects


def faults_within(fault_times, time: np.ndarray, step: float) -> np.ndarray:
    """The fault times before the last row of ``time`` (closer than 1e-9 steps to it: at it).

    Examples
    --------
    >>> faults_within([1.0, 3.0, 5.0], np.arange(0.0, 3.01, 0.5), 0.5)
    array([1.])
    """
    fault_times = np.asarray(fault_times, dtype=float)
    return fault_times[fault_times < time[-1] - _AT_THE_END * step]


def position_scale(scenario) -> float:
    """The unit of a position error: the actuators' largest bound (vessel 1, scalar 5).

    Examples
    --------
    >>> from pan_fmu.scenarios import ScalarScenario
    >>> position_scale(ScalarScenario())
    5.0
    """
    return max(abs(float(np.min(scenario.umin))), abs(float(np.max(scenario.umax))))


def summarize(result: np.ndarray, scenario, twin: np.ndarray | None = None) -> dict[str, float]:
    """Every metric of one run of ``scenario`` (a ScalarScenario or VesselScenario), flat.

    Keys: ``iae <field>``; per fault k (1-based), for the faults within the run: with the
    fault-free ``twin``, ``deviation peak <k>``, ``deviation iae <k>`` and ``deviation back <k>
    (s)`` (:func:`fault_effects`, tolerance ``scenario.deviation_tol``); always ``tracking peak
    <k>`` and ``tracking back <k> (s)`` (the tracking error |y - r| in the window up to the next
    event: this includes the set-point approach, it is not the fault's effect),
    ``identified <k> (s)`` (every estimate of the run, :func:`identification_times`) and
    ``actuator identified <k> (s)`` (the estimates of the actuators the fault strikes, the
    slowest of them, :func:`actuator_identification_times`); then ``violations``, ``max
    excess``, ``alloc err rms``, ``alloc err max``, ``w err final``.

    A fault is within the run if it strikes before the last row: a fault at or after the stop
    time has no output after it, nothing recovered or identified (it is left out, not
    reported as recovered in 0 s).

    Parameters
    ----------
    result : structured ndarray
        The run.
    scenario : ScalarScenario or VesselScenario
        What it simulated (faults, references, tolerances, bounds).
    twin : structured ndarray, optional
        The same run with the faults removed (:func:`twin_deviation`); without it the
        ``deviation`` keys are left out.
    """
    faults = faults_within(scenario.faults.times, result["time"], scenario.step)
    # each reference evaluated once on the rows, for the four metrics that read it
    tracked = {name: sampled(ref, result["time"]) for name, ref in scenario.tracked().items()}
    out = {f"iae {name}": value for name, value in tracking_iae(result, tracked).items()}
    events = scenario.events()
    recovery = recovery_times(result, tracked, faults, events, scenario.recovery_tol)
    scale = position_scale(scenario)
    identified = identification_times(result, faults, scenario.identification_tol,
                                      scenario.faults, scale)
    own = actuator_identification_times(result, faults, scenario.identification_tol,
                                        scenario.faults, scale)
    peaks = fault_peaks(result, tracked, faults, events)
    effects = (fault_effects(result["time"], twin_deviation(result, twin, tracked), faults,
                             scenario.deviation_tol) if twin is not None else None)
    for k, (rec, ident, times, peak) in enumerate(zip(recovery, identified, own, peaks,
                                                      strict=True), 1):
        if effects is not None:
            effect = effects[k - 1]
            out[f"deviation peak {k}"] = effect.peak
            out[f"deviation iae {k}"] = effect.integral
            out[f"deviation back {k} (s)"] = effect.back
        out[f"tracking peak {k}"] = peak
        out[f"tracking back {k} (s)"] = rec
        out[f"identified {k} (s)"] = ident
        out[f"actuator identified {k} (s)"] = max(times.values(), default=0.0)
    count, excess = bound_violations(result, scenario.umin, scenario.umax)
    error = allocation_error(result, scenario.B_matrix)
    out.update(
        {
            "violations": count,
            "max excess": excess,
            "alloc err rms": float(np.sqrt(np.mean(error**2))),
            "alloc err max": float(error.max()),
            "w err final": float(estimation_error(result, scenario.faults, scale)[-1]),
        }
    )
    return out
