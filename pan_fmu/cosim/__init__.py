"""Co-simulation of FMU systems: the master algorithm of pan-fmu, on FMPy's FMI 2.0 and 3.0
slaves.

``simulate(system, stop_time=None, step_size=None, algorithm="jacobi", record=None, input=None,
logger=None)`` runs a :class:`System` built in Python or an ``.ssp`` archive, with fixed-step
Jacobi or Gauss-Seidel sweeps, and returns FMPy's result format (a :class:`CosimResult`).
:func:`pack_ssp` writes a system as SSP 1.0, readable by FMPy and by libcosim.
"""

from pan_fmu.cosim.master import ALGORITHMS, CosimError, CosimWarning, simulate
from pan_fmu.cosim.messages import Message
from pan_fmu.cosim.result import CosimResult
from pan_fmu.cosim.schedule import AlgebraicLoopError, gauss_seidel_order
from pan_fmu.cosim.ssp import pack_ssp, ssd_document
from pan_fmu.cosim.system import Component, Connection, System, read_ssp
from pan_fmu.cosim.transformations import (
    BooleanMapping,
    EnumerationMapping,
    IntegerMapping,
    LinearTransformation,
)
from pan_fmu.cosim.unit_conversion import UnitDefinition

__all__ = [
    "ALGORITHMS",
    "AlgebraicLoopError",
    "BooleanMapping",
    "Component",
    "Connection",
    "CosimError",
    "CosimResult",
    "CosimWarning",
    "EnumerationMapping",
    "IntegerMapping",
    "LinearTransformation",
    "Message",
    "System",
    "UnitDefinition",
    "gauss_seidel_order",
    "pack_ssp",
    "read_ssp",
    "simulate",
    "ssd_document",
]
