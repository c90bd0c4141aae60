"""Recording of a co-simulation into FMPy's result format.

Each communication point copies the three exchange buses (reals; integers, enumerations and
booleans; strings) into preallocated 2-D arrays; at the end the chosen columns become a NumPy
structured array whose first field is ``time`` and whose other fields are named
``component.variable``, each of the NumPy type of its FMI type
(:attr:`pan_fmu.cosim.kinds.Kind.dtype`): the format of :func:`fmpy.simulate_fmu`, which
:func:`fmpy.util.write_csv` writes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pan_fmu.cosim.kinds import Kind


class Recorder:
    """A table of ``rows`` communication points of chosen bus columns.

    Parameters
    ----------
    rows : int
        Number of communication points to hold (steps + 1, and one for a last row at an FMU's
        last successful time).
    widths : dict of str to int
        Length of each bus: ``real``, ``discrete``, ``string``.
    fields : sequence of (str, Kind, str, int)
        ``(field name, kind, bus, column)`` of each recorded variable, in result order.

    Examples
    --------
    >>> from pan_fmu.cosim.kinds import kind_of
    >>> rec = Recorder(2, {"real": 2, "discrete": 1, "string": 0},
    ...                [("a.n", kind_of("2.0", "Integer"), "discrete", 0),
    ...                 ("a.x", kind_of("2.0", "Real"), "real", 1)])
    >>> rec.record(0.0, {"real": np.array([9.0, 1.5]), "discrete": np.array([3]),
    ...                  "string": np.empty(0, dtype=object)})
    >>> out = rec.result()
    >>> out.dtype.names, out["a.x"], out["a.n"]
    (('time', 'a.n', 'a.x'), array([1.5]), array([3], dtype=int32))
    """

    def __init__(self, rows: int, widths: dict[str, int],
                 fields: Sequence[tuple[str, Kind, str, int]]):
        self.fields = list(fields)
        self.times = np.empty(rows)
        self.reals = np.empty((rows, widths["real"]))
        self.discretes = np.empty((rows, widths["discrete"]), dtype=np.int64)
        self.strings = np.empty((rows, widths["string"]), dtype=object)
        self._tables = {"real": self.reals, "discrete": self.discretes, "string": self.strings}
        self.count = 0

    def record(self, time: float, buses: dict[str, np.ndarray]) -> None:
        """Append one row: copies of the buses at ``time``."""
        self.times[self.count] = time
        for name, table in self._tables.items():
            table[self.count] = buses[name]
        self.count += 1

    def filled(self, count: int) -> None:
        """The first ``count`` rows are recorded: written in place into ``times``, ``reals``
        and ``discretes`` (by the compiled stepper of :mod:`pan_fmu.cosim.stepper`)."""
        self.count = count

    def result(self) -> np.ndarray:
        """The rows recorded so far, as a structured array (``time`` first)."""
        dtype = [("time", np.float64)] + [(name, kind.dtype) for name, kind, _, _ in self.fields]
        out = np.empty(self.count, dtype=dtype)
        out["time"] = self.times[: self.count]
        for name, kind, bus, column in self.fields:
            values = self._tables[bus][: self.count, column]
            out[name] = values != 0 if kind.signal == "Boolean" else values.astype(kind.dtype)
        return out
