"""How the master carries each FMI variable type: its SSP type, its FMI getter and setter, its
C buffer, the bus that holds it and the NumPy type of its column in the result.

SSP 1.0 knows five connector types: Real, Integer, Boolean, String and Enumeration (and Binary,
which the master does not carry). An FMI 2.0 variable has one of them; an FMI 3.0 variable's
``Float32`` and ``Float64`` are Reals, its eight integer types Integers. The master keeps every
value between two FMI calls in one of three buses: ``real`` (float64: every Real), ``discrete``
(int64: every Integer, Enumeration and Boolean; a ``UInt64`` above 2**63 - 1 is kept as the same
64 bits) and ``string`` (Python text). The result's column of a variable has the NumPy type FMPy's
``simulate_fmu`` gives it (FMI 2.0: float64, int32, bool; FMI 3.0: float32 ... uint64, bool, an
Enumeration int64), text an ``object`` column.

Examples
--------
>>> kind_of("2.0", "Enumeration").function, kind_of("3.0", "UInt8").signal
('Integer', 'Integer')
>>> kind_of("3.0", "Float32").bus, kind_of("2.0", "Boolean").dtype
('real', dtype('bool'))
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

__all__ = ["Kind", "SIGNALS", "kind_of", "major"]

#: the SSP 1.0 connector types the master carries
SIGNALS = ("Real", "Integer", "Boolean", "String", "Enumeration")


@dataclass(frozen=True)
class Kind:
    """One FMI variable type as the master carries it.

    Attributes
    ----------
    name : str
        The FMI type (``Real``, ``Int8``, ``Enumeration``...).
    signal : str
        Its SSP 1.0 connector type, one of :data:`SIGNALS`.
    function : str
        The type in the name of its FMI getter and setter (``fmi2GetInteger`` gets FMI 2.0
        Integers and Enumerations, ``fmi3GetInt64`` FMI 3.0 Int64s and Enumerations).
    ctype : type
        The C type of one value in a getter's or setter's array.
    bus : str
        ``"real"``, ``"discrete"`` or ``"string"``.
    dtype : numpy.dtype
        The type of its column in the result.
    """

    name: str
    signal: str
    function: str
    ctype: type
    bus: str
    dtype: np.dtype

    @property
    def bounds(self) -> tuple[int, int] | None:
        """The smallest and largest value of an integer type, None for the others."""
        if self.bus != "discrete" or self.signal == "Boolean":
            return None
        info = np.iinfo(self.dtype)
        return int(info.min), int(info.max)


#: an FMI 2.0 and an FMI 3.0 String alike
_STRING = Kind("String", "String", "String", ctypes.c_char_p, "string", np.dtype(object))


def _kinds_2() -> dict[str, Kind]:
    return {
        "Real": Kind("Real", "Real", "Real", ctypes.c_double, "real", np.dtype(np.float64)),
        "Integer": Kind("Integer", "Integer", "Integer", ctypes.c_int, "discrete",
                        np.dtype(np.int32)),
        "Enumeration": Kind("Enumeration", "Enumeration", "Integer", ctypes.c_int, "discrete",
                            np.dtype(np.int32)),
        "Boolean": Kind("Boolean", "Boolean", "Boolean", ctypes.c_int, "discrete",
                        np.dtype(np.bool_)),
        "String": _STRING,
    }


def _kinds_3() -> dict[str, Kind]:
    kinds = {
        "Float32": Kind("Float32", "Real", "Float32", ctypes.c_float, "real",
                        np.dtype(np.float32)),
        "Float64": Kind("Float64", "Real", "Float64", ctypes.c_double, "real",
                        np.dtype(np.float64)),
        "Enumeration": Kind("Enumeration", "Enumeration", "Int64", ctypes.c_int64, "discrete",
                            np.dtype(np.int64)),
        "Boolean": Kind("Boolean", "Boolean", "Boolean", ctypes.c_bool, "discrete",
                        np.dtype(np.bool_)),
        "String": _STRING,
    }
    for bits in (8, 16, 32, 64):
        for signed in (True, False):
            name = f"{'' if signed else 'U'}Int{bits}"
            ctype = getattr(ctypes, f"c_{'' if signed else 'u'}int{bits}")
            kinds[name] = Kind(name, "Integer", name, ctype, "discrete",
                               np.dtype(f"{'i' if signed else 'u'}{bits // 8}"))
    return kinds


_KINDS = {"2": _kinds_2(), "3": _kinds_3()}


def major(fmi_version: str) -> str:
    """``"2"`` or ``"3"``: the major FMI version of a modelDescription's ``fmiVersion``."""
    return fmi_version.split(".")[0]


def kind_of(fmi_version: str, fmi_type: str) -> Kind | None:
    """The :class:`Kind` of the FMI type ``fmi_type``; None for one the master does not carry
    (FMI 3.0 ``Binary`` and ``Clock``)."""
    return _KINDS.get(major(fmi_version), {}).get(fmi_type)
