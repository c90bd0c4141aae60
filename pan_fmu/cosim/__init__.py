"""Co-simulation of FMU systems: the master algorithm of pan-fmu, on FMPy's ``FMU2Slave``.

``simulate(system, stop_time=None, step_size=None, algorithm="jacobi", record=None)`` runs a
:class:`System` built in Python or an ``.ssp`` archive, with fixed-step Jacobi or Gauss-Seidel
sweeps, and returns FMPy's result format. :func:`pack_ssp` writes a system as SSP 1.0, readable
by FMPy and by libcosim.
"""

from pan_fmu.cosim.master import ALGORITHMS, CosimError, simulate
from pan_fmu.cosim.schedule import AlgebraicLoopError, gauss_seidel_order
from pan_fmu.cosim.ssp import pack_ssp, ssd_document
from pan_fmu.cosim.system import Component, Connection, System, read_ssp

__all__ = [
    "ALGORITHMS",
    "AlgebraicLoopError",
    "Component",
    "Connection",
    "CosimError",
    "System",
    "gauss_seidel_order",
    "pack_ssp",
    "read_ssp",
    "simulate",
    "ssd_document",
]
