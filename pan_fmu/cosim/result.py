"""The result of a co-simulation: FMPy's result format, and what the run has to say.

:class:`CosimResult` is a NumPy structured array (field ``time`` then ``component.variable``
fields, one row per communication point), as FMPy's ``simulate_fmu`` returns (its
``SimulationResult`` is also an ``ndarray`` subclass) and ``fmpy.util.write_csv`` writes, with
attributes:

``status``
    ``"completed"`` (every step made up to the stop time) or ``"ended"`` (an FMU ended the run:
    fmi2Discard or fmi3Discard from its step, or FMI 3.0's ``terminateSimulation``);
``ended_by``, ``ended_call``, ``last_successful_time``
    the FMU that ended the run, the call that did (``fmi2DoStep``, ``fmi3DoStep``) and the time
    it reached (None when completed);
``messages``
    every log message of the FMUs (:class:`~pan_fmu.cosim.messages.Message`);
``warnings``
    what the master has to say about the run (an algebraic loop run under Jacobi, messages
    dropped, a logger that raised).

Examples
--------
>>> rows = np.zeros(2, dtype=[("time", float), ("a.x", float)])
>>> result = CosimResult.wrap(rows, warnings=["a note"])
>>> result.status, result.warnings, result[:1].warnings
('completed', ['a note'], ['a note'])
"""

from __future__ import annotations

import numpy as np

__all__ = ["COMPLETED", "CosimResult", "ENDED"]

COMPLETED, ENDED = "completed", "ended"
_ATTRIBUTES = {"status": COMPLETED, "ended_by": None, "ended_call": None,
               "last_successful_time": None, "messages": (), "warnings": ()}


class CosimResult(np.ndarray):
    """A structured array of recorded rows with the run's status, messages and warnings."""

    status: str
    ended_by: str | None
    ended_call: str | None
    last_successful_time: float | None
    messages: list
    warnings: list[str]

    @classmethod
    def wrap(cls, rows: np.ndarray, **attributes) -> CosimResult:
        """``rows`` (a structured array) as a CosimResult with ``attributes`` (module doc)."""
        unknown = set(attributes) - set(_ATTRIBUTES)
        if unknown:
            raise TypeError(f"unknown attributes {sorted(unknown)}")
        result = rows.view(cls)
        for name, default in _ATTRIBUTES.items():
            value = attributes.get(name, default)
            setattr(result, name, list(value) if isinstance(value, list | tuple) else value)
        return result

    def __array_finalize__(self, obj) -> None:
        for name, default in _ATTRIBUTES.items():
            value = getattr(obj, name, default)
            setattr(self, name, list(value) if isinstance(value, list | tuple) else value)

    def __reduce__(self):
        """Pickled with its attributes (a campaign's results cross processes)."""
        constructor, arguments, state = super().__reduce__()
        return constructor, arguments, (state, {n: getattr(self, n) for n in _ATTRIBUTES})

    def __setstate__(self, state) -> None:
        array_state, attributes = state
        super().__setstate__(array_state)
        for name, value in attributes.items():
            setattr(self, name, value)
