"""The master's communication steps in C: ``stepper.c``, compiled on first use.

The fixed-step loop of :mod:`pan_fmu.cosim.master` makes, per FMU and step, one
``fmi2SetReal``, one ``fmi2DoStep`` and one to three getters, then copies the outputs into the
exchange bus and the bus into the record. With the FMUs' native front answering the getters
and setters in place, the Python around those calls (ctypes argument handling, NumPy slices, the
status checks) cost about as much as the cheaper FMUs' whole step. ``stepper.c`` makes the same
calls in the same order on the same buffers, and computes the same communication times
(``t0 + k h`` in double precision), so a run gives the same bits with it and without it.

It is compiled with the system C compiler ``cc`` on first use, into the ``__pycache__`` folder
beside this module (or, where that cannot be written, a folder of the user's in the system's
temporary directory), once per source and platform. Where there is no compiler, on a platform
other than Linux and macOS, or with ``PAN_FMU_NATIVE_MASTER=0`` in the environment, the
master runs its Python loop: the same results, slower.

Examples
--------
>>> library() is None or hasattr(library(), "pan_cosim_steps")
True
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["CALLS", "ENVIRONMENT", "SOURCE", "NativeSteps", "library"]

SOURCE = Path(__file__).resolve().parent / "stepper.c"
#: set to "0" to run the master's Python loop
ENVIRONMENT = "PAN_FMU_NATIVE_MASTER"
#: the FMI function of each call number of ``stepper.c``
CALLS = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean")

_POINTER = ctypes.c_void_p
_SIZE = ctypes.c_size_t


class _Member(ctypes.Structure):
    _fields_ = [
        ("component", _POINTER),
        ("set_real", _POINTER), ("do_step", _POINTER), ("get_real", _POINTER),
        ("get_integer", _POINTER), ("get_boolean", _POINTER),
        ("n_in", _SIZE), ("in_vr", _POINTER), ("in_sources", _POINTER), ("in_values", _POINTER),
        ("n_out", _SIZE), ("out_vr", _POINTER), ("out_values", _POINTER), ("real_slot", _SIZE),
        ("n_int", _SIZE), ("int_vr", _POINTER), ("int_values", _POINTER), ("int_slot", _SIZE),
        ("n_bool", _SIZE), ("bool_vr", _POINTER), ("bool_values", _POINTER),
        ("bool_slot", _SIZE),
    ]


class _Failure(ctypes.Structure):
    _fields_ = [("step", ctypes.c_long), ("member", ctypes.c_long), ("call", ctypes.c_int),
                ("status", ctypes.c_int)]


class _Buses(ctypes.Structure):
    _fields_ = [("bus", _POINTER), ("discrete", _POINTER), ("n_bus", _SIZE),
                ("n_discrete", _SIZE), ("times", _POINTER), ("reals", _POINTER),
                ("discretes", _POINTER)]


def _compile(folder: Path) -> Path:
    """``stepper.c`` compiled into ``folder`` (kept there: named after the source's and the
    command's hash, written under a temporary name and renamed, so that processes compiling
    at once never load half a file; the library of an earlier source is removed)."""
    import fmpy

    headers = Path(fmpy.__file__).parent / "c-code"
    command = ["cc", "-shared", "-fPIC", "-O2", "-ffp-contract=off", f"-I{headers}"]
    digest = hashlib.sha256(SOURCE.read_bytes() + " ".join(command).encode()
                            + sys.platform.encode()).hexdigest()[:16]
    target = folder / f"stepper-{digest}.so"
    if not target.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        partial = Path(tempfile.mkstemp(dir=folder, suffix=".so")[1])
        try:
            subprocess.run([*command, str(SOURCE), "-o", str(partial)], check=True,
                           capture_output=True)
            partial.replace(target)
        finally:
            partial.unlink(missing_ok=True)
        for stale in folder.glob("stepper-*.so"):  # of an earlier source
            if stale != target:
                stale.unlink(missing_ok=True)
    return target


def _folders() -> tuple[Path, ...]:
    """Where the compiled stepper is kept, in the order tried."""
    return (SOURCE.parent / "__pycache__", Path(tempfile.gettempdir()) / f"pan_fmu-{os.getuid()}")


@functools.cache
def library() -> ctypes.CDLL | None:
    """The compiled stepper, compiled on first use; None where it cannot be (module doc)."""
    if os.environ.get(ENVIRONMENT) == "0" or not sys.platform.startswith(("linux", "darwin")):
        return None
    for folder in _folders():
        try:
            lib = ctypes.CDLL(str(_compile(folder)))
        except (OSError, subprocess.CalledProcessError, ImportError):
            continue
        lib.pan_cosim_steps.restype = ctypes.c_int
        lib.pan_cosim_steps.argtypes = [
            ctypes.POINTER(_Member), ctypes.c_long, ctypes.c_int, ctypes.c_double,
            ctypes.c_double, ctypes.c_long, ctypes.c_long, ctypes.POINTER(_Buses),
            ctypes.POINTER(_Failure)]
        return lib
    return None


def _address(array) -> int:
    """The address of a ctypes array or of a C-contiguous NumPy array (0 when empty)."""
    if isinstance(array, np.ndarray):
        assert array.flags.c_contiguous
        return array.ctypes.data if array.size else 0
    return ctypes.addressof(array) if len(array) else 0


def _function(dll, name: str) -> int:
    return ctypes.cast(getattr(dll, name), ctypes.c_void_p).value


class NativeSteps:
    """The communication steps of one run, made by ``stepper.c``.

    Parameters
    ----------
    library : ctypes.CDLL
        The compiled stepper (:func:`library`).
    order : sequence of pan_fmu.cosim.master._Slave
        The FMUs, bound to their buffers, in the order of the master's sweep.
    bus : pan_fmu.cosim.master._Bus
        The exchange buses.
    recorder : pan_fmu.cosim.recorder.Recorder
        Where each step's row is written, in place.
    gauss_seidel : bool
        Gauss-Seidel (else Jacobi) sweeps.
    t0, h : float
        Start time and communication step (s).
    """

    def __init__(self, library: ctypes.CDLL, order: Sequence, bus, recorder, gauss_seidel: bool,
                 t0: float, h: float):
        self._function = library.pan_cosim_steps
        self._members = (_Member * len(order))(*(self._member(slave) for slave in order))
        self._buses = _Buses(_address(bus.values), _address(bus.discrete), bus.values.size,
                             bus.discrete.size, _address(recorder.times),
                             _address(recorder.reals), _address(recorder.discretes))
        self._arguments = (self._members, len(order), int(gauss_seidel), t0, h)
        self._failure = _Failure()

    @staticmethod
    def _member(slave) -> _Member:
        dll = slave.fmu.dll
        functions = [_function(dll, name) for name in CALLS]
        sources = slave.in_sources
        assert sources.dtype == np.intp
        return _Member(
            slave.fmu.component, *functions,
            len(slave.in_vr), _address(slave.in_vr), _address(sources),
            _address(slave.in_values),
            len(slave.out_vr), _address(slave.out_vr), _address(slave.out_values),
            slave.real_slots.start,
            len(slave.int_vr), _address(slave.int_vr), _address(slave.int_values),
            slave.int_slots.start,
            len(slave.bool_vr), _address(slave.bool_vr), _address(slave.bool_values),
            slave.bool_slots.start)

    def run(self, first: int, last: int) -> tuple[int, int, str, int] | None:
        """Make steps ``first .. last - 1``, recording rows ``first + 1 .. last``.

        Returns
        -------
        tuple or None
            None when every call succeeded; else ``(k, member, call, status)`` of the call
            whose status was worse than fmi2Warning: its step, the index of its FMU in
            ``order``, the FMI function's name and the status. Rows up to ``k`` are recorded.
        """
        failure = self._failure
        if self._function(*self._arguments, first, last, ctypes.byref(self._buses),
                          ctypes.byref(failure)):
            return None
        return failure.step, failure.member, CALLS[failure.call], failure.status
