"""Recording of a co-simulation into FMPy's result format.

Rows are kept in two preallocated 2-D arrays (reals; integers and booleans), one row per
communication point, and turned at the end into a NumPy structured array whose first field is
``time`` and whose other fields are named ``component.variable``: the format of
:func:`fmpy.simulate_fmu`, which :func:`fmpy.util.write_csv` writes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: NumPy type of a recorded FMI variable type
_DTYPES = {"Real": np.float64, "Integer": np.int32, "Enumeration": np.int32, "Boolean": np.bool_}


class Recorder:
    """A table of ``rows`` communication points of real and discrete channels.

    Parameters
    ----------
    rows : int
        Number of communication points to hold (steps + 1).
    real_names : sequence of str
        Field names of the real channels, in the order of the real bus.
    discrete_names : sequence of (str, str)
        ``(field name, FMI type)`` of the integer and boolean channels, in bus order.

    Examples
    --------
    >>> rec = Recorder(2, ["a.x"], [("a.n", "Integer")])
    >>> rec.record(0.0, np.array([1.5]), np.array([3], dtype=np.int32))
    >>> rec.result().dtype.names, rec.result()["a.x"]
    (('time', 'a.x', 'a.n'), array([1.5]))
    """

    def __init__(self, rows: int, real_names: Sequence[str],
                 discrete_names: Sequence[tuple[str, str]]):
        self.real_names = list(real_names)
        self.discrete = list(discrete_names)
        self.times = np.empty(rows)
        self.reals = np.empty((rows, len(self.real_names)))
        self.integers = np.empty((rows, len(self.discrete)), dtype=np.int32)
        self.count = 0

    def record(self, time: float, reals: np.ndarray, integers: np.ndarray) -> None:
        """Append one row: ``reals`` and ``integers`` are the buses, copied."""
        self.times[self.count] = time
        self.reals[self.count] = reals
        self.integers[self.count] = integers
        self.count += 1

    def result(self) -> np.ndarray:
        """The rows recorded so far, as a structured array (``time`` first)."""
        fields = [("time", np.float64)] + [(n, np.float64) for n in self.real_names]
        fields += [(n, _DTYPES[kind]) for n, kind in self.discrete]
        out = np.empty(self.count, dtype=fields)
        out["time"] = self.times[: self.count]
        for j, name in enumerate(self.real_names):
            out[name] = self.reals[: self.count, j]
        for j, (name, _kind) in enumerate(self.discrete):
            out[name] = self.integers[: self.count, j]
        return out
