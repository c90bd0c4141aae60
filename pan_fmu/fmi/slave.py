"""What every pan-fmu FMU slave shares: structured variables, validation, safe steps, state.

A slave is a thin PythonFMU adapter over one library block of :mod:`pan_fmu.blocks` (plant,
observer, controller, allocator). :class:`BlockSlave` gives it

* structured vector and matrix variables (``u[1]``, ``B[2,3]``) backed by NumPy arrays, each with
  a description and a unit, declared with :meth:`BlockSlave.parameter`, :meth:`BlockSlave.input`
  and :meth:`BlockSlave.output`;
* the modelDescription that PythonFMU alone does not write: ``UnitDefinitions``, units on every
  physical variable, ``ModelStructure/Outputs`` with the dependencies of the timing
  convention and ``ModelStructure/InitialUnknowns`` with the parameters each output's initial
  value depends on;
* parameter validation at ``exit_initialization_mode``: the block is built from the parameters,
  and a ``ValueError`` (wrong size, umin > umax, NaN, a forgetting factor outside (0, 1], ...)
  becomes an error log naming the parameter. The FMU's binary front (``pan_fmu/fmi/front/``)
  turns an error or warning logged during a call into that call's fmi2Error or fmi2Warning;
* safe steps: NaN or Inf inputs are replaced by the last finite value of that input (or handed to
  a block that reports them itself), with a warning naming the input and the time; a block that
  fails gives an error status, never an exception into the host (PythonFMU turns any Python
  exception into fmi2Fatal and frees the instance); a block whose outputs stop being finite (a
  plant driven far outside its range, a step too long for its integrator) answers fmi2Error
  with an error log naming the outputs and the time, keeps the last finite outputs, and answers
  every later step with fmi2Error too;
* fixed parameters: after ``fmi2ExitInitializationMode`` a parameter cannot change (FMI 2.0,
  variability ``fixed``): setting one is an error log naming it (the call's fmi2Error) and the
  value in use stays;
* ``getFMUstate``/``setFMUstate`` and serialisation of everything that evolves: every variable
  and the block itself (the RLS covariance, the noise generator, the plant state), written as
  data by :mod:`pan_fmu.fmi.state`, never pickled: a state runs no code when it is read, and a
  state that this FMU did not write is refused with an error;
* host mistakes answered with fmi2Error, the instance left usable: an unknown value reference,
  the getter or setter of another type, a serialised state of another FMU (PythonFMU alone turns
  each into fmi2Fatal and destroys the instance);
* the communication time on the host's grid: a host that counts ``t += h`` (Ecos and many
  masters) hands the blocks the same time as one that counts ``t0 + k h`` (our master), so
  event times (faults, set-point changes, the excitation's period) fall on the same step.

Subclasses set ``block_inputs`` (the block's ``step`` keyword arguments, in FMU names), declare
their variables in ``__init__`` and implement :meth:`BlockSlave.make_block`.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import threading
import warnings
import weakref
from functools import partial
from math import isfinite
from typing import Any, ClassVar
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from pan_fmu import compiled
from pan_fmu.blocks import all_finite
from pan_fmu.fmi.state import StateError, decode, encode
from pan_fmu.units import UNITS, unit_definition

#: what a host may set (FMI 2.0): inputs and parameters, never an output or a local
_SETTABLE = (Fmi2Causality.input, Fmi2Causality.parameter)

# An overflow in a block's NumPy arithmetic is reported by the FMU (its log names the output that
# stopped being finite, BlockSlave.do_step), not as a RuntimeWarning printed in the host. A filter
# costs nothing until a warning is raised, where np.errstate around each step cost about 2 us.
warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"pan_fmu(\.|$)")

__all__ = [
    "BlockSlave", "UNITS", "Unit", "ETA_UNITS", "NU_UNITS", "FORCE_UNITS", "element_names",
    "balance_module_references",
]

#: the format tag of a serialised FMU state
STATE_FORMAT = "pan-fmu-state/1"

#: one entry of the table of :meth:`BlockSlave.memory_table`, indexed by value reference
MEMORY_ENTRY = np.dtype([("address", "<u8"), ("kind", "<i8")])
#: kinds of a memory table entry (bit flags): a float64 Real, an int64 Integer, settable
MEMORY_REAL, MEMORY_INTEGER, MEMORY_SETTABLE = 1, 2, 4
#: the kind of the elements of an array of each dtype the table serves
_MEMORY_KINDS = {np.dtype(np.float64): MEMORY_REAL, np.dtype(np.int64): MEMORY_INTEGER}

#: the layout of the memory table and the step plan (the front's NATIVE_VERSION): an FMU whose
#: front reads another layout leaves every call to PythonFMU
NATIVE_VERSION = 1
#: one entry of :meth:`BlockSlave.front_plan`: an input or output of the block's step
STEP_ENTRY = np.dtype([("address", "<u8"), ("count", "<i8"), ("kind", "<i8"), ("ndim", "<i8"),
                       ("shape", "<i8", (2,))])
#: kinds of a step entry: an input (float64), a Real output (float64), an Integer one (int64)
STEP_INPUT, STEP_REAL, STEP_INTEGER = 1, 2, 3
#: what the front does in C in place of these: a slave class that makes any of them its own has
#: no step plan (:meth:`BlockSlave.front_plan`)
_STEP_METHODS = ("do_step", "checked_step", "_on_grid", "_block_inputs", "_write_outputs",
                 "front_write")

#: thread id -> the slave last constructed on that thread (see :func:`claim_native`)
_CONSTRUCTED: dict[int, weakref.ref] = {}

#: a unit name, None for a variable without a unit, one name per column (last index), or an
#: array of names of the variable's shape (one per element)
Unit = str | tuple[str, ...] | np.ndarray | None
#: a description, one per column (last index), or an array of the variable's shape
Description = str | tuple[str, ...] | np.ndarray

#: units of the vessel's eta, nu and generalised force (surge, sway, yaw)
ETA_UNITS = ("bis.length", "bis.length", "rad")
NU_UNITS = ("bis.velocity", "bis.velocity", "bis.angular_velocity")
FORCE_UNITS = ("bis.force", "bis.force", "bis.moment")


def element_names(name: str, shape: tuple[int, ...]) -> list[tuple[str, tuple[int, ...]]]:
    """Structured FMI names of the elements of an array variable, with their 0-based indices.

    Examples
    --------
    >>> element_names("x", ())
    [('x', ())]
    >>> element_names("B", (1, 2))
    [('B[1,1]', (0, 0)), ('B[1,2]', (0, 1))]
    """
    return [
        (name + ("[" + ",".join(str(i + 1) for i in index) + "]" if shape else ""), index)
        for index in np.ndindex(*shape)
    ]


def balance_module_references(namespace: dict) -> None:
    """Give back the reference to a slave script's globals that PythonFMU's binary takes away.

    On every ``fmi2Instantiate``, PythonFMU 0.7's binary executes the slave script again in the
    module's globals and then releases a reference to that dict it never owned; after a few
    instances of one FMU in a process the module's globals are freed and the host crashes. A
    slave script calls this once at top level (``balance_module_references(globals())``): each
    re-execution then adds back the reference the binary releases.
    """
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(namespace))


def _per_element(value: Any, shape: tuple[int, ...], axis: int) -> np.ndarray:
    """``value`` (one for all, a tuple along ``axis``, or an array of ``shape``) per element."""
    if isinstance(value, np.ndarray):
        return value
    table = np.empty(shape, dtype=object)
    for index in np.ndindex(*shape):
        table[index] = value[index[axis]] if isinstance(value, tuple) else value
    return table


def _runs(elements: list[tuple[np.ndarray, int]]) -> list[tuple[np.ndarray, int, int]]:
    """``(flat array, start, stop)`` of each run of consecutive elements in ``elements``.

    Examples
    --------
    >>> a, b = np.zeros(3), np.zeros(2)
    >>> [(len(f), i, j) for f, i, j in _runs([(a, 0), (a, 1), (a, 2), (b, 1)])]
    [(3, 0, 3), (2, 1, 2)]
    """
    runs: list[tuple[np.ndarray, int, int]] = []
    for flat, position in elements:
        if runs and runs[-1][0] is flat and runs[-1][2] == position:
            runs[-1] = (flat, runs[-1][1], position + 1)
        else:
            runs.append((flat, position, position + 1))
    return runs


def _non_finite_elements(name: str, value: np.ndarray) -> list[str]:
    """The structured names of the NaN or Inf elements of the array variable ``name``."""
    finite = np.isfinite(value)
    return [element for element, index in element_names(name, value.shape) if not finite[index]]


def _finite(value: Any) -> bool:
    """Whether every element of a block's Real output (an array or a number) is finite."""
    if type(value) is np.ndarray:
        return all_finite(value.ravel())
    return isfinite(value) if isinstance(value, float) else all_finite(np.ravel(value))


def _variable_type(value: np.ndarray) -> type:
    if value.dtype == bool:
        return Boolean
    if np.issubdtype(value.dtype, np.integer):
        return Integer
    if value.dtype.kind in "UO":
        return String
    return Real


class BlockSlave(Fmi2Slave):
    """Base class of the pan-fmu slaves: a PythonFMU ``Fmi2Slave`` over one library block.

    Attributes
    ----------
    block_inputs : tuple of str
        The FMU inputs passed to the block's ``step(t, h, **inputs)``, by name.
    checks_inputs : bool
        True when the block itself reports non-finite inputs (the allocator, with its
        ``invalid-input`` status); otherwise they are replaced by their last finite value.

    Examples
    --------
    A slave script (``models/panfmu_scalar_controller.py`` is this, with more parameters)::

        balance_module_references(globals())

        class ScalarController(BlockSlave):
            block_inputs = ("x",)

            def __init__(self, **kwargs):
                super().__init__(**kwargs)
                self.parameter("gain", -2.2, "1/s", "feedback gain K")
                self.input("x", (), "1", "measured plant state x")
                self.output("v", (1,), "1/s", "virtual control v", depends_on=("x",))

            def make_block(self, p):
                return scalar.ScalarController(gain=p["gain"])
    """

    block_inputs: ClassVar[tuple[str, ...]] = ()
    checks_inputs: ClassVar[bool] = False
    author = "pan-fmu"
    license = "MIT"
    version = "0.1.0"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        if compiled.KERNELS_NOTE:  # how the FMU's kernels run in this host, when not compiled
            self.log(compiled.KERNELS_NOTE)
        self.values: dict[str, np.ndarray] = {}
        self.units: dict[str, str] = {}
        self.output_dependencies: dict[str, tuple[str, ...]] = {}
        self.initial_dependencies: dict[str, tuple[str, ...]] = {}
        self.parameter_names: list[str] = []
        self.output_names: list[str] = []
        self.block: Any = None
        self.last_finite: dict[str, Any] = {}
        #: what every step reads and writes, in declaration order: per block input its array,
        #: a flat view of it and whether it is a scalar; per output its array and whether it
        #: is Real (checked for NaN and Inf)
        self._step_inputs: list[tuple[str, np.ndarray, np.ndarray, bool]] = []
        self._step_outputs: list[tuple[str, np.ndarray, bool]] = []
        self.start_time = 0.0
        self.grid_step: float | None = None
        #: True once initialisation has ended: the fixed parameters cannot change any more
        self.initialised = False
        #: why the block is None: invalid parameters, or its state stopped being finite
        self.failure = "not initialised (invalid parameters)"
        #: value reference -> (flat view of its array, position in it)
        self._element_of: dict[int, tuple[np.ndarray, int]] = {}
        #: (type, value references) -> their variables and the runs of consecutive elements
        #: they read (see :meth:`_variables`), for the lists a host has asked for
        self._lists: dict[tuple[type, tuple[int, ...]], tuple[list, list]] = {}
        #: value references of the fixed parameters (set only through :meth:`_set_fixed`)
        self._fixed: set[int] = set()
        _CONSTRUCTED[threading.get_ident()] = weakref.ref(self)

    # --- declaring variables -------------------------------------------------------------------

    def parameter(
        self, name: str, value: Any, unit: Unit, description: Description, unit_axis: int = -1
    ) -> None:
        """Declare a fixed parameter (scalar, vector or matrix) with its start value.

        Parameters
        ----------
        name : str
            Base name; elements are ``name[i]`` or ``name[i,j]``.
        value : scalar or array_like
            Start value; its dtype gives the FMI type (float Real, int Integer, bool Boolean,
            str String).
        unit : str, tuple of str, array of str or None
            Unit, one unit per index along ``unit_axis``, or one per element.
        description : str, tuple of str or array of str
            Description of every element, one per index along ``unit_axis``, or one per element.
        unit_axis : int
            Axis along which a tuple of units or descriptions applies (default the last: one
            per column).
        """
        array = np.array(value)
        self._declare(name, array, Fmi2Causality.parameter, Fmi2Variability.fixed, unit,
                      description, Fmi2Initial.exact, unit_axis, fixed=True)
        self.parameter_names.append(name)

    def input(
        self, name: str, shape: tuple[int, ...], unit: Unit, description: Description
    ) -> None:
        """Declare a continuous Real input, start value 0 (u, v, y before the first step)."""
        array = np.zeros(shape)
        self._declare(name, array, Fmi2Causality.input, Fmi2Variability.continuous, unit,
                      description, None)
        if name in self.block_inputs:
            self._step_inputs.append((name, array, array.reshape(-1), array.ndim == 0))

    def output(
        self,
        name: str,
        shape: tuple[int, ...],
        unit: Unit,
        description: Description,
        depends_on: tuple[str, ...],
        initial_from: tuple[str, ...] = (),
        integer: bool = False,
        continuous: bool = False,
    ) -> None:
        """Declare an output (initial="calculated", set from the block after initialisation).

        Parameters
        ----------
        depends_on : tuple of str
            Inputs this output depends on through the last step (ModelStructure/Outputs).
        initial_from : tuple of str
            Parameters its initial value depends on (ModelStructure/InitialUnknowns).
        integer : bool
            An Integer output (discrete), else Real.
        continuous : bool
            Real output of a continuous-time plant; otherwise discrete (sampled-data block).
        """
        array = np.zeros(shape, dtype=int if integer else float)
        variability = Fmi2Variability.continuous if continuous else Fmi2Variability.discrete
        self._declare(name, array, Fmi2Causality.output, variability, unit, description,
                      Fmi2Initial.calculated)
        self.output_names.append(name)
        self._step_outputs.append((name, array, not integer))
        self.output_dependencies[name] = depends_on
        self.initial_dependencies[name] = initial_from

    def _declare(
        self, name, array, causality, variability, unit, description, initial, unit_axis=-1,
        fixed=False,
    ) -> None:
        units = _per_element(unit, array.shape, unit_axis)
        for known in set(units.ravel()) - {None}:
            try:
                unit_definition(known)
            except ValueError as exc:
                raise ValueError(f"{name}: {exc}") from None
        descriptions = _per_element(description, array.shape, unit_axis)
        kind = _variable_type(array)
        if kind is String:
            array = np.array(array, dtype=object)
        self.values[name] = array
        flat = array.reshape(-1)  # a view: the arrays are only ever written in place
        for position, (element, index) in enumerate(element_names(name, array.shape)):
            setter = (partial(self._set_fixed, array, index, element) if fixed
                      else (lambda value, a=array, i=index: a.__setitem__(i, value)))
            variable = kind(
                element,
                causality=causality,
                variability=variability,
                initial=initial,
                description=descriptions[index],
                getter=lambda a=array, i=index: a[i],
                setter=setter,
            )
            self.register_variable(variable, nested=False)
            self._element_of[variable.value_reference] = (flat, position)
            if fixed:
                self._fixed.add(variable.value_reference)
            if units[index] is not None:
                self.units[element] = units[index]

    def memory_table(self) -> bytes:
        """Where each variable's value lives, for the FMU's native front.

        The front answers ``fmi2GetReal``, ``fmi2SetReal``, ``fmi2GetInteger`` and
        ``fmi2SetInteger`` from this table, in C, without calling into Python: a call whose
        value references all have an entry of the call's type (and, for a setter, the settable
        flag) reads or writes the elements in place, which is what :meth:`get_real` and
        :meth:`set_real` do; any other call (a fixed parameter, an unknown reference, a
        Boolean or String) goes to those methods. The table is valid while this instance
        lives: the arrays behind it are only ever written in place.

        Returns
        -------
        bytes
            One :data:`MEMORY_ENTRY` (address of the element, kind: :data:`MEMORY_REAL` or
            :data:`MEMORY_INTEGER`, plus :data:`MEMORY_SETTABLE`; kind 0: no entry) per value
            reference from 0 to the largest.
        """
        table = np.zeros(max(self.vars, default=-1) + 1, dtype=MEMORY_ENTRY)
        for vr, (flat, position) in self._element_of.items():
            kind = _MEMORY_KINDS.get(flat.dtype, 0)
            if kind and flat.flags.c_contiguous and flat.flags.writeable:
                settable = (MEMORY_SETTABLE if vr not in self._fixed
                            and self.vars[vr].causality in _SETTABLE else 0)
                table[vr] = (flat.ctypes.data + position * flat.itemsize, kind | settable)
        return table.tobytes()

    def _set_fixed(self, array: np.ndarray, index: tuple[int, ...], element: str,
                   value: Any) -> None:
        """Set a fixed parameter's element, refused (error log) once initialisation has ended."""
        if self.initialised:
            self.log(f"parameter {element} is fixed: it cannot change after initialisation; "
                     f"it stays {array[index]!r}", Fmi2Status.error)
            return
        array[index] = value

    # --- the block ------------------------------------------------------------------------------

    def make_block(self, p: dict[str, Any]) -> Any:
        """Build the library block from the parameter values ``p`` (name -> array or scalar).

        Raise ValueError naming the parameter when a value is invalid.
        """
        raise NotImplementedError

    def parameters(self) -> dict[str, Any]:
        """Current parameter values: scalars as Python scalars, vectors and matrices as arrays."""
        return {
            name: (self.values[name].item() if self.values[name].ndim == 0
                   else self.values[name].copy())
            for name in self.parameter_names
        }

    def exit_initialization_mode(self):
        self.initialised = True
        problem = self._non_finite_parameters()
        if problem is None:
            try:
                self.block = self.make_block(self.parameters())
            except Exception as exc:  # the FMU boundary: report, never raise into the host
                problem = str(exc)
        if problem is not None:
            self.block = None
            self.log(f"invalid parameter: {problem}", Fmi2Status.error)
            return
        self._write_outputs(self.block.outputs)  # from finite parameters: finite

    def _non_finite_parameters(self) -> str | None:
        bad = [element for name in self.parameter_names if self.values[name].dtype.kind == "f"
               for element in _non_finite_elements(name, self.values[name])]
        return f"{', '.join(bad)} must be finite" if bad else None

    def do_step(self, current_time: float, step_size: float) -> bool:
        return self.checked_step(*self._on_grid(current_time, step_size))

    def checked_step(self, t: float, h: float) -> bool:
        """The step from t (on the grid) with every check in Python: the inputs (a NaN or Inf
        handed over as :meth:`_non_finite_input` says), the block, the outputs."""
        if self._alive(t):
            outputs = self._step_block(t, h, self._block_inputs(t))
            if outputs is not None:
                self.front_write(outputs, t, h)
        return True

    def _alive(self, t: float) -> bool:
        """Whether the block runs; if it stopped, the step is logged as holding the outputs."""
        if self.block is None:
            self.log(f"t = {t:g} s: {self.failure}; outputs held", Fmi2Status.error)
        return self.block is not None

    def _step_block(self, t: float, h: float, inputs: dict[str, Any]) -> Any:
        """The block's step and its outputs; None (logged, outputs held) if it raised."""
        try:
            outputs = self.block.step(t, h, **inputs)
        except Exception as exc:  # the FMU boundary: report, never raise into the host
            self.log(f"t = {t:g} s: step failed, outputs held: {exc}", Fmi2Status.error)
            outputs = None
        self._stepped()
        return outputs

    def _stepped(self) -> None:
        """Called after every step of the block (raised or not): a slave that logs what its
        block noted overrides it."""

    def front_write(self, outputs: Any, t: float, h: float) -> None:
        """Write the block's outputs into the variables; if one is not finite, write none,
        stop the block and log which elements (the outputs hold their last finite values)."""
        bad = self._write_outputs(outputs)
        if bad:
            self.failure = (f"stopped at t = {t:g} s, where the state of "
                            f"{type(self.block).__name__} stopped being finite")
            self.block = None
            self.log(f"t = {t:g} s: step of h = {h:g} s: the state of the block is no longer "
                     f"finite ({', '.join(bad)}); outputs held at their last finite values",
                     Fmi2Status.error)

    # --- the step as the native front makes it -----------------------------------------------
    #
    # The front (pan_fmu/fmi/front/step.c) answers fmi2DoStep with these, so that the checks of a
    # step run in C: it puts (t, h) on the grid as _on_grid does, and checks that every input
    # element is finite; then front_step steps the block on plain copies of the inputs, and
    # the front checks the outputs and writes them in place when every element is finite and
    # each is a float, an int or a float64 / int64 array of the variable's shape. Anything else
    # goes the Python way: an input with a NaN or Inf to checked_step, an output to
    # front_write.

    def front_step(self, t: float, h: float) -> Any:
        """The block's step for the native front, whose (t, h) is on the grid and whose
        every input element is finite: its outputs, or None (logged) if none are to be written.
        """
        if not self._alive(t):
            return None
        inputs = {name: array.item() if scalar else array.copy()
                  for name, array, _, scalar in self._step_inputs}
        self.last_finite.update(inputs)
        return self._step_block(t, h, inputs)

    def front_messages(self) -> list[tuple[int, str, str]]:
        """The messages logged since the last call, as (status, category, text), taken out of
        the log queue that PythonFMU's fmi2DoStep would have handed to the host."""
        messages = [(int(m.status), m.category or "", str(m.msg)) for m in self.log_queue]
        self.log_queue.clear()
        return messages

    def front_plan(self) -> tuple[bytes, tuple[str, ...]] | None:
        """What the front needs to make the step: one :data:`STEP_ENTRY` per block input
        (address of its first element, element count, :data:`STEP_INPUT`) and per output
        (:data:`STEP_REAL` or :data:`STEP_INTEGER`), and the outputs' names in that order;
        None if an input is not float64 or an output not float64 or int64 (C-contiguous,
        writeable, at most 2-D), or if a subclass makes its own step (one of
        :data:`_STEP_METHODS`): every step then goes through PythonFMU."""
        if any(getattr(type(self), name) is not getattr(BlockSlave, name)
               for name in _STEP_METHODS):
            return None  # a step of its own: the front must call it
        entries = [(flat, STEP_INPUT) for _, _, flat, _ in self._step_inputs]
        entries += [(array, STEP_REAL if real else STEP_INTEGER)
                    for _, array, real in self._step_outputs]
        dtypes = {STEP_INPUT: np.float64, STEP_REAL: np.float64, STEP_INTEGER: np.int64}
        if any(a.dtype != dtypes[kind] or not a.flags.c_contiguous or not a.flags.writeable
               or a.ndim > 2 for a, kind in entries):
            return None
        plan = np.array([(a.ctypes.data, a.size, kind, a.ndim, (a.shape + (0, 0))[:2])
                         for a, kind in entries], dtype=STEP_ENTRY)
        return plan.tobytes(), tuple(name for name, _, _ in self._step_outputs)

    def _block_inputs(self, t: float) -> dict[str, Any]:
        """The block's inputs: a float for a scalar, a copy of an array; an input with a NaN
        or Inf element as :meth:`_non_finite_input` hands it over."""
        inputs = {}
        for name, array, flat, scalar in self._step_inputs:
            if scalar:
                value = array.item()
                finite = isfinite(value)
            else:
                finite = all_finite(flat)
                value = array.copy() if finite else None
            if finite:
                self.last_finite[name] = value
            else:
                value = self._non_finite_input(name, t)
            inputs[name] = value
        return inputs

    def _non_finite_input(self, name: str, t: float) -> Any:
        """An input with NaN or Inf elements, logged: as it is for a block that reports them
        itself (``checks_inputs``), else each such element replaced by its last finite value."""
        value = self.values[name]
        bad = _non_finite_elements(name, value)
        if self.checks_inputs:
            self.log(f"t = {t:g} s: non-finite input {', '.join(bad)}", Fmi2Status.warning)
        else:
            held = np.broadcast_to(self.last_finite.get(name, 0.0), value.shape)
            value = np.where(np.isfinite(value), value, held)
            self.log(f"t = {t:g} s: non-finite input {', '.join(bad)} replaced by its last "
                     "finite value", Fmi2Status.warning)
        return value.item() if value.ndim == 0 else value.copy()

    def _write_outputs(self, outputs) -> list[str]:
        """Copy the block's output tuple (fields named as the outputs) into the variables, if
        every element of its Real outputs is finite; else write nothing and return the NaN or
        Inf elements' names."""
        pairs = []
        for name, array, real in self._step_outputs:
            value = getattr(outputs, name)
            if real and not _finite(value):
                return [element for name, array, real in self._step_outputs if real
                        for element in _non_finite_elements(
                            name, np.reshape(getattr(outputs, name), array.shape))]
            pairs.append((array, value))
        for array, value in pairs:
            array[...] = value
        return []

    # --- FMU state ------------------------------------------------------------------------------

    def _state_signature(self) -> str:
        """What a state must have been written by: this model and its variables."""
        names = ",".join(f"{name}{list(a.shape)}{a.dtype.kind}" for name, a in self.values.items())
        return f"{type(self).__name__}:" + hashlib.sha256(names.encode()).hexdigest()[:16]

    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            return {
                "format": STATE_FORMAT,
                "model": self._state_signature(),
                "values": {name: encode(array) for name, array in self.values.items()},
                "last_finite": {n: encode(np.asarray(v)) for n, v in self.last_finite.items()},
                "block": encode(self.block),
            }
        except StateError as exc:  # the FMU boundary: report, never raise into the host
            self.log(f"cannot capture the FMU state: {exc}", Fmi2Status.error)
            return {"invalid": f"the FMU could not capture its state: {exc}"}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            values, last_finite, block = self._read_state(state)
        except (StateError, RecursionError) as exc:  # a state nested deeper than Python recurses
            self.log(f"FMU state refused, the instance is unchanged: {exc}", Fmi2Status.error)
            return
        for name, value in values.items():
            self.values[name][...] = value
        self.last_finite = last_finite
        self.block = block

    def _read_state(self, state: Any) -> tuple[dict, dict, Any]:
        """Decode and check a state completely before anything of the instance is changed."""
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
            raise StateError(state.get("invalid", "not a pan-fmu FMU state")
                             if isinstance(state, dict) else "not a pan-fmu FMU state")
        if state.get("model") != self._state_signature():
            raise StateError(f"written by {state.get('model')}, not by this FMU "
                             f"({self._state_signature()})")
        values = {}
        for name, data in dict(state["values"]).items():
            value = decode(data)
            own = self.values.get(name)
            if own is None or np.shape(value) != own.shape:
                raise StateError(f"variable {name} does not fit this FMU")
            values[name] = value
        last_finite = {name: decode(v) for name, v in dict(state["last_finite"]).items()}
        return values, last_finite, decode(state["block"])

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        """The state of serialised bytes; bytes that are not one give a state that
        :meth:`_set_fmu_state` refuses (raising here would make PythonFMU fail fatally)."""
        try:
            return json.loads(bytes(state).decode("utf-8"))
        except (ValueError, TypeError, RecursionError) as exc:  # too deeply nested: the last
            return {"invalid": f"not a serialised pan-fmu FMU state ({exc})"}

    # --- host calls -------------------------------------------------------------------------------

    def setup_experiment(self, start_time: float, stop_time: float | None,
                         tolerance: float | None) -> None:
        self.start_time = float(start_time)
        self.grid_step = None

    def _on_grid(self, t: float, h: float) -> tuple[float, float]:
        """The host's step (t, h) as (start + k h0, h0), h0 the first step size, when both are
        within 1e-6 h0 of that grid; otherwise as the host gave it.

        Hosts count time differently: ``t0 + k h`` (our master), ``t += h`` (Ecos), integer
        nanoseconds (libcosim, whose h then varies in the last bits). The blocks see one time.
        """
        h0 = self.grid_step
        if h0 is None:
            h0 = self.grid_step = h
        tol = 1e-6 * h0
        if not (h0 > 0.0 and abs(h - h0) <= tol):
            return t, h
        k = (t - self.start_time) / h0
        if not isfinite(k):  # a time that is no number, or off any grid
            return t, h
        on_grid = self.start_time + round(k) * h0
        return (on_grid, h0) if abs(on_grid - t) <= tol else (t, h)

    def _known(self, call: str, vrs: list[int], kind: type) -> list[bool]:
        """Which value references are variables of ``kind``; an error log names the others."""
        known = [isinstance(self.vars.get(vr), kind) for vr in vrs]
        if not all(known):
            bad = [vr for vr, ok in zip(vrs, known, strict=True) if not ok]
            self.log(f"{call}: no {kind.__name__} variable with value reference "
                     f"{', '.join(map(str, bad))}", Fmi2Status.error)
        return known

    def _variables(self, call: str, vrs: list[int], kind: type) -> tuple[list, list | None]:
        """The variable of each of ``vrs``, None where it is no variable of ``kind`` (logged by
        :meth:`_known`), and, when all are known, the runs ``(flat array, start, stop)`` of
        consecutive elements they are (``u[1]``..``u[6]`` is one run). Remembered per list when
        all are known: a host asks for the same lists every step."""
        key = (kind, tuple(vrs))
        found = self._lists.get(key)
        if found is None:
            known = self._known(call, vrs, kind)
            variables = [self.vars[vr] if ok else None for vr, ok in zip(vrs, known, strict=True)]
            if not all(known):
                return variables, None
            elements = [self._element_of.get(vr) for vr in vrs]
            runs = None if None in elements else _runs(elements)
            found = self._lists[key] = (variables, runs)
        return found

    def _get(self, call: str, vrs: list[int], kind: type, convert, default) -> list:
        variables, runs = self._variables(call, vrs, kind)
        if runs is not None:  # every element known: read them a run at a time
            values: list = []
            for flat, start, stop in runs:
                values += flat[start:stop].tolist()
            return values
        return [default if variable is None else convert(variable.getter())
                for variable in variables]

    def _set(self, call: str, vrs: list[int], values: list, kind: type) -> None:
        for variable, value in zip(self._variables(call, vrs, kind)[0], values, strict=False):
            if variable is None:
                continue
            if variable.causality not in _SETTABLE:
                self.log(f"{call}: {variable.name} is an {variable.causality.name} (value "
                         f"reference {variable.value_reference}): only inputs and parameters "
                         "can be set", Fmi2Status.error)
                continue
            variable.setter(value)

    def get_real(self, vrs):
        return self._get("fmi2GetReal", vrs, Real, float, 0.0)

    def get_integer(self, vrs):
        return self._get("fmi2GetInteger", vrs, Integer, int, 0)

    def get_boolean(self, vrs):
        return self._get("fmi2GetBoolean", vrs, Boolean, bool, False)

    def get_string(self, vrs):
        return self._get("fmi2GetString", vrs, String, str, "")

    def set_real(self, vrs, values):
        self._set("fmi2SetReal", vrs, values, Real)

    def set_integer(self, vrs, values):
        self._set("fmi2SetInteger", vrs, values, Integer)

    def set_boolean(self, vrs, values):
        self._set("fmi2SetBoolean", vrs, values, Boolean)

    def set_string(self, vrs, values):
        self._set("fmi2SetString", vrs, values, String)

    # --- modelDescription -----------------------------------------------------------------------

    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """PythonFMU's modelDescription plus units, output dependencies and initial unknowns."""
        root = super().to_xml(model_options or {})
        variables_node = root.find("ModelVariables")
        index_of = {}
        for index, node in enumerate(variables_node, start=1):
            index_of[node.get("name")] = index
            unit = self.units.get(node.get("name"))
            if unit is not None:
                node[0].set("unit", unit)
        position = list(root).index(root.find("CoSimulation")) + 1
        root.insert(position, self._unit_definitions())
        root.remove(root.find("ModelStructure"))
        root.append(self._model_structure(index_of))
        return root

    def _unit_definitions(self) -> Element:
        node = Element("UnitDefinitions")
        for name in sorted(set(self.units.values())):
            exponents, factor = unit_definition(name)
            unit = SubElement(node, "Unit", name=name)
            base = {key: str(value) for key, value in exponents.items()}
            if factor != 1.0:
                base["factor"] = repr(factor)
            SubElement(unit, "BaseUnit", base)
        return node

    def _elements(self, names, index_of) -> list[int]:
        return sorted(index_of[e] for n in names for e, _ in element_names(n, self.values[n].shape))

    def _model_structure(self, index_of: dict[str, int]) -> Element:
        structure = Element("ModelStructure")
        outputs = SubElement(structure, "Outputs")
        initial = SubElement(structure, "InitialUnknowns")
        for name in self.output_names:
            for element, _ in element_names(name, self.values[name].shape):
                index = str(index_of[element])
                for parent, sources in ((outputs, self.output_dependencies[name]),
                                        (initial, self.initial_dependencies[name])):
                    deps = " ".join(str(i) for i in self._elements(sources, index_of))
                    SubElement(parent, "Unknown", index=index, dependencies=deps)
        for parent in (outputs, initial):
            parent[:] = sorted(parent, key=lambda node: int(node.get("index")))
        return structure


def claim_native() -> tuple[int, bytes, BlockSlave | None]:
    """What the slave last constructed on this thread offers the FMU's native front:
    :data:`NATIVE_VERSION`, its :meth:`BlockSlave.memory_table`, and itself, for
    :meth:`BlockSlave.front_plan` and the other ``front_*`` methods.

    The front calls it right after PythonFMU's ``fmi2Instantiate`` (or ``fmi2Reset``) returned,
    on the same thread, to learn where the new instance keeps its variables and how to step
    it, and once right before, to take away what an earlier slave of the thread left;
    ``(NATIVE_VERSION, b"", None)`` (every call then goes through PythonFMU) if there is none.
    """
    slave = _CONSTRUCTED.pop(threading.get_ident(), lambda: None)()
    if slave is None:
        return NATIVE_VERSION, b"", None
    return NATIVE_VERSION, slave.memory_table(), slave


def scenario_experiment(scenario: Any) -> DefaultExperiment:
    """The FMU's default experiment: from 0 to the scenario's stop time, its communication step.

    Examples
    --------
    >>> from pan_fmu.scenarios import VesselScenario
    >>> experiment = scenario_experiment(VesselScenario())
    >>> experiment.stop_time, experiment.step_size
    (557.0, 0.2785)
    """
    return DefaultExperiment(start_time=0.0, stop_time=scenario.stop_time,
                             step_size=scenario.step)
