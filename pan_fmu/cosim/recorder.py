"""Recording of a co-simulation into FMPy's result format.

Each communication point copies the two exchange buses (reals; integers and booleans) into
preallocated 2-D arrays; at the end the chosen columns become a NumPy structured array whose
first field is ``time`` and whose other fields are named ``component.variable``: the format of
:func:`fmpy.simulate_fmu`, which :func:`fmpy.util.write_csv` writes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: NumPy type of a recorded FMI variable type
_DTYPES = {"Real": np.float64, "Integer": np.int32, "Enumeration": np.int32, "Boolean": np.bool_}


class Recorder:
    """A table of ``rows`` communication points of chosen bus columns.

    Parameters
    ----------
    rows : int
        Number of communication points to hold (steps + 1).
    real_width, discrete_width : int
        Lengths of the real and of the discrete (integer, boolean) bus.
    fields : sequence of (str, str, int)
        ``(field name, FMI type, bus column)`` of each recorded variable, in result order;
        a ``"Real"`` reads the real bus, any other type the discrete one.

    Examples
    --------
    >>> rec = Recorder(2, 2, 1, [("a.n", "Integer", 0), ("a.x", "Real", 1)])
    >>> rec.record(0.0, np.array([9.0, 1.5]), np.array([3], dtype=np.int32))
    >>> out = rec.result()
    >>> out.dtype.names, out["a.x"], out["a.n"]
    (('time', 'a.n', 'a.x'), array([1.5]), array([3], dtype=int32))
    """

    def __init__(self, rows: int, real_width: int, discrete_width: int,
                 fields: Sequence[tuple[str, str, int]]):
        self.fields = list(fields)
        self.times = np.empty(rows)
        self.reals = np.empty((rows, real_width))
        self.discretes = np.empty((rows, discrete_width), dtype=np.int32)
        self.count = 0

    def record(self, time: float, reals: np.ndarray, discretes: np.ndarray) -> None:
        """Append one row: copies of the buses ``reals`` and ``discretes`` at ``time``."""
        self.times[self.count] = time
        self.reals[self.count] = reals
        self.discretes[self.count] = discretes
        self.count += 1

    def filled(self, count: int) -> None:
        """The first ``count`` rows are recorded: written in place into ``times``, ``reals``
        and ``discretes`` (by the compiled stepper of :mod:`pan_fmu.cosim.stepper`)."""
        self.count = count

    def result(self) -> np.ndarray:
        """The rows recorded so far, as a structured array (``time`` first)."""
        dtype = [("time", np.float64)] + [(name, _DTYPES[kind]) for name, kind, _ in self.fields]
        out = np.empty(self.count, dtype=dtype)
        out["time"] = self.times[: self.count]
        for name, kind, column in self.fields:
            table = self.reals if kind == "Real" else self.discretes
            out[name] = table[: self.count, column]
        return out
