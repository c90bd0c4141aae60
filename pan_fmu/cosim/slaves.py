"""The FMUs of a co-simulation: FMI 2.0 through FMPy's ``FMU2Slave``, FMI 3.0 through its
``FMU3Slave``, behind one interface.

A :class:`Slave` reads its FMU's modelDescription and unpacks it when created (so that a
system is checked before any FMU is instantiated), then instantiates and initialises it
(:meth:`Slave.initialise`: parameters before initialisation mode, the external inputs inside
it, the stop time given), and makes the per-step calls on buffers allocated once by
:meth:`Slave.bind`: one getter per FMI type of its connected or recorded outputs, one setter per
FMI type of its connected inputs. The calls go straight to the FMU's C functions that FMPy has
typed (``fmu.dll``), the status checked here; a status worse than fmi2Warning (fmi3Warning)
raises FMPy's ``FMICallException``. fmi2Discard (fmi3Discard, or fmi3's ``terminateSimulation``)
from the step ends the run cleanly: :meth:`Slave.step` returns the FMU's last successful time.

Log messages: every FMI 2.0 instance logs through one logger, created once and never freed,
that finds the instance's :class:`~pan_fmu.cosim.messages.MessageLog` by the
``componentEnvironment`` it was instantiated with (FMPy formats an FMI 2.0 message in a native
proxy, ``fmpy.logging.addLoggerProxy``, that holds one logger for the whole process: a logger
that is freed leaves every FMU of the process that logs through FMPy calling freed memory, a
crash even in FMPy's default callbacks). A message of an instance it did not create is printed,
as FMPy's default logger prints it. An FMI 3.0 message is a plain string: each instance has its
own callback.

The attributes ``in_vr``, ``in_sources``, ``in_values``, ``out_vr``, ``out_values``,
``real_slots``, ``int_*`` and ``bool_*`` of an FMI 2.0 slave are the buffers the compiled stepper
(:mod:`pan_fmu.cosim.stepper`) calls with.
"""

from __future__ import annotations

import ctypes
import itertools
import zipfile
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from fmpy import platform_tuple, read_model_description, sharedLibraryExtension
from fmpy.fmi1 import FMICallException, calloc, free, printLogMessage
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2LastSuccessfulTime,
    fmi2True,
)
from fmpy.fmi3 import FMU3Slave
from fmpy.logging import addLoggerProxy
from lxml import etree

from pan_fmu.cosim import archive, variables
from pan_fmu.cosim.kinds import Kind, kind_of, major
from pan_fmu.cosim.links import Link
from pan_fmu.cosim.messages import MessageLog
from pan_fmu.cosim.schedule import Dependencies
from pan_fmu.cosim.system import Component

__all__ = ["Slave", "open_slave"]

WARNING, DISCARD, ERROR, FATAL = 1, 2, 3, 4  # the same numbers in FMI 2.0 and 3.0

#: componentEnvironment -> the message sink of the FMI 2.0 instance created with it
_SINKS: dict[int, Callable[[int, str, str], None]] = {}
_ENVIRONMENTS = itertools.count(1)
#: FMUs left alone after fmi2Fatal / fmi3Fatal, with their callbacks: never freed
_ABANDONED: list[Any] = []


def _text(value: bytes | None) -> str:
    return value.decode("utf-8", "replace") if value else ""


def _log2(environment, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    sink = _SINKS.get(environment or 0)
    if sink is None:
        printLogMessage(environment, instance, status, category, message)
    else:
        sink(status, _text(category), _text(message))


_LOGGER = fmi2CallbackLoggerTYPE(_log2)


@dataclass
class _Group:
    """One getter or setter call per step: the variables of one FMI type.

    ``slots`` are the bus columns an output group fills; ``sources`` the bus columns an input
    group reads, ``links`` their connections (in the same order).
    """

    call: str
    function: Any
    kind: Kind
    refs: ctypes.Array
    buffer: ctypes.Array
    view: np.ndarray | None
    bus: str
    slots: slice = field(default_factory=lambda: slice(0, 0))
    sources: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.intp))
    links: tuple[Link, ...] = ()
    #: (position, conversion) of the links whose values do not cross unchanged
    converted: tuple[tuple[int, Callable], ...] = ()


class Slave:
    """One FMU of the system (FMI 2.0 or 3.0), see the module doc.

    Parameters
    ----------
    component : Component
        Its name, FMU and parameters.
    stack : ExitStack
        Where its clean-up goes (its unpacked folder, and after :meth:`initialise` its
        termination and freeing).
    log : MessageLog
        Where its messages go.
    """

    version = ""
    #: True when the compiled stepper can make this FMU's calls (set by ``bind``)
    native = False

    def __init__(self, component: Component, stack: ExitStack, log: MessageLog,
                 description, folder: Path):
        self.name = component.name
        self.source = Path(component.source)
        self.description = description
        self.log = log
        self.sink = log.sink(self.name)
        self.variables = {v.name: v for v in description.modelVariables}
        self.dependencies: Dependencies = {
            u.variable.name: None if u.dependencies is None
            else frozenset(d.name for d in u.dependencies)
            for u in description.outputs
        }
        self.folder = folder
        self.call = "fmi2Instantiate" if self.version == "2" else "fmi3InstantiateCoSimulation"
        self.initialised = False
        #: FMI status of the call that failed (None: none failed)
        self.status: int | None = None
        self.outputs: list[_Group] = []
        self.inputs: list[_Group] = []
        self.external = None  # FMPy's Input of the external signals, set by the master
        self.fmu = self._make()

    # --- the model description -----------------------------------------------------------------

    def kind(self, name: str, role: str) -> Kind:
        """How the variable ``name`` is carried (:func:`pan_fmu.cosim.variables.kind`)."""
        return variables.kind(self.description, self.name, name, role)

    def variable(self, name: str, role: str):
        """The model variable ``name``; ``ValueError`` naming ``role`` if there is none."""
        return variables.variable(self.description, self.name, name, role)

    # --- instantiation and initialisation ------------------------------------------------------

    def _make(self):
        raise NotImplementedError

    def initialise(self, component: Component, start_time: float, stop_time: float,
                   stack: ExitStack) -> None:
        """Instantiate, set the parameters, enter initialisation mode and set the external
        inputs there; the instance is terminated and freed when ``stack`` closes."""
        raise NotImplementedError

    def exit_initialisation(self) -> None:
        """Leave initialisation mode (the start values exchanged)."""
        self.call = f"fmi{self.version}ExitInitializationMode"
        self.fmu.exitInitializationMode()
        self.initialised = True

    def _set_parameters(self, component: Component) -> None:
        for name, (kind, value) in variables.check_parameters(component,
                                                               self.description).items():
            self.call = f"fmi{self.version}Set{kind.function} of {name!r}"
            getattr(self.fmu, f"set{kind.function}")([self.variables[name].valueReference],
                                                     [value])

    def check(self, status: int) -> None:
        """A status worse than Warning raises FMPy's FMICallException, as FMPy's own wrapper
        would."""
        if status > WARNING:
            raise FMICallException(function=self.call, status=status)

    def free(self) -> None:
        """Terminate and free the instance, as far as FMI allows after a failed call.

        After an Error only FreeInstance may follow; after a Fatal no call at all (the instance
        and its library are left as they are). Never masks the failure.
        """
        if self.status == FATAL:
            _ABANDONED.append(self.fmu)
            return
        try:
            if self.initialised and self.status is None:
                self.fmu.terminate()
            self.fmu.freeInstance()
        except Exception:
            if self.status is None:
                raise

    # --- the per-step calls --------------------------------------------------------------------

    def bind(self, outputs: Sequence[tuple[Kind, list[str], str, int]],
             inputs: Sequence[tuple[Kind, list[Link], str, np.ndarray]]) -> None:
        """Allocate the buffers of the per-step calls.

        Parameters
        ----------
        outputs : sequence of (Kind, names, bus, first slot)
            One getter per entry: the variables ``names`` into the bus columns
            ``first .. first + len(names) - 1``.
        inputs : sequence of (Kind, links, bus, sources)
            One setter per entry: the end variables of ``links``, from the bus columns
            ``sources``.
        """
        self.outputs = [self._group("Get", kind, names, bus, slots=slice(first, first + len(names)))
                        for kind, names, bus, first in outputs]
        self.inputs = [
            self._group("Set", kind, [link.connection.end_variable for link in links], bus,
                        sources=sources, links=tuple(links),
                        converted=tuple((i, link.convert) for i, link in enumerate(links)
                                        if link.convert is not None))
            for kind, links, bus, sources in inputs]

    def _group(self, verb: str, kind: Kind, names: list[str], bus: str, **parts) -> _Group:
        call = f"fmi{self.version}{verb}{kind.function}"
        refs = (ctypes.c_uint * len(names))(*(self.variables[n].valueReference for n in names))
        buffer = (kind.ctype * len(names))()
        view = None if kind.bus == "string" else \
            np.ctypeslib.as_array(buffer) if names else np.empty(0, dtype=kind.dtype)
        return _Group(call, getattr(self.fmu.dll, call), kind, refs, buffer, view, bus, **parts)

    def _arguments(self, group: _Group) -> tuple:
        raise NotImplementedError

    def set_inputs(self, buses: dict[str, Any]) -> None:
        """Set the connected inputs from the buses (through their links' conversions)."""
        for group in self.inputs:
            self.call = group.call
            bus = buses[group.bus]
            if not group.converted and group.view is not None \
                    and group.view.dtype == bus.dtype:
                np.take(bus, group.sources, out=group.view)
                self.check(group.function(*self._arguments(group)))
                continue
            values = bus[group.sources]
            for position, convert in group.converted:
                values[position] = convert(values[position])
            if group.view is None:
                group.buffer[:] = [str(v).encode("utf-8") for v in values]
            else:
                group.view[:] = values
            self.check(group.function(*self._arguments(group)))

    def get_outputs(self, buses: dict[str, Any]) -> None:
        """Get the connected and recorded outputs into the buses."""
        for group in self.outputs:
            self.call = group.call
            self.check(group.function(*self._arguments(group)))
            if group.view is None:
                buses[group.bus][group.slots] = [_text(v) for v in group.buffer]
            else:
                buses[group.bus][group.slots] = group.view

    def _apply_external_start(self, time: float) -> None:
        """Set the external inputs at the start ``time``, in initialisation mode (as FMPy's
        simulate_fmu sets them)."""
        if self.external is not None:
            self.call = "the external inputs' setters"
            self.external.apply(time)

    def apply_external(self, time: float) -> None:
        """Set the external inputs at ``time`` (FMPy's ``Input.apply``, as its simulate_fmu
        applies it before each step)."""
        if self.external is not None:
            self.call = "the external inputs' setters"
            self.external.apply(time, continuous=True, discrete=True, after_event=True)

    def step(self, time: float, step_size: float) -> float | None:
        """Step from ``time`` over ``step_size``: None when the step was made; the last
        successful time when the FMU ended the run (Discard, or FMI 3.0 terminateSimulation)."""
        raise NotImplementedError

    def last_successful_time(self, default: float) -> float:
        """The FMU's last successful time after a Discard; ``default`` if it cannot say."""
        raise NotImplementedError


class _Slave2(Slave):
    """An FMI 2.0 co-simulation FMU through FMPy's ``FMU2Slave``."""

    version = "2"

    def _make(self):
        return FMU2Slave(guid=self.description.guid, unzipDirectory=str(self.folder),
                         modelIdentifier=self.description.coSimulation.modelIdentifier,
                         instanceName=self.name)

    def initialise(self, component, start_time, stop_time, stack) -> None:
        environment = next(_ENVIRONMENTS)
        _SINKS[environment] = self.sink
        stack.callback(_SINKS.pop, environment, None)  # after fmi2FreeInstance
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _LOGGER
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        callbacks.componentEnvironment = environment
        addLoggerProxy(ctypes.byref(callbacks))
        self._callbacks = callbacks
        self.fmu.instantiate(callbacks=callbacks, loggingOn=True)
        stack.callback(self.free)
        self.call = "fmi2SetDebugLogging"
        self.fmu.setDebugLogging(True, [])
        self.call = "fmi2SetupExperiment"
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        self._set_parameters(component)
        self.call = "fmi2EnterInitializationMode"
        self.fmu.enterInitializationMode()
        self._apply_external_start(start_time)

    def bind(self, outputs, inputs) -> None:
        super().bind(outputs, inputs)
        reals = self._find(self.outputs, "Get", "Real")
        integers = self._find(self.outputs, "Get", "Integer")
        booleans = self._find(self.outputs, "Get", "Boolean")
        real_inputs = self._find(self.inputs, "Set", "Real")
        self.in_vr, self.in_values = real_inputs.refs, real_inputs.view
        self.in_sources = real_inputs.sources
        self.out_vr, self.out_values, self.real_slots = reals.refs, reals.view, reals.slots
        self.int_vr, self.int_values, self.int_slots = integers.refs, integers.view, \
            integers.slots
        self.bool_vr, self.bool_values, self.bool_slots = booleans.refs, booleans.view, \
            booleans.slots
        self.native = not real_inputs.converted and all(
            g.kind.function == "Real" for g in self.inputs) and all(
            g.kind.function in ("Real", "Integer", "Boolean") for g in self.outputs)

    def _find(self, groups: list[_Group], verb: str, function: str) -> _Group:
        """The group of FMI type ``function``, or an empty one (``verb``: Get or Set)."""
        for group in groups:
            if group.kind.function == function:
                return group
        kind = kind_of("2.0", function)
        return self._group(verb, kind, [], kind.bus)

    def _arguments(self, group: _Group) -> tuple:
        return self.fmu.component, group.refs, len(group.refs), group.buffer

    def step(self, time, step_size) -> float | None:
        self.call = "fmi2DoStep"
        status = self.fmu.dll.fmi2DoStep(self.fmu.component, time, step_size, fmi2True)
        if status == DISCARD:
            return self.last_successful_time(time)
        self.check(status)
        return None

    def last_successful_time(self, default: float) -> float:
        value = ctypes.c_double(default)
        status = self.fmu.dll.fmi2GetRealStatus(self.fmu.component, fmi2LastSuccessfulTime,
                                                ctypes.byref(value))
        return value.value if status <= WARNING else default


class _Slave3(Slave):
    """An FMI 3.0 co-simulation FMU through FMPy's ``FMU3Slave`` (no event mode, no early
    return: the FMU handles its events inside its steps)."""

    version = "3"

    def _make(self):
        identifier = self.description.coSimulation.modelIdentifier
        library = self.folder / "binaries" / platform_tuple / (identifier + sharedLibraryExtension)
        if not library.is_file():
            raise ValueError(f"component {self.name!r}: {self.source} (FMI 3.0) has no binary "
                             f"for this platform (binaries/{platform_tuple}/"
                             f"{identifier}{sharedLibraryExtension})")
        self._flags = (ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double())
        return FMU3Slave(guid=self.description.guid, unzipDirectory=str(self.folder),
                         modelIdentifier=identifier, instanceName=self.name)

    def initialise(self, component, start_time, stop_time, stack) -> None:
        sink = self.sink

        def log(_environment, status: int, category: bytes, message: bytes) -> None:
            sink(status, _text(category), _text(message))

        self.fmu.instantiate(loggingOn=True, logMessage=log)
        stack.callback(self.free)
        self.call = "fmi3SetDebugLogging"
        self.fmu.setDebugLogging(True, [])
        self._set_parameters(component)
        self.call = "fmi3EnterInitializationMode"
        self.fmu.enterInitializationMode(startTime=start_time, stopTime=stop_time)
        self._apply_external_start(start_time)

    def _arguments(self, group: _Group) -> tuple:
        return self.fmu.component, group.refs, len(group.refs), group.buffer, len(group.refs)

    def step(self, time, step_size) -> float | None:
        self.call = "fmi3DoStep"
        event, terminate, early, last = self._flags
        status = self.fmu.dll.fmi3DoStep(
            self.fmu.component, time, step_size, True, ctypes.byref(event),
            ctypes.byref(terminate), ctypes.byref(early), ctypes.byref(last))
        if status != DISCARD:
            self.check(status)
        if status == DISCARD or terminate.value:
            return last.value if status == DISCARD or early.value else time + step_size
        return None

    def last_successful_time(self, default: float) -> float:
        return self._flags[3].value


def open_slave(component: Component, stack: ExitStack, log: MessageLog) -> Slave:
    """Read and unpack ``component``'s FMU (not yet instantiated).

    Raises
    ------
    ValueError
        For a missing or unreadable FMU, one without co-simulation, of an FMI version other
        than 2.0 and 3.0, or without a binary for this platform.
    """
    name, source = component.name, Path(component.source)
    unpacked = source.is_dir()  # the folder of an FMU unpacked by the caller, used as it is
    if not (source.is_file() or unpacked and (source / "modelDescription.xml").is_file()):
        raise ValueError(f"component {name!r}: the FMU {component.source} is missing")
    try:
        description = read_model_description(str(source), validate=False)
    except (zipfile.BadZipFile, KeyError, OSError, etree.XMLSyntaxError) as error:
        raise ValueError(f"component {name!r}: {source} is no readable FMU ({error})") from error
    except Exception as error:  # FMPy raises a bare Exception for a malformed description
        raise ValueError(f"component {name!r}: {source}: {error}") from error
    if description.coSimulation is None:
        raise ValueError(f"component {name!r}: {source} is no co-simulation FMU")
    classes = {"2": _Slave2, "3": _Slave3}
    version = major(description.fmiVersion)
    if version not in classes:
        raise ValueError(f"component {name!r}: {source} is an FMI {description.fmiVersion} FMU; "
                         "the master runs FMI 2.0 and 3.0")
    folder = source if unpacked else stack.enter_context(
        archive.unpacked(source, f"pan_fmu_{name}_"))
    return classes[version](component, stack, log, description, folder)

