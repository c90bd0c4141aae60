"""Identification trials: how well the adaptive allocator's estimate follows faults, on any vehicle.

A trial runs a vehicle's adaptive allocator (:meth:`pan_fmu.vehicle.Vehicle.make_allocator`,
the settings a user gets) against the simplest plant that produces the measurement the
estimator needs: y = B diag(w) u, the force of a command output ``delay`` calls earlier, exact
or with white noise. Two faults strike: an actuator loses half its effectiveness, later another
loses all of it (:class:`Trial`). The demands are either

* ``"open"``: the centre of the box's force plus sines on every axis, 20 % of each channel's
  reach, at 0.2, 0.33, 0.46, ... Hz; or
* ``"closed"``: a simple loop, one first-order plant per axis, x' = (y - f0) / c with f0 the
  force at the box's centre and c the channel's reach, and the controller v = f0 + 2 c (r - x)
  tracking sines r of 0.1 at the same frequencies. The controller reacts to the faults.

:func:`run_trial` returns the estimate against the truth, the largest drift of w_hat from 1
before the first fault and the time each fault took to be identified: from the fault to the
last time the estimate was further than the tolerance from the truth before the next fault
(infinite if it still was 1 s before it). :func:`stacked_rank` says whether the commands
identify w at all: the rank of the regressor [B diag(u_k)] stacked over windows of 2 s.

``benchmarks/estimation.py`` prints these for every vehicle of ``examples/vehicles/``;
docs/estimation.md shows its table.

Examples
--------
>>> from pan_fmu.vehicle import parse_vehicle
>>> pair = parse_vehicle({"name": "Pair", "B": [[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]],
...                       "umin": -1.0, "umax": 1.0})
>>> result = run_trial(pair, Trial(stop_time=20.0, faults=((5.0, 0, 0.5), (12.0, 2, 0.0))),
...                    step=0.05)
>>> result.drift < 1e-9, [t < 2.0 for t in result.identification]
(True, [True, True])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pan_fmu.adaptation.estimation import channel_scale

__all__ = ["LOOPS", "Trial", "TrialResult", "run_trial", "stacked_rank", "reference_rms"]

#: the kinds of demand a trial can make
LOOPS = ("open", "closed")
#: demand sines: fraction of each channel's reach (open loop), reference amplitude (closed)
OPEN_AMPLITUDE, CLOSED_AMPLITUDE = 0.2, 0.1
#: the closed loop's controller gain (1/s)
GAIN = 2.0


def _frequencies(n: int) -> np.ndarray:
    """The demand sines' frequencies (Hz), one per axis."""
    return 0.2 + 0.13 * np.arange(n)


@dataclass(frozen=True)
class Trial:
    """What a trial does.

    Parameters
    ----------
    loop : str
        ``"open"`` or ``"closed"`` (see module doc).
    noise : float
        Standard deviation of the white noise on y, a fraction of each channel's RMS in the
        fault-free open loop (:func:`reference_rms`); 0 for exact data.
    delay : int
        Calls between a command and the y it produces.
    faults : tuple of (float, int, float), optional
        ``(time, actuator, w)``: from ``time`` on actuator ``actuator`` (0-based) has the
        effectiveness ``w``. Default: the second actuator to 0.5 at 10 s, the last to 0 at
        30 s.
    stop_time : float
        Length of the trial (s).
    seed : int
        Seed of the noise.
    """

    loop: str = "open"
    noise: float = 0.0
    delay: int = 1
    faults: tuple[tuple[float, int, float], ...] | None = None
    stop_time: float = 50.0
    seed: int = 0

    def __post_init__(self):
        if self.loop not in LOOPS:
            raise ValueError(f"loop must be one of {', '.join(LOOPS)}, got {self.loop!r}")
        if int(self.delay) != self.delay or self.delay < 1:
            raise ValueError(f"delay must be an integer >= 1, got {self.delay!r}")

    def fault_list(self, m: int) -> tuple[tuple[float, int, float], ...]:
        """The faults for a vehicle of m actuators."""
        if self.faults is not None:
            return self.faults
        return ((10.0, min(1, m - 1), 0.5), (30.0, m - 1, 0.0))


@dataclass
class TrialResult:
    """What a trial recorded.

    Attributes
    ----------
    t : ndarray (k,)
        The calls' times.
    w_hat, w : ndarray (k, m)
        The estimate output at each call, and the truth.
    u : ndarray (k, m)
        The commands output.
    delay : ndarray (k,)
        The measurement delay the allocator used.
    resets : int
        The estimator's covariance resets.
    drift : float
        Largest |w_hat - 1| before the first fault.
    identification : list of float
        Per fault, the time (s) until the estimate stayed within ``tolerance`` of the truth.
    tolerance : float
        The tolerance of ``identification``.
    """

    t: np.ndarray
    w_hat: np.ndarray
    w: np.ndarray
    u: np.ndarray
    delay: np.ndarray
    resets: int
    drift: float
    identification: list[float]
    tolerance: float


def _truth(faults, m: int, t: float) -> np.ndarray:
    w = np.ones(m)
    for time, actuator, value in faults:
        if t >= time:
            w[actuator] = value
    return w


def _identification(t: np.ndarray, error: np.ndarray, start: float, end: float,
                    tolerance: float) -> float:
    """Time from ``start`` until ``error`` stays within ``tolerance`` before ``end``."""
    window = (t >= start) & (t < end)
    late = np.flatnonzero(window & (error > tolerance))
    if late.size == 0:
        return 0.0
    last = t[late[-1]]
    return np.inf if last >= end - 1.0 else float(last - start + (t[1] - t[0]))


def reference_rms(vehicle, step: float | None = None) -> np.ndarray:
    """The RMS of each channel of y in the fault-free open-loop trial (exact data)."""
    result = run_trial(vehicle, Trial(faults=(), stop_time=20.0), step=step, record_y=True)
    return np.sqrt(np.mean(result.y ** 2, axis=0))


def run_trial(vehicle, trial: Trial = Trial(), step: float | None = None,
              tolerance: float | None = None, record_y: bool = False, **changes) -> TrialResult:
    """Run ``trial`` on the adaptive allocator of ``vehicle``.

    Parameters
    ----------
    vehicle : pan_fmu.vehicle.Vehicle
        Its allocator settings are used as they are, ``changes`` overriding them (keyword
        arguments of :meth:`~pan_fmu.vehicle.Vehicle.make_allocator`).
    trial : Trial
    step : float, optional
        The call interval (s); default the vehicle's ``experiment.step``, else 0.01.
    tolerance : float, optional
        Of the identification times; default 0.05 with exact data, 0.1 with noise.
    record_y : bool
        Keep the exact y of every call as ``result.y``.

    Returns
    -------
    TrialResult
    """
    if step is None:
        step = vehicle.experiment.step if vehicle.experiment is not None else 0.01
    if tolerance is None:
        tolerance = 0.1 if trial.noise else 0.05
    allocator = vehicle.make_allocator(**changes)
    B, n, m = vehicle.B, vehicle.n, vehicle.m
    scale = channel_scale(B, vehicle.umin, vehicle.umax)
    centre = B @ (0.5 * (vehicle.umin + vehicle.umax))
    omega, phase = 2.0 * np.pi * _frequencies(n), np.arange(n, dtype=float)
    sigma = trial.noise * reference_rms(vehicle, step) if trial.noise else np.zeros(n)
    rng = np.random.default_rng(trial.seed)
    faults = trial.fault_list(m)
    steps = int(round(trial.stop_time / step))
    commands = [np.zeros(m)] * trial.delay
    x = np.zeros(n)
    t = np.arange(steps) * step
    w_hat, truth, u_out = np.empty((steps, m)), np.empty((steps, m)), np.empty((steps, m))
    delays, ys = np.empty(steps, dtype=int), np.empty((steps, n))
    for k in range(steps):
        w = _truth(faults, m, t[k])
        y = B @ (w * commands[-trial.delay])
        ys[k] = y
        if trial.loop == "closed":
            x = x + step * (B @ (w * commands[-1]) - centre) / scale
            r = CLOSED_AMPLITUDE * np.sin(omega * t[k] + phase)
            v = centre + GAIN * scale * (r - x)
        else:
            v = centre + OPEN_AMPLITUDE * scale * np.sin(omega * t[k] + phase)
        out = allocator.step(t[k], step, v, y + sigma * rng.standard_normal(n))
        commands = [*commands[1 - trial.delay:], out.u] if trial.delay > 1 else [out.u]
        w_hat[k], truth[k], u_out[k], delays[k] = out.w_hat, w, out.u, out.delay
    error = np.max(np.abs(w_hat - truth), axis=1)
    times = [time for time, _, _ in faults]
    before = t < (times[0] if times else np.inf)
    drift = float(np.max(np.abs(w_hat[before] - 1.0))) if before.any() else 0.0
    ends = [*times[1:], trial.stop_time]
    identification = [_identification(t, error, start, end, tolerance)
                      for start, end in zip(times, ends[: len(times)], strict=True)]
    result = TrialResult(t, w_hat, truth, u_out, delays, allocator.estimator.resets, drift,
                         identification, tolerance)
    if record_y:
        result.y = ys
    return result


def stacked_rank(vehicle, window: float = 2.0, step: float | None = None,
                 excitation: float | None = None) -> int:
    """The smallest rank, over the windows of ``window`` seconds of the fault-free open-loop
    trial, of the regressor [B diag(u_k)] stacked over the window: m when the commands alone
    identify every w_j. ``excitation`` overrides the vehicle's (0: the commands alone)."""
    changes = {} if excitation is None else {"excitation": excitation}
    result = run_trial(vehicle, Trial(faults=(), stop_time=10.0), step=step, **changes)
    per_window = max(1, int(round(window / (result.t[1] - result.t[0]))))
    scaled = vehicle.B / channel_scale(vehicle.B, vehicle.umin, vehicle.umax)[:, None]
    ranks = [np.linalg.matrix_rank(np.vstack([scaled * u for u in result.u[k:k + per_window]]),
                                   tol=1e-9)
             for k in range(per_window, result.t.size - per_window + 1, per_window)]
    return int(min(ranks))
