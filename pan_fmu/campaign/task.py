"""One run of a campaign, as executed on a worker: outcome captured, time bounded.

:func:`execute` never raises: whatever the run function does (returns metrics, raises, runs past
its time), the result is one row for ``summary.csv`` with ``status`` ``ok``, ``failed`` or
``timeout`` and, when it did not succeed, the error. A run past its ``timeout`` is interrupted by
an asynchronous exception raised in its own thread (the run function's ``finally`` clauses and
context managers still run, so FMUs are freed and temporary folders removed); code that sits in a
single C call longer than the timeout is interrupted when that call returns.
"""

from __future__ import annotations

import ctypes
import math
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

from pan_fmu.campaign.sampling import RunSpec

#: a run function maps a run to its metrics (name -> finite number)
RunFunction = Callable[[RunSpec], dict[str, float]]


class RunTimeout(Exception):
    """Raised inside a run that exceeded its wall-time budget."""


class _Watchdog:
    """Raise :class:`RunTimeout` in the calling thread after ``seconds``, unless disarmed."""

    def __init__(self, seconds: float) -> None:
        self._thread_id = threading.get_ident()
        self._lock = threading.Lock()
        self._armed = True
        self.fired = False
        self._timer = threading.Timer(seconds, self._fire)
        self._timer.daemon = True

    def _set_async_exc(self, exc: type[BaseException] | None) -> None:
        ctypes.pythonapi.PyThreadState_SetAsyncExc(
            ctypes.c_ulong(self._thread_id), ctypes.py_object(exc) if exc else None)

    def _fire(self) -> None:
        with self._lock:
            if self._armed:
                self.fired = True
                self._set_async_exc(RunTimeout)

    def __enter__(self) -> _Watchdog:
        self._timer.start()
        return self

    def disarm(self) -> None:
        """Stop the watchdog; a timeout already raised but not yet delivered is withdrawn."""
        with self._lock:
            self._armed = False
            self._timer.cancel()
            if self.fired:
                self._set_async_exc(None)

    def __exit__(self, *exc: object) -> None:
        self.disarm()


def error_text(exc: BaseException) -> str:
    """One line: the exception and the innermost frame it came from."""
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" (at {frames[-1].filename.rsplit('/', 1)[-1]}:{frames[-1].lineno})" if frames else ""
    return f"{type(exc).__name__}: {exc}{where}".replace("\n", " ")[:500]


def _checked(metrics: dict[str, float]) -> dict[str, float]:
    """Return ``metrics`` as floats; NaN is an error of the run, not a number (``inf`` is a
    valid value, e.g. a recovery time of a run that never recovered)."""
    out = {str(k): float(v) for k, v in metrics.items()}
    bad = [k for k, v in out.items() if math.isnan(v)]
    if bad:
        raise ValueError(f"metric {bad[0]} is NaN")
    return out


def execute(spec: RunSpec, run: RunFunction) -> dict[str, Any]:
    """Run ``run(spec)`` within ``spec.timeout`` s and return its ``summary.csv`` row.

    Parameters
    ----------
    spec : RunSpec
    run : callable
        The run function; returns the run's metrics.

    Returns
    -------
    dict
        ``spec.parameters()``, ``status`` (``ok`` | ``failed`` | ``timeout``), ``error`` (empty
        when ok), ``wall_s``, and the metrics when ok.

    Examples
    --------
    >>> from pan_fmu.campaign.config import default_config
    >>> from pan_fmu.campaign.sampling import draw_runs
    >>> spec = draw_runs(default_config("scalar", runs=1))[0]
    >>> execute(spec, lambda s: {"iae": 1 / 0})["status"]
    'failed'
    """
    start = time.perf_counter()
    row: dict[str, Any] = {**spec.parameters(), "status": "ok", "error": ""}
    watchdog = _Watchdog(spec.timeout)
    try:
        with watchdog:
            metrics = _checked(run(spec))
        row.update(metrics)
    except RunTimeout:
        row.update(status="timeout", error=f"RunTimeout: no result within {spec.timeout:g} s")
    except Exception as exc:  # noqa: BLE001 - every failure of a run is recorded, none is lost
        status = "timeout" if watchdog.fired else "failed"
        row.update(status=status, error=error_text(exc))
    row["wall_s"] = round(time.perf_counter() - start, 3)
    return row
