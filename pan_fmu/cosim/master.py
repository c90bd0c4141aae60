"""The fixed-step master algorithm: Jacobi and Gauss-Seidel sweeps over FMPy's FMI 2.0 and FMI
3.0 slaves.

docs/closed-loop.md "Timing convention" is binding. Before the first step the start values are
exchanged as libcosim exchanges them, in initialisation mode: as many Jacobi sweeps as there
are FMUs, each FMU getting its outputs with its inputs as the sweep before left them (the first
sweep with its inputs' start values), then a last sweep in which each FMU sets its inputs,
leaves initialisation mode and gets its outputs, recorded as row 0. A start value so crosses
chains of direct feedthrough, and an input keeps its own start value until the first exchange
(in an algebraic loop too). Communication point ``k`` is ``t_0 + k h`` (integer step counting, no
drift of ``t``); the result holds ``k = 0..N``.

* Jacobi (libcosim's fixed-step algorithm): every FMU is stepped over ``[t_k, t_k + h]`` with
  the outputs of the last exchange; then all outputs are exchanged. An algebraic loop (a
  cycle of direct feedthrough) is run so, each of its links one step late, and reported: a
  :class:`CosimWarning` and an entry of the result's ``warnings``.
* Gauss-Seidel: the FMUs are stepped one after another in the order of
  :func:`~pan_fmu.cosim.schedule.gauss_seidel_order`, each with the outputs its predecessors
  have just produced; an algebraic loop has no such order and is refused.

Per FMU and step there is one setter per FMI type of its connected inputs and one getter per
FMI type of its connected and recorded outputs, on buffers allocated once
(:mod:`pan_fmu.cosim.slaves`); each value crosses its connection through the conversion
:mod:`pan_fmu.cosim.links` planned for it. Where every FMU is an FMI 2.0 FMU, every connection a
Real one that needs no conversion, no String is recorded and no input comes from outside, the
steps are made by the compiled stepper of :mod:`pan_fmu.cosim.stepper` (C, the same calls on the
same buffers); otherwise, or where it cannot be compiled, by :meth:`_Run.step` in Python: both
give the same bits.

An FMU whose step answers fmi2Discard (fmi3Discard, or FMI 3.0's ``terminateSimulation``) ends
the run cleanly, as FMPy's ``simulate_fmu`` ends it: when the FMU reached the end of the step,
the other FMUs make theirs and the row is recorded; when it stopped inside the step, the rows
end at the step's start (with one FMU, one more row at its last successful time, FMPy's last
row). The result's ``status`` is then ``"ended"``. Any other failing FMU call stops the run with
a :class:`CosimError` naming the FMU, the call and the time; it carries the rows recorded so far
in ``.result``.
"""

from __future__ import annotations

import copy
import math
import warnings
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.simulation import Input

from pan_fmu.cosim import archive, stepper, variables
from pan_fmu.cosim.links import Link
from pan_fmu.cosim.messages import Message, MessageLog
from pan_fmu.cosim.recorder import Recorder
from pan_fmu.cosim.result import ENDED, CosimResult
from pan_fmu.cosim.schedule import algebraic_loops, gauss_seidel_order
from pan_fmu.cosim.slaves import ERROR, Slave, open_slave
from pan_fmu.cosim.system import System, read_ssp

ALGORITHMS = ("jacobi", "gauss-seidel")
#: most communication steps of one run (the record holds every one of them in memory)
MAX_STEPS = 1_000_000
#: communication steps per call of the native stepper (signals are handled between calls)
_CHUNK = 1000
_BUSES = ("real", "discrete", "string")
_BUS_TYPES = {"real": np.float64, "discrete": np.int64, "string": object}


class CosimWarning(UserWarning):
    """What the master has to say about a run that it runs all the same (an algebraic loop
    under Jacobi); also listed in the result's ``warnings``."""


class CosimError(RuntimeError):
    """An FMU failed during a co-simulation.

    Attributes
    ----------
    component : str
        Instance name of the FMU.
    call : str
        The FMI function that failed (or the connection whose value could not cross).
    time : float
        Communication point at which it failed (s).
    result : CosimResult
        The rows recorded until then, in FMPy's result format, with the FMUs' messages.
    """

    def __init__(self, component: str, call: str, time: float, detail: str,
                 result: np.ndarray):
        self.component, self.call, self.time, self.result = component, call, time, result
        super().__init__(f"FMU {component!r}: {call} failed at t = {time:.12g} s: {detail}")


class _Bus:
    """Where each output lives in the exchange buses, and what each input reads.

    Each bus (``real``, ``discrete``, ``string``: :mod:`pan_fmu.cosim.kinds`) holds, FMU after
    FMU and FMI type after FMI type, the outputs that are connected or recorded, so that each
    getter fills one contiguous slice. ``fields`` lists the recorded columns.
    """

    def __init__(self, slaves: dict[str, Slave], links: Sequence[Link],
                 record: Sequence[str]):
        wanted: dict[str, list[str]] = {name: [] for name in slaves}
        for link in links:
            _add_once(wanted[link.connection.start_component], link.connection.start_variable)
        for field in record:
            component, variable = field.split(".", 1)
            _add_once(wanted[component], variable)
        self.slot: dict[tuple[str, str], tuple[str, int]] = {}
        widths = dict.fromkeys(_BUSES, 0)
        outputs: dict[str, list] = {}
        for name, slave in slaves.items():
            outputs[name] = []
            for kind, names in _by_function(slave, wanted[name]):
                outputs[name].append((kind, names, kind.bus, widths[kind.bus]))
                for variable in names:
                    self.slot[(name, variable)] = (kind.bus, widths[kind.bus])
                    widths[kind.bus] += 1
        for name, slave in slaves.items():
            inputs = []
            mine = [link for link in links if link.connection.end_component == name]
            for function in dict.fromkeys(link.end.function for link in mine):
                group = [link for link in mine if link.end.function == function]
                sources = np.array([self.slot[(link.connection.start_component,
                                               link.connection.start_variable)][1]
                                    for link in group], dtype=np.intp)
                inputs.append((group[0].end, group, group[0].end.bus, sources))
            slave.bind(outputs[name], inputs)
        self.fields = [(field, slaves[field.split(".", 1)[0]].kind(field.split(".", 1)[1], ""),
                        *self.slot[tuple(field.split(".", 1))]) for field in record]
        self.widths = widths
        self.buses = {name: np.zeros(widths[name], dtype=_BUS_TYPES[name]) for name in _BUSES}
        self.buses["string"][:] = ""
        self.values, self.discrete = self.buses["real"], self.buses["discrete"]

    def snapshot(self) -> dict[str, np.ndarray]:
        """Copies of the buses."""
        return {name: bus.copy() for name, bus in self.buses.items()}


def _by_function(slave: Slave, names: list[str]):
    """``(kind, names)`` per FMI getter type of ``names``, in order of first appearance."""
    groups: dict[str, tuple] = {}
    for name in names:
        kind = slave.kind(name, "record")
        groups.setdefault(kind.function, (kind, []))[1].append(name)
    return list(groups.values())


def _add_once(names: list[str], name: str) -> None:
    if name not in names:
        names.append(name)


def _recorded(slaves: dict[str, Slave], record: Sequence[str] | None) -> list[str]:
    """Field names to record: ``record`` checked, or every output of every FMU that the
    master carries."""
    if record is None:
        return [f"{name}.{v.name}" for name, slave in slaves.items()
                for v in slave.variables.values()
                if v.causality == "output" and variables.carried(slave.description, v)]
    if len(set(record)) != len(record):
        raise ValueError(f"record: names a variable twice ({list(record)})")
    for field in record:
        component, _, variable = field.partition(".")
        if component not in slaves:
            raise ValueError(f"record: {field!r} names no component of the system")
        slaves[component].kind(variable, "record")
    return list(record)


def _external(signals: np.ndarray | None, slaves: dict[str, Slave], system: System) -> None:
    """Give each slave FMPy's ``Input`` of its columns of ``signals`` (module doc of
    :func:`simulate`)."""
    if signals is None:
        return
    names = getattr(getattr(signals, "dtype", None), "names", None)
    if not names or len(names) < 2 or getattr(signals, "ndim", 0) != 1:
        raise ValueError("input: expected a structured array of rows, time first, then "
                         "'component.variable' columns, as FMPy's simulate_fmu takes it")
    times = np.asarray(signals[names[0]], dtype=float)
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) < 0):
        raise ValueError(f"input: its time column {names[0]!r} must be finite and "
                         "non-decreasing")
    connected = {(c.end_component, c.end_variable) for c in system.connections}
    columns: dict[str, list[tuple[str, str]]] = {}
    for column in names[1:]:
        component, _, variable = column.partition(".")
        if component not in slaves:
            raise ValueError(f"input: {column!r} names no component of the system")
        v = slaves[component].variable(variable, "input")
        if slaves[component].kind(variable, "input").signal == "String":
            raise ValueError(f"input: {column!r} is a String, which FMPy's Input does not set")
        if not (v.causality == "input" or v.variability == "tunable"):
            raise ValueError(f"input: {column!r} is no input nor tunable parameter "
                             f"({v.causality}, {v.variability})")
        if (component, variable) in connected:
            raise ValueError(f"input: {column!r} is connected already")
        columns.setdefault(component, []).append((column, variable))
    for component, pairs in columns.items():
        slave = slaves[component]
        own = np.empty(len(signals), dtype=[("time", float)] + [
            (variable, signals.dtype[column]) for column, variable in pairs])
        own["time"] = times
        for column, variable in pairs:
            own[variable] = signals[column]
        description = copy.copy(slave.description)
        description.modelVariables = [slave.variables[v] for _, v in pairs]
        slave.external = Input(slave.fmu, description, own)


def simulate(system: System | str | Path, stop_time: float | None = None,
             step_size: float | None = None, algorithm: str = "jacobi",
             record: Sequence[str] | None = None, input: np.ndarray | None = None,
             logger: Callable[[Message], object] | None = None) -> CosimResult:
    """Co-simulate a system of FMUs (FMI 2.0 and 3.0 co-simulation) with a fixed step.

    Parameters
    ----------
    system : System, str or Path
        A :class:`System`, or the path of an ``.ssp`` archive (read with FMPy's SSP reader;
        see :func:`~pan_fmu.cosim.system.read_ssp`).
    stop_time : float, optional
        End of the run (s); default: the system's default experiment. Given to every FMU as
        its stop time (``fmi2SetupExperiment``, ``fmi3EnterInitializationMode``).
    step_size : float, optional
        Communication step (s); default: the system's (SSD: ``osp:FixedStepAlgorithm``).
        ``stop_time - start_time`` must be a whole number of steps.
    algorithm : {"jacobi", "gauss-seidel"}
        Jacobi (libcosim's fixed-step algorithm) or a Gauss-Seidel sweep ordered from the
        connection graph (an algebraic loop raises
        :class:`~pan_fmu.cosim.schedule.AlgebraicLoopError`, naming it).
    record : sequence of str, optional
        Variables to record, as ``"component.variable"``; default: every output.
    input : numpy.ndarray, optional
        Values from outside the system, as FMPy's ``simulate_fmu(input=...)`` takes them: a
        structured array, its first field the time, each other field a ``component.variable``
        that is an unconnected input or a tunable parameter. FMPy's ``Input`` applies them: a
        continuous Real interpolated linearly, the others held from their last time, the
        first row before it and the last after it; set in initialisation mode, then before
        every step.
    logger : callable, optional
        Called with each log message of the FMUs, a
        :class:`~pan_fmu.cosim.messages.Message` (component, status, category, text), as it
        is logged; the result holds them all in ``messages``.

    Returns
    -------
    CosimResult
        FMPy's result format: a structured array, field ``time`` then ``component.variable``
        fields, one row per communication point ``t_0, t_0 + h, ..., stop_time``; its
        ``status``, ``messages`` and ``warnings`` (:mod:`pan_fmu.cosim.result`).

    Raises
    ------
    ValueError
        For a bad argument, an unreadable or malicious archive, a missing FMU, a connection,
        parameter or input that names an unknown variable, or a connection the master does not
        run (types, units, transformation: :mod:`pan_fmu.cosim.links`).
    CosimError
        If an FMU call fails; ``.result`` holds the rows recorded until then.

    Examples
    --------
    >>> from pan_fmu.cosim import simulate
    >>> result = simulate("build/scalar.ssp", algorithm="gauss-seidel")   # doctest: +SKIP
    >>> result["plant.x"][-1], result.status                              # doctest: +SKIP
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {ALGORITHMS}, not {algorithm!r}")
    if logger is not None and not callable(logger):
        raise ValueError(f"logger must be callable, not {logger!r}")
    if isinstance(system, System):
        return _run(system, stop_time, step_size, algorithm, record, input, logger)
    with archive.unpacked(system, prefix="pan_fmu_ssp_") as folder:
        return _run(read_ssp(system, folder), stop_time, step_size, algorithm, record, input,
                    logger)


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


def _run(system: System, stop_time, step_size, algorithm, record, signals,
         logger) -> CosimResult:
    h, count = _steps(system, stop_time, step_size)
    t0 = system.start_time
    log = MessageLog(logger)
    with ExitStack() as stack:
        slaves = {c.name: open_slave(c, stack, log) for c in system.components}
        links = variables.plan_links(system, {n: s.description for n, s in slaves.items()})
        for component in system.components:
            variables.check_parameters(component, slaves[component.name].description)
        fields = _recorded(slaves, record)
        _external(signals, slaves, system)
        dependencies = {n: s.dependencies for n, s in slaves.items()}
        if algorithm == "gauss-seidel":
            order = [slaves[n] for n in gauss_seidel_order(list(slaves), system.connections,
                                                           dependencies)]
            notes = []
        else:
            order = list(slaves.values())
            notes = [_loop_note(loop) for loop in
                     algebraic_loops(list(slaves), system.connections, dependencies)]
        for component in system.components:
            _initialise(slaves[component.name], component, t0, t0 + count * h, stack, log)
        run = _Run(order, _Bus(slaves, links, fields), algorithm == "gauss-seidel", t0, h, count,
                   log, notes)
        for note in notes:
            warnings.warn(note, CosimWarning, stacklevel=3)
        return run.simulate(signals is None)


def _loop_note(loop) -> str:
    links = ", ".join(str(c) for c in loop)
    return (f"algebraic loop {links}: run under Jacobi as libcosim runs it, each of its "
            "connections carrying the value of the previous communication point (not solved)")


def _initialise(slave: Slave, component, start: float, stop: float, stack: ExitStack,
                log: MessageLog) -> None:
    """Instantiate one FMU and take it into initialisation mode; a failing FMI call names it
    at ``start``."""
    try:
        slave.initialise(component, start, stop, stack)
    except ValueError:
        raise
    except Exception as error:
        empty = np.empty(0, dtype=[("time", np.float64)])
        raise _failure(slave, start, error, _result(empty, log, [])) from error


@dataclass
class _Ending:
    """An FMU ended the run: which, and at what time."""

    slave: Slave
    time: float


class _Run:
    """The exchange of the start values and the communication steps of one run."""

    def __init__(self, order: list[Slave], bus: _Bus, gauss_seidel: bool, t0: float, h: float,
                 count: int, log: MessageLog, notes: list[str]):
        self.order, self.bus, self.gauss_seidel = order, bus, gauss_seidel
        self.t0, self.h, self.count, self.log, self.notes = t0, h, count, log, notes
        self.recorder = Recorder(count + 2, bus.widths, bus.fields)
        self.current = order[0]  # the slave whose call is being made

    def simulate(self, native_allowed: bool) -> CosimResult:
        """Exchange the start values, make the steps, return the result."""
        self._guarded(self.t0, self._exchange)
        native = stepper.library() if native_allowed else None
        if native is not None and all(s.native for s in self.order) and \
                not self.bus.widths["string"]:
            ending = self._native_steps(native)
        else:
            ending = self._python_steps()
        return self.result(ending)

    def result(self, ending: _Ending | None = None) -> CosimResult:
        extra = {} if ending is None else {
            "status": ENDED, "ended_by": ending.slave.name,
            "ended_call": f"fmi{ending.slave.version}DoStep", "last_successful_time": ending.time}
        return _result(self.recorder.result(), self.log, self.notes, **extra)

    def _guarded(self, time: float, work: Callable, *arguments):
        """``work(*arguments)``; a failing call raises the :class:`CosimError` of
        :func:`_failure`."""
        try:
            return work(*arguments)
        except Exception as error:
            raise _failure(self.current, time, error, self.result()) from error

    def _exchange(self) -> None:
        """The start values, as libcosim exchanges them (module doc), recorded as row 0."""
        buses = self.bus.buses
        for sweep in range(len(self.order) + 1):
            previous = self.bus.snapshot() if sweep else None
            for slave in self.order:
                self.current = slave
                if previous is not None:
                    slave.set_inputs(previous)
                if sweep == len(self.order):
                    slave.exit_initialisation()
                slave.get_outputs(buses)
        self.recorder.record(self.t0, buses)

    def _python_steps(self, first: int = 0) -> _Ending | None:
        for k in range(first, self.count):
            ending = self._guarded(self.t0 + k * self.h, self.step, k)
            if ending is not None:
                return ending
        return None

    def step(self, k: int, first: int = 0, ending: _Ending | None = None) -> _Ending | None:
        """Make communication step ``k`` from the FMU ``first`` of the order on, and record
        row ``k + 1``; an FMU that ends the run inside the step ends it there."""
        time, end = self.t0 + k * self.h, self.t0 + (k + 1) * self.h
        buses = self.bus.buses
        for slave in self.order[first:]:
            self.current = slave
            slave.apply_external(time)
            slave.set_inputs(buses)
            reached = slave.step(time, self.h)
            if reached is not None:
                ending = ending or _Ending(slave, reached)
                if not math.isclose(reached, end, rel_tol=1e-9, abs_tol=1e-9 * self.h):
                    return self._stopped(ending)
            if self.gauss_seidel:
                slave.get_outputs(buses)
        if not self.gauss_seidel:
            for slave in self.order:
                self.current = slave
                slave.get_outputs(buses)
        self.recorder.record(end, buses)
        return ending

    def _stopped(self, ending: _Ending) -> _Ending:
        """An FMU stopped inside a step: with one FMU, FMPy's last row at its last successful
        time; the rows of a system end at the step's start."""
        if len(self.order) == 1 and ending.time > self.recorder.times[self.recorder.count - 1]:
            self.current.get_outputs(self.bus.buses)
            self.recorder.record(ending.time, self.bus.buses)
        return ending

    def _native_steps(self, native) -> _Ending | None:
        """:meth:`step` made by the compiled stepper, :data:`_CHUNK` steps per call."""
        steps = stepper.NativeSteps(native, self.order, self.bus, self.recorder,
                                    self.gauss_seidel, self.t0, self.h)
        for first in range(0, self.count, _CHUNK):
            last = min(first + _CHUNK, self.count)
            failure = steps.run(first, last)
            if failure is None:
                self.recorder.filled(last + 1)
                continue
            k, member, call, status = failure
            self.recorder.filled(k + 1)
            self.current = self.order[member]
            self.current.call = call
            time = self.t0 + k * self.h
            if call == "fmi2DoStep" and status == 2:  # fmi2Discard: the run ends cleanly
                return self._guarded(time, self._discarded, k, member, time)
            error = FMICallException(function=call, status=status)
            raise _failure(self.current, time, error, self.result()) from error
        return None

    def _discarded(self, k: int, member: int, time: float) -> _Ending:
        """The compiled stepper's member ``member`` answered fmi2Discard in step ``k``: the
        step is finished in Python (:meth:`step`)."""
        ending = _Ending(self.current, self.current.last_successful_time(time))
        if not math.isclose(ending.time, time + self.h, rel_tol=1e-9, abs_tol=1e-9 * self.h):
            return self._stopped(ending)
        if self.gauss_seidel:
            self.current.get_outputs(self.bus.buses)
        return self.step(k, member + 1, ending)


def _result(rows: np.ndarray, log: MessageLog, notes: list[str], **attributes) -> CosimResult:
    return CosimResult.wrap(rows, messages=log.messages, warnings=notes + log.notes(),
                            **attributes)


def _failure(slave: Slave, time: float, error: Exception, result: np.ndarray) -> CosimError:
    """The error to raise for ``slave``'s failed call (its status decides what ``free`` does)."""
    slave.status = getattr(error, "status", ERROR)
    detail = str(error)
    last = slave.log.last(slave.name)
    if last:
        detail += "; FMU log: " + " | ".join(last)
    return CosimError(slave.name, getattr(error, "function", slave.call), time, detail, result)
