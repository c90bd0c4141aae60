"""The fixed-step master algorithm: Jacobi and Gauss-Seidel sweeps over FMPy's ``FMU2Slave``.

docs/closed-loop.md "Timing convention" is binding. Before the first step every FMU is initialised
and the outputs (start values) are exchanged, as libcosim does: one sweep per FMU, so that a start
value also reaches the FMUs behind a chain of direct feedthrough. Communication point ``k`` is
``t_k = t_0 + k h`` (integer step counting, no drift of ``t``); the result holds ``k = 0..N``.

* Jacobi (libcosim's fixed-step algorithm): every FMU is stepped over ``[t_k, t_k + h]`` with
  the outputs of the last exchange; then all outputs are exchanged.
* Gauss-Seidel: the FMUs are stepped one after another in the order of
  :func:`~pan_fmu.cosim.schedule.gauss_seidel_order`, each with the outputs its predecessors
  have just produced.

Per FMU and step there is one vectorised ``fmi2SetReal`` (connected inputs) and one
``fmi2GetReal`` (connected and recorded real outputs), on buffers allocated once. The steps are
made by the compiled stepper of :mod:`pan_fmu.cosim.stepper` (C, the same calls on the same
buffers), or where it cannot be compiled by :func:`_python_steps`, through the ctypes functions
FMPy has typed (``FMU2Slave.dll``) without FMPy's per-call wrapper, whose status check is done
here; both give the same bits. An FMU call
that fails stops the run with a :class:`CosimError` naming the FMU, the call and the time; it
carries the rows recorded so far in ``.result``.
"""

from __future__ import annotations

import ctypes
import math
import zipfile
from collections import Counter, deque
from collections.abc import Sequence
from contextlib import ExitStack
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException, calloc, free, printLogMessage
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2True,
)
from fmpy.logging import addLoggerProxy
from lxml import etree

from pan_fmu.cosim import archive, stepper
from pan_fmu.cosim.recorder import Recorder
from pan_fmu.cosim.schedule import Dependencies, gauss_seidel_order
from pan_fmu.cosim.system import Component, System, read_ssp
from pan_fmu.fmi.integer import check_integer

ALGORITHMS = ("jacobi", "gauss-seidel")
#: most communication steps of one run (the record holds every one of them in memory)
MAX_STEPS = 1_000_000
_LOG_LINES = 5
#: communication steps per call of the native stepper (signals are handled between calls)
_CHUNK = 1000
_WARNING, _ERROR, _FATAL = 1, 3, 4  # fmi2Warning, fmi2Error, fmi2Fatal
#: the last log messages of each FMU instance, by instance name
_LOGS: dict[str, deque[str]] = {}
#: instance names of the FMUs the running co-simulations have instantiated
_RUNNING: Counter[str] = Counter()


def _log(component, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    """The logger of every FMU instance this master creates: its last messages are kept in
    ``_LOGS``, by instance name; a message of an instance it did not create is printed, as
    FMPy's default logger prints it."""
    name = instance.decode("utf-8", "replace") if instance else ""
    if _RUNNING[name]:
        _LOGS.setdefault(name, deque(maxlen=_LOG_LINES)).append(
            message.decode("utf-8", "replace"))
    else:
        printLogMessage(component, instance, status, category, message)


#: FMPy formats an FMU's log message (a printf format and its arguments, which ctypes cannot
#: pass to Python) in a native proxy, ``fmpy.logging.addLoggerProxy``, that holds one logger for
#: the whole process: the last one it was given. A logger that is then freed leaves every FMU of
#: the process that logs through FMPy calling freed memory (a crash, even in FMPy's default
#: callbacks). So all instances share this one, created once and never freed.
_LOGGER = fmi2CallbackLoggerTYPE(_log)


class CosimError(RuntimeError):
    """An FMU failed during a co-simulation.

    Attributes
    ----------
    component : str
        Instance name of the FMU.
    call : str
        The FMI function that failed.
    time : float
        Communication point at which it failed (s).
    result : numpy.ndarray
        The rows recorded until then, in FMPy's result format.
    """

    def __init__(self, component: str, call: str, time: float, detail: str,
                 result: np.ndarray):
        self.component, self.call, self.time, self.result = component, call, time, result
        super().__init__(f"FMU {component!r}: {call} failed at t = {time:.12g} s: {detail}")


class _Slave:
    """One instantiated FMU with its value references and preallocated buffers."""

    def __init__(self, component: Component, stack: ExitStack):
        self.name = component.name
        self.messages = _LOGS.setdefault(self.name, deque(maxlen=_LOG_LINES))
        self.messages.clear()
        _RUNNING[self.name] += 1
        stack.callback(_RUNNING.subtract, [self.name])  # the last to run: after fmi2FreeInstance
        source = Path(component.source)
        unpacked = source.is_dir()  # the folder of an FMU unpacked by the caller, used as it is
        if not (source.is_file() or unpacked and (source / "modelDescription.xml").is_file()):
            raise ValueError(f"component {self.name!r}: the FMU {component.source} is missing")
        try:
            description = read_model_description(str(component.source), validate=False)
        except (zipfile.BadZipFile, KeyError, OSError, etree.XMLSyntaxError) as error:
            raise ValueError(f"component {self.name!r}: {component.source} is no readable FMU "
                             f"({error})") from error
        if description.coSimulation is None:
            raise ValueError(f"component {self.name!r}: {component.source} is no co-simulation FMU")
        self.variables = {v.name: v for v in description.modelVariables}
        self.dependencies: Dependencies = {
            u.variable.name: None if u.dependencies is None
            else frozenset(d.name for d in u.dependencies)
            for u in description.outputs
        }
        folder = source if unpacked else stack.enter_context(
            archive.unpacked(source, f"pan_fmu_{self.name}_"))
        self.fmu = FMU2Slave(guid=description.guid, unzipDirectory=str(folder),
                             modelIdentifier=description.coSimulation.modelIdentifier,
                             instanceName=self.name)
        self._callbacks = self._make_callbacks()
        self.call = "fmi2Instantiate"
        self.initialised = False
        #: FMI status of the call that failed (None: none failed)
        self.status: int | None = None

    def initialise(self, component: Component, start_time: float, stack: ExitStack) -> None:
        """Instantiate, set up, set the parameters, enter and exit initialisation mode."""
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        stack.callback(self._free)
        self.call = "fmi2SetDebugLogging"
        self.fmu.setDebugLogging(True, [])
        self.call = "fmi2SetupExperiment"
        self.fmu.setupExperiment(startTime=start_time)
        self._set_parameters(component)
        self.call = "fmi2EnterInitializationMode"
        self.fmu.enterInitializationMode()
        self.call = "fmi2ExitInitializationMode"
        self.fmu.exitInitializationMode()
        self.initialised = True

    @staticmethod
    def _make_callbacks() -> fmi2CallbackFunctions:
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _LOGGER
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(callbacks))
        return callbacks

    def _set_parameters(self, component: Component) -> None:
        setters = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                   "Enumeration": self.fmu.setInteger, "Boolean": self.fmu.setBoolean,
                   "String": self.fmu.setString}
        for name, value in component.parameters.items():
            variable = self.variable(name, "parameters")
            value = _parameter_value(f"parameters: component {self.name!r}: {name}",
                                     variable.type, value)
            self.call = f"fmi2Set{variable.type} of {name!r}"
            setters[variable.type]([variable.valueReference], [value])

    def _free(self) -> None:
        """Terminate and free the instance, as far as FMI 2.0 allows after a failed call.

        After fmi2Error only fmi2FreeInstance may follow; after fmi2Fatal no call at all (the
        instance and its library are left as they are). Never masks the failure.
        """
        if self.status == _FATAL:
            return
        try:
            if self.initialised and self.status is None:
                self.fmu.terminate()
            self.fmu.freeInstance()
        except Exception:
            if self.status is None:
                raise

    def variable(self, name: str, role: str):
        """The model variable ``name``; ``ValueError`` naming ``role`` if there is none."""
        if name not in self.variables:
            raise ValueError(f"{role}: component {self.name!r} has no variable {name!r}")
        return self.variables[name]

    def bind(self, inputs: Sequence[str], input_sources: np.ndarray, reals: Sequence[str],
             real_slots: slice, discretes: Sequence[str], discrete_slots: slice) -> None:
        """Allocate the buffers of the per-step calls (see :func:`_Bus`)."""
        self.in_vr, self.in_buf, self.in_values = _buffers(self, inputs, ctypes.c_double)
        self.in_sources = input_sources
        self.out_vr, self.out_buf, self.out_values = _buffers(self, reals, ctypes.c_double)
        self.real_slots = real_slots
        integers = [n for n in discretes if self.variables[n].type != "Boolean"]
        booleans = [n for n in discretes if self.variables[n].type == "Boolean"]
        self.int_vr, self.int_buf, self.int_values = _buffers(self, integers, ctypes.c_int)
        self.bool_vr, self.bool_buf, self.bool_values = _buffers(self, booleans, ctypes.c_int)
        split = discrete_slots.start + len(integers)
        self.int_slots = slice(discrete_slots.start, split)
        self.bool_slots = slice(split, discrete_slots.stop)
        dll, component = self.fmu.dll, self.fmu.component
        self.in_calls = _calls(dll, component, ("fmi2SetReal", self.in_vr, self.in_buf))
        self.step_call = dll.fmi2DoStep
        self.out_calls = _calls(dll, component, ("fmi2GetReal", self.out_vr, self.out_buf),
                                ("fmi2GetInteger", self.int_vr, self.int_buf),
                                ("fmi2GetBoolean", self.bool_vr, self.bool_buf))

    def _check(self, status: int) -> None:
        """A status worse than fmi2Warning raises FMPy's FMICallException, as FMPy's own
        wrapper would."""
        if status > _WARNING:
            raise FMICallException(function=self.call, status=status)

    def _run(self, calls: list[tuple]) -> None:
        """Make the prepared FMI calls, each checked."""
        for self.call, function, args in calls:
            self._check(function(*args))

    def set_inputs(self, bus: np.ndarray) -> None:
        if self.in_calls:
            np.take(bus, self.in_sources, out=self.in_values)
            self._run(self.in_calls)

    def step(self, time: float, step_size: float) -> None:
        self.call = "fmi2DoStep"
        self._check(self.step_call(self.fmu.component, time, step_size, fmi2True))

    def get_outputs(self, bus: np.ndarray, discrete_bus: np.ndarray) -> None:
        self._run(self.out_calls)
        bus[self.real_slots] = self.out_values
        discrete_bus[self.int_slots] = self.int_values
        discrete_bus[self.bool_slots] = self.bool_values


def _calls(dll, component, *calls: tuple[str, ctypes.Array, ctypes.Array]) -> list[tuple]:
    """``(name, function, arguments)`` of each vectorised getter or setter call with values."""
    return [(name, getattr(dll, name), (component, refs, len(refs), buffer))
            for name, refs, buffer in calls if len(refs)]


def _parameter_value(name: str, kind: str, value: object) -> object:
    """``value`` checked against the FMI type ``kind`` (an Integer in 32 bits, ...).

    Raises
    ------
    ValueError
        Naming ``name`` when the value does not fit the type.
    """
    if kind in ("Integer", "Enumeration"):
        return check_integer(name, value)
    if kind == "Real":
        if not _number(value):
            raise ValueError(f"{name}: expected a Real number, got {value!r}")
        return float(value)
    if kind == "Boolean":
        if not isinstance(value, bool | np.bool_):
            raise ValueError(f"{name}: expected a Boolean, got {value!r}")
        return bool(value)
    if not isinstance(value, str):
        raise ValueError(f"{name}: expected a {kind}, got {value!r}")
    return value


def _buffers(slave: _Slave, names: Sequence[str], ctype):
    """Value references, a C buffer and a NumPy view on it, for the variables ``names``."""
    refs = (ctypes.c_uint * len(names))(*(slave.variables[n].valueReference for n in names))
    buffer = (ctype * len(names))()
    view = np.ctypeslib.as_array(buffer) if names else np.empty(0)
    return refs, buffer, view


class _Bus:
    """Where each real output lives in the exchange vector, and what each input reads.

    The real bus holds, FMU after FMU, the outputs that are connected or recorded (so that
    each FMU fills one contiguous slice with one ``fmi2GetReal``); the discrete bus holds the
    recorded integers then booleans of each FMU. ``fields`` lists the recorded columns.
    """

    def __init__(self, system: System, slaves: dict[str, _Slave], record: Sequence[str] | None):
        reals: dict[str, list[str]] = {name: [] for name in slaves}
        discretes: dict[str, list[str]] = {name: [] for name in slaves}
        for c in system.connections:
            _check_connection(c, slaves)
            _add_once(reals[c.start_component], c.start_variable)
        recorded = []  # (field, FMI type)
        for field in _recorded(slaves, record):
            component, variable = field.split(".", 1)
            kind = slaves[component].variables[variable].type
            _add_once((reals if kind == "Real" else discretes)[component], variable)
            recorded.append((field, kind))
        for name, slave in slaves.items():  # integers first, then booleans
            discretes[name].sort(key=lambda v, s=slave: s.variables[v].type == "Boolean")
        real_slot = {f"{n}.{v}": j for j, (n, v) in
                     enumerate((n, v) for n in slaves for v in reals[n])}
        discrete_slot = {f"{n}.{v}": j for j, (n, v) in
                         enumerate((n, v) for n in slaves for v in discretes[n])}
        for name, slave in slaves.items():
            inputs = [c for c in system.connections if c.end_component == name]
            sources = np.array([real_slot[f"{c.start_component}.{c.start_variable}"]
                                for c in inputs], dtype=np.intp)
            slave.bind([c.end_variable for c in inputs], sources,
                       reals[name], _slots(real_slot, name, reals[name]),
                       discretes[name], _slots(discrete_slot, name, discretes[name]))
        self.fields = [(field, kind, (real_slot if kind == "Real" else discrete_slot)[field])
                       for field, kind in recorded]
        self.values = np.zeros(len(real_slot))
        self.discrete = np.zeros(len(discrete_slot), dtype=np.int32)


def _slots(slot: dict[str, int], component: str, variables: Sequence[str]) -> slice:
    """The contiguous bus slice of ``component``'s ``variables``."""
    first = slot[f"{component}.{variables[0]}"] if variables else 0
    return slice(first, first + len(variables))


def _add_once(names: list[str], name: str) -> None:
    if name not in names:
        names.append(name)


def _check_connection(connection, slaves: dict[str, _Slave]) -> None:
    start = slaves[connection.start_component].variable(connection.start_variable,
                                                        f"connection '{connection}'")
    end = slaves[connection.end_component].variable(connection.end_variable,
                                                    f"connection '{connection}'")
    if start.causality != "output" or end.causality != "input":
        raise ValueError(
            f"connection '{connection}' must go from an output to an input, not from "
            f"{start.causality} to {end.causality}"
        )
    if start.type != "Real" or end.type != "Real":
        raise ValueError(f"connection '{connection}': only Real connections are supported")


def _recorded(slaves: dict[str, _Slave], record: Sequence[str] | None) -> list[str]:
    """Field names to record: ``record`` checked, or every output of every FMU."""
    if record is None:
        return [f"{name}.{v.name}" for name, slave in slaves.items()
                for v in slave.variables.values()
                if v.causality == "output" and v.type in ("Real", "Integer", "Boolean")]
    if len(set(record)) != len(record):
        raise ValueError(f"record: names a variable twice ({list(record)})")
    for field in record:
        component, _, variable = field.partition(".")
        if component not in slaves:
            raise ValueError(f"record: {field!r} names no component of the system")
        kind = slaves[component].variable(variable, "record").type
        if kind not in ("Real", "Integer", "Enumeration", "Boolean"):
            raise ValueError(f"record: {field!r} is a {kind}, which cannot be recorded")
    return list(record)


def simulate(system: System | str | Path, stop_time: float | None = None,
             step_size: float | None = None, algorithm: str = "jacobi",
             record: Sequence[str] | None = None) -> np.ndarray:
    """Co-simulate a system of FMUs with a fixed communication step.

    Parameters
    ----------
    system : System, str or Path
        A :class:`System`, or the path of an ``.ssp`` archive (read with FMPy's SSP reader;
        see :func:`~pan_fmu.cosim.system.read_ssp`).
    stop_time : float, optional
        End of the run (s); default: the system's default experiment.
    step_size : float, optional
        Communication step (s); default: the system's (SSD: ``osp:FixedStepAlgorithm``).
        ``stop_time - start_time`` must be a whole number of steps.
    algorithm : {"jacobi", "gauss-seidel"}
        Jacobi (libcosim's fixed-step algorithm) or a Gauss-Seidel sweep ordered from the
        connection graph (an algebraic loop raises
        :class:`~pan_fmu.cosim.schedule.AlgebraicLoopError`, naming it).
    record : sequence of str, optional
        Variables to record, as ``"component.variable"``; default: every output.

    Returns
    -------
    numpy.ndarray
        FMPy's result format: a structured array, field ``time`` then ``component.variable``
        fields, one row per communication point ``t_0, t_0 + h, ..., stop_time``.

    Raises
    ------
    ValueError
        For a bad argument, an unreadable or malicious archive, a missing FMU, a connection or
        parameter that names an unknown variable.
    CosimError
        If an FMU call fails; ``.result`` holds the rows recorded until then.

    Examples
    --------
    >>> from pan_fmu.cosim import simulate
    >>> result = simulate("build/scalar.ssp", algorithm="gauss-seidel")   # doctest: +SKIP
    >>> result["plant.x"][-1]                                              # doctest: +SKIP
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {ALGORITHMS}, not {algorithm!r}")
    if isinstance(system, System):
        return _run(system, stop_time, step_size, algorithm, record)
    with archive.unpacked(system, prefix="pan_fmu_ssp_") as folder:
        return _run(read_ssp(system, folder), stop_time, step_size, algorithm, record)


def _time(value: object) -> bool:
    """True for a finite number of seconds (a bool is none)."""
    return _number(value) and math.isfinite(value)


def _number(value: object) -> bool:
    """True for a Python or NumPy number that is not a bool."""
    return (not isinstance(value, bool | np.bool_)
            and isinstance(value, int | float | np.integer | np.floating))


def _steps(system: System, stop_time: float | None, step_size: float | None) -> tuple[float, int]:
    stop = system.stop_time if stop_time is None else stop_time
    h = system.step_size if step_size is None else step_size
    if not (_time(h) and h > 0):
        raise ValueError(f"step_size must be a positive finite number (s), not {h!r}")
    if not (_time(stop) and stop > system.start_time):
        raise ValueError(f"stop_time must be finite and after {system.start_time}, not {stop!r}")
    if (stop - system.start_time) / h > MAX_STEPS:
        raise ValueError(f"step_size: {h!r} s makes {(stop - system.start_time) / h:.4g} steps "
                         f"from {system.start_time} to {stop} s, more than {MAX_STEPS}")
    count = round((stop - system.start_time) / h)
    if count < 1 or not math.isclose(count * h, stop - system.start_time, rel_tol=1e-9):
        raise ValueError(
            f"stop_time - start_time = {stop - system.start_time} s is not a whole number of "
            f"steps of step_size = {h} s"
        )
    return h, count


def _run(system: System, stop_time, step_size, algorithm, record) -> np.ndarray:
    h, count = _steps(system, stop_time, step_size)
    t0 = system.start_time
    with ExitStack() as stack:
        slaves: dict[str, _Slave] = {}
        for component in system.components:
            slaves[component.name] = _open(component, t0, stack)
        bus = _Bus(system, slaves, record)
        if algorithm == "jacobi":
            order = list(slaves.values())
        else:
            names = gauss_seidel_order(list(slaves), system.connections,
                                       {n: s.dependencies for n, s in slaves.items()})
            order = [slaves[n] for n in names]
        recorder = Recorder(count + 1, len(bus.values), len(bus.discrete), bus.fields)
        gauss_seidel = algorithm == "gauss-seidel"
        slave = order[0]
        try:
            for _sweep in order:  # propagates start values through direct feedthrough too
                for slave in order:
                    slave.set_inputs(bus.values)
                    slave.get_outputs(bus.values, bus.discrete)
            recorder.record(t0, bus.values, bus.discrete)
        except Exception as error:
            raise _failure(slave, t0, error, recorder.result()) from error
        native = stepper.library()
        if native is None:
            _python_steps(order, bus, recorder, gauss_seidel, t0, h, count)
        else:
            _native_steps(native, order, bus, recorder, gauss_seidel, t0, h, count)
        return recorder.result()


def _python_steps(order, bus, recorder, gauss_seidel, t0, h, count) -> None:
    """The communication steps 0 .. count - 1, each recorded; a failing call raises the
    :class:`CosimError` of :func:`_failure`."""
    slave, time = order[0], t0
    try:
        for k in range(count):
            time = t0 + k * h
            for slave in order:
                slave.set_inputs(bus.values)
                slave.step(time, h)
                if gauss_seidel:
                    slave.get_outputs(bus.values, bus.discrete)
            if not gauss_seidel:
                for slave in order:
                    slave.get_outputs(bus.values, bus.discrete)
            recorder.record(t0 + (k + 1) * h, bus.values, bus.discrete)
    except Exception as error:
        raise _failure(slave, time, error, recorder.result()) from error


def _native_steps(native, order, bus, recorder, gauss_seidel, t0, h, count) -> None:
    """:func:`_python_steps` made by the compiled stepper, :data:`_CHUNK` steps per call."""
    steps = stepper.NativeSteps(native, order, bus, recorder, gauss_seidel, t0, h)
    for first in range(0, count, _CHUNK):
        last = min(first + _CHUNK, count)
        failure = steps.run(first, last)
        if failure is None:
            recorder.filled(last + 1)
            continue
        k, member, call, status = failure
        recorder.filled(k + 1)
        slave = order[member]
        slave.call = call
        error = FMICallException(function=call, status=status)
        raise _failure(slave, t0 + k * h, error, recorder.result()) from error


def _open(component: Component, start_time: float, stack: ExitStack) -> _Slave:
    """Instantiate and initialise one FMU; a failing FMI call names it at ``start_time``."""
    slave = _Slave(component, stack)
    try:
        slave.initialise(component, start_time, stack)
    except ValueError:
        raise
    except Exception as error:
        raise _failure(slave, start_time, error,
                       np.empty(0, dtype=[("time", np.float64)])) from error
    return slave


def _failure(slave: _Slave, time: float, error: Exception, result: np.ndarray) -> CosimError:
    """The error to raise for ``slave``'s failed call (its status decides what ``_free`` does)."""
    slave.status = getattr(error, "status", _ERROR)
    detail = str(error)
    if slave.messages:
        detail += "; FMU log: " + " | ".join(slave.messages)
    return CosimError(slave.name, getattr(error, "function", slave.call), time, detail, result)
