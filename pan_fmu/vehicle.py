"""A vehicle for the allocator: its control matrix, actuators, estimator and experiment.

A vehicle file (TOML, docs/vehicles.md) says everything an Allocator FMU needs to know about the
vehicle it serves: the nominal control matrix B of ``v = B u`` (paper equation (1)), the actuator
bounds, what each virtual control and each actuator is called and in which unit it is measured,
the rate limits, and the defaults of the allocator (method, RLS of the effectiveness w of
equation (6), null-space excitation) and of the experiment. :func:`load_vehicle` reads and checks
one; every mistake is a :class:`VehicleError` (a ValueError) naming the key::

    name = "Hexacopter"                  # the FMU's model name (an identifier)
    B = [[1.0, 1.0], [0.5, -0.5]]        # n rows of m
    umin = 0.0                           # one bound for all actuators, or m of them
    umax = [1.0, 1.0]

    [virtual]                            # optional, one entry per virtual control
    names = ["thrust", "roll"]
    units = ["N", "N.m"]                 # or one unit for all

    [actuators]                          # optional, one entry per actuator
    names = ["rotor 1", "rotor 2"]
    units = "N"
    rate_limit = [50.0, 50.0]            # units of u per second; needs experiment.step

    [allocator]                          # optional: start values of the FMU's parameters
    method = "pan"
    adaptive = true
    excitation = 0.05

    [rls]                                # optional: pan_fmu.adaptation.estimation.RLSSettings
    memory = 5.0                         # the defaults need no tuning (docs/estimation.md)

    [experiment]                         # optional: the FMU's default experiment
    stop_time = 10.0
    step = 0.01

:meth:`Vehicle.to_dict` writes the checked vehicle back in the same layout (B scaled, every key
explicit), which :func:`parse_vehicle` reads: the Allocator FMU carries its vehicle that way.

Examples
--------
>>> vehicle = parse_vehicle({"name": "Pair", "B": [[1.0, 2.0]], "umin": -1.0, "umax": 1.0})
>>> vehicle.n, vehicle.m, vehicle.actuators[1].unit
(1, 2, '1')
>>> parse_vehicle({"name": "Pair", "B": [[1.0, 2.0]], "umin": 1.0, "umax": 1.0})
Traceback (most recent call last):
...
pan_fmu.vehicle.VehicleError: vehicle: umin: must be < umax, violated for actuator(s) [1, 2]
"""

from __future__ import annotations

import dataclasses
import keyword
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pan_fmu.adaptation.adaptive import AdaptiveAllocator, check_delay
from pan_fmu.adaptation.estimation import RLSSettings
from pan_fmu.allocation import ALLOCATORS
from pan_fmu.units import unit_definition

__all__ = [
    "Channel", "Experiment", "Vehicle", "VehicleError", "load_vehicle", "parse_vehicle",
    "rls_settings",
]

#: the keys of a vehicle file: table -> key -> what it holds (docs/vehicles.md)
KEYS: dict[str, dict[str, str]] = {
    "": {
        "name": "model name of the FMU: letters, digits, _ (not starting with a digit)",
        "description": "description of the FMU",
        "source": "where B and the bounds come from",
        "B": "nominal control matrix, n rows of m numbers",
        "B_scale": "factor applied to every element of B (default 1)",
        "umin": "lower bound of each actuator (one number or m)",
        "umax": "upper bound of each actuator (one number or m)",
    },
    "virtual": {
        "names": "name of each virtual control (n strings)",
        "units": "unit of the virtual controls (one string or n)",
        "descriptions": "description of the virtual controls (one string or n)",
    },
    "actuators": {
        "names": "name of each actuator (m strings)",
        "units": "unit of the actuator commands (one string or m)",
        "descriptions": "description of the actuators (one string or m)",
        "rate_limit": "largest |du/dt| of each actuator, units of u per s (one number or m)",
    },
    "allocator": {
        "method": "allocation method: " + " | ".join(ALLOCATORS),
        "adaptive": "estimate the effectiveness w by RLS",
        "excitation": "null-space excitation amplitude, fraction of the half-range (0: off)",
        "excitation_period": "fundamental period of the excitation (s)",
        "measurement_delay": 'outputs between a command and its y: "auto" (found from the '
                             "data, the default) or an integer",
        "w0": "initial effectiveness estimate (one number or m, in [0, 1])",
    },
    "rls": {f.name: f"RLSSettings.{f.name}" for f in dataclasses.fields(RLSSettings)},
    "experiment": {
        "start_time": "start of the default experiment (s, default 0)",
        "stop_time": "end of the default experiment (s)",
        "step": "communication step (s); the interval the rate limits apply over",
    },
}

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


class VehicleError(ValueError):
    """A mistake in a vehicle file; the message names the file and the key."""


@dataclass(frozen=True)
class Channel:
    """One virtual control or one actuator: its name (may be empty), unit and description."""

    name: str = ""
    unit: str = "1"
    description: str = ""

    @property
    def label(self) -> str:
        """``name, description``, either part left out when empty."""
        return ", ".join(part for part in (self.name, self.description) if part)


@dataclass(frozen=True)
class Experiment:
    """The default experiment: from ``start_time`` to ``stop_time`` in steps of ``step`` (s)."""

    stop_time: float
    step: float
    start_time: float = 0.0


@dataclass(frozen=True, eq=False)
class Vehicle:
    """A checked vehicle (build one with :func:`parse_vehicle` or :func:`load_vehicle`).

    Attributes
    ----------
    name : str
        Model name of its Allocator FMU.
    B : ndarray (n, m)
        Nominal control matrix, B_scale applied.
    umin, umax : ndarray (m,)
        Actuator bounds.
    virtual, actuators : tuple of Channel
        The n virtual controls and the m actuators.
    rate_limit : ndarray (m,) or None
        Largest |du/dt| (units of u per s); applied over ``experiment.step``.
    method, adaptive, excitation, excitation_period, measurement_delay, w0, rls
        Start values of the allocator's parameters
        (:class:`~pan_fmu.adaptation.adaptive.AdaptiveAllocator`).
    experiment : Experiment or None
        The default experiment.
    """

    name: str
    B: np.ndarray
    umin: np.ndarray
    umax: np.ndarray
    virtual: tuple[Channel, ...]
    actuators: tuple[Channel, ...]
    description: str = ""
    source: str = ""
    rate_limit: np.ndarray | None = None
    method: str = "pan"
    adaptive: bool = True
    excitation: float = 0.0
    excitation_period: float = 2.0
    measurement_delay: int | str = "auto"
    w0: np.ndarray = field(default_factory=lambda: np.ones(0))
    rls: RLSSettings = field(default_factory=RLSSettings)
    experiment: Experiment | None = None

    @property
    def n(self) -> int:
        """Number of virtual controls."""
        return self.B.shape[0]

    @property
    def m(self) -> int:
        """Number of actuators."""
        return self.B.shape[1]

    def rate_options(self) -> dict[str, Any]:
        """The rate-limit options of :func:`~pan_fmu.allocation.make_allocator` (none without)."""
        if self.rate_limit is None:
            return {}
        return {"rate_max": self.rate_limit, "dt": self.experiment.step}

    def make_allocator(self, **changes) -> AdaptiveAllocator:
        """The library's adaptive allocator with this vehicle's settings (``changes`` override
        the keyword arguments of :class:`~pan_fmu.adaptation.adaptive.AdaptiveAllocator`)."""
        settings = {
            "method": self.method, "adaptive": self.adaptive, "rls": self.rls,
            "excitation": self.excitation, "excitation_period": self.excitation_period,
            "measurement_delay": self.measurement_delay, "w0": self.w0, **self.rate_options(),
        }
        settings.update(changes)
        return AdaptiveAllocator(self.B, self.umin, self.umax, **settings)

    def to_dict(self) -> dict[str, Any]:
        """The vehicle in the layout of a vehicle file, every key explicit (JSON-able)."""
        def channels(items: tuple[Channel, ...]) -> dict[str, list[str]]:
            return {"names": [c.name for c in items], "units": [c.unit for c in items],
                    "descriptions": [c.description for c in items]}

        data: dict[str, Any] = {
            "name": self.name, "description": self.description, "source": self.source,
            "B": self.B.tolist(), "umin": self.umin.tolist(), "umax": self.umax.tolist(),
            "virtual": channels(self.virtual), "actuators": channels(self.actuators),
            "allocator": {
                "method": self.method, "adaptive": self.adaptive, "excitation": self.excitation,
                "excitation_period": self.excitation_period,
                "measurement_delay": self.measurement_delay, "w0": self.w0.tolist(),
            },
            "rls": {f.name: getattr(self.rls, f.name) for f in dataclasses.fields(RLSSettings)},
        }
        if self.rate_limit is not None:
            data["actuators"]["rate_limit"] = self.rate_limit.tolist()
        if self.experiment is not None:
            data["experiment"] = dataclasses.asdict(self.experiment)
        return data


def load_vehicle(path: str | Path) -> Vehicle:
    """Read and check the vehicle file ``path`` (TOML).

    Raises
    ------
    VehicleError
        Naming the file and the key at fault (or the line of a TOML syntax error).
    """
    import tomllib  # here: an FMU imports this module, and Python 3.10 has no tomllib

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise VehicleError(f"{path}: cannot read: {exc.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise VehicleError(f"{path}: not a TOML file: {exc}") from None
    return parse_vehicle(data, origin=str(path))


def parse_vehicle(data: dict[str, Any], origin: str = "vehicle") -> Vehicle:
    """Check the contents of a vehicle file (a dict as ``tomllib`` reads it) and build it.

    Parameters
    ----------
    data : dict
        The file's tables and keys.
    origin : str
        What the error messages name as the source (the file's path).

    Raises
    ------
    VehicleError
        ``"<origin>: <key>: <problem>"``, for the first mistake found.
    """
    try:
        return _parse(data)
    except VehicleError as exc:
        raise VehicleError(f"{origin}: {exc}") from None


def _parse(data: dict[str, Any]) -> Vehicle:
    _check_keys(data)
    name = _string(data, "name", required=True)
    if not _IDENTIFIER.match(name) or keyword.iskeyword(name):
        raise VehicleError(f"name: {name!r} is not an identifier (letters, digits and _, not "
                           "starting with a digit)")
    B = _matrix(data, "B") * _number(data, "B_scale", 1.0)
    n, m = B.shape
    umin, umax = _vector(data, "umin", m), _vector(data, "umax", m)
    bad = np.flatnonzero(umin >= umax)
    if bad.size:
        raise VehicleError(f"umin: must be < umax, violated for actuator(s) "
                           f"{(bad + 1).tolist()}")
    virtual = _channels(data.get("virtual", {}), "virtual", n)
    actuators = _channels(data.get("actuators", {}), "actuators", m)
    experiment = _experiment(data.get("experiment"))
    allocator, rls = data.get("allocator", {}), data.get("rls", {})
    rate_limit = None
    if "rate_limit" in data.get("actuators", {}):
        rate_limit = _vector(data["actuators"], "rate_limit", m, "actuators.")
        if np.any(rate_limit <= 0.0):
            raise VehicleError("actuators.rate_limit: must be > 0")
        if experiment is None:
            raise VehicleError("actuators.rate_limit: needs experiment.step (the interval the "
                               "rate limits apply over)")
    method = _string(allocator, "method", "allocator.", default="pan")
    if method not in ALLOCATORS:
        raise VehicleError(f"allocator.method: must be one of {sorted(ALLOCATORS)}, got "
                           f"{method!r}")
    try:
        delay = check_delay(allocator.get("measurement_delay", "auto"), "")
    except ValueError as exc:
        raise VehicleError(f"allocator.measurement_delay: {str(exc).strip()}") from None
    excitation = _number(allocator, "excitation", 0.0, "allocator.")
    if excitation < 0.0:
        raise VehicleError(f"allocator.excitation: must be >= 0, got {excitation:g}")
    period = _number(allocator, "excitation_period", 2.0, "allocator.")
    if period <= 0.0:
        raise VehicleError(f"allocator.excitation_period: must be > 0, got {period:g}")
    vehicle = Vehicle(
        name=name, B=B, umin=umin, umax=umax, virtual=virtual, actuators=actuators,
        description=_string(data, "description", default=""),
        source=_string(data, "source", default=""), rate_limit=rate_limit, method=method,
        adaptive=_boolean(allocator, "adaptive", True, "allocator."),
        excitation=excitation, excitation_period=period, measurement_delay=delay,
        w0=_vector(allocator, "w0", m, "allocator.", default=1.0),
        rls=rls_settings({f.name: rls[f.name] for f in dataclasses.fields(RLSSettings)
                          if f.name in rls}, "rls.", VehicleError),
        experiment=experiment,
    )
    try:
        vehicle.make_allocator()
    except ValueError as exc:  # what only the allocator checks: w0 in [0, 1], B not all zero,
        # an earth-frame bias only for n = 3
        keys = {"w0": "allocator.w0", "bias_frame": "rls.bias_frame"}
        key = next((k for start, k in keys.items() if str(exc).startswith(start)), "B")
        raise VehicleError(f"{key}: {exc}") from None
    return vehicle


def rls_settings(values: dict[str, Any], prefix: str, error: type[Exception] = ValueError):
    """:class:`RLSSettings` from ``values``; an error names the setting as ``prefix + field``.

    Examples
    --------
    >>> rls_settings({"forgetting": 1.5}, "rls_")
    Traceback (most recent call last):
    ...
    ValueError: rls_forgetting must be in (0, 1], got 1.5
    """
    kinds = {f.name: type(getattr(RLSSettings(), f.name)) for f in dataclasses.fields(RLSSettings)}
    for key, value in values.items():
        kind = kinds[key]
        if kind is str:
            if not isinstance(value, str):
                raise error(f"{prefix}{key} must be a string, got {value!r}")
            continue
        valid = isinstance(value, bool) if kind is bool else (
            isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, (bool, np.bool_)))
        if not valid or (kind is int and int(value) != value):
            what = {bool: "a Boolean", int: "an integer"}.get(kind, "a number")
            raise error(f"{prefix}{key} must be {what}, got {value!r}")
        if kind is not bool and not math.isfinite(value):
            raise error(f"{prefix}{key} must be finite, got {value!r}")
    try:
        return RLSSettings(**values)
    except ValueError as exc:
        message = str(exc)
        for name in sorted(kinds, key=len, reverse=True):
            message = re.sub(rf"\b{name}\b", prefix + name, message)
        raise error(message) from None


# --- the checks, one per kind of value --------------------------------------------------------

def _check_keys(data: dict[str, Any]) -> None:
    for key, value in data.items():
        if key in KEYS and key:
            if not isinstance(value, dict):
                raise VehicleError(f"{key}: must be a table [{key}]")
            for inner in value:
                if inner not in KEYS[key]:
                    raise VehicleError(f"{key}.{inner}: unknown key (known in [{key}]: "
                                       f"{', '.join(KEYS[key])})")
        elif key not in KEYS[""]:
            known = ", ".join([*KEYS[""], *(f"[{t}]" for t in KEYS if t)])
            raise VehicleError(f"{key}: unknown key (known: {known})")


def _string(table, key, prefix="", default=None, required=False) -> str:
    if key not in table:
        if required:
            raise VehicleError(f"{prefix}{key}: missing")
        return default
    if not isinstance(table[key], str):
        raise VehicleError(f"{prefix}{key}: must be a string, got {table[key]!r}")
    return table[key]


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number(table, key, default, prefix="") -> float:
    value = table.get(key, default)
    if not _is_number(value):
        raise VehicleError(f"{prefix}{key}: must be a number, got {value!r}")
    if not math.isfinite(value):
        raise VehicleError(f"{prefix}{key}: must be finite, got {value!r}")
    return float(value)


def _boolean(table, key, default, prefix="") -> bool:
    value = table.get(key, default)
    if not isinstance(value, bool):
        raise VehicleError(f"{prefix}{key}: must be true or false, got {value!r}")
    return value


def _finite(values: list, element: str) -> np.ndarray:
    """``values`` as floats; ``element`` names element k when formatted with k (1-based)."""
    for index, value in enumerate(values, start=1):
        if not _is_number(value):
            raise VehicleError(f"{element.format(index)}: must be a number, got {value!r}")
        if not math.isfinite(value):
            raise VehicleError(f"{element.format(index)}: must be finite, got {value!r}")
    return np.array(values, dtype=float)


def _vector(table, key, size, prefix="", default=None) -> np.ndarray:
    if key not in table and default is None:
        raise VehicleError(f"{prefix}{key}: missing")
    value = table.get(key, default)
    if not isinstance(value, list):
        return np.full(size, _number({key: value}, key, None, prefix))
    if len(value) != size:
        raise VehicleError(f"{prefix}{key}: has {len(value)} elements, expected {size} (one per "
                           "actuator)")
    return _finite(value, prefix + key + "[{}]")


def _matrix(table, key) -> np.ndarray:
    rows = table.get(key)
    if rows is None:
        raise VehicleError(f"{key}: missing")
    if not isinstance(rows, list) or not rows or not all(isinstance(r, list) for r in rows):
        raise VehicleError(f"{key}: must be a list of n >= 1 rows, each a list of m numbers")
    m = len(rows[0])
    if m == 0:
        raise VehicleError(f"{key}: row 1 is empty (m must be >= 1)")
    for i, row in enumerate(rows, start=1):
        if len(row) != m:
            raise VehicleError(f"{key}: row {i} has {len(row)} elements, row 1 has {m}")
        _finite(row, f"{key}[{i},{{}}]")
    return np.array(rows, dtype=float)


def _channels(table: dict, prefix: str, size: int) -> tuple[Channel, ...]:
    what = "virtual control" if prefix == "virtual" else "actuator"
    columns = {}
    for key, default in (("names", ""), ("units", "1"), ("descriptions", "")):
        value = table.get(key, default)
        if isinstance(value, str) and (key != "names" or key not in table):
            value = [value] * size  # one unit or description for all
        if not isinstance(value, list) or len(value) != size:
            raise VehicleError(f"{prefix}.{key}: must be a list of {size} strings (one per "
                               f"{what}), got {value!r}")
        for index, item in enumerate(value, start=1):
            if not isinstance(item, str):
                raise VehicleError(f"{prefix}.{key}[{index}]: must be a string, got {item!r}")
        columns[key] = value
    for index, unit in enumerate(columns["units"], start=1):
        try:
            unit_definition(unit)
        except ValueError as exc:
            raise VehicleError(f"{prefix}.units[{index}]: {exc}") from None
    return tuple(Channel(*item) for item in zip(columns["names"], columns["units"],
                                                 columns["descriptions"], strict=True))


def _experiment(table: dict | None) -> Experiment | None:
    if table is None:
        return None
    for key in ("stop_time", "step"):
        if key not in table:
            raise VehicleError(f"experiment.{key}: missing")
    start = _number(table, "start_time", 0.0, "experiment.")
    stop = _number(table, "stop_time", None, "experiment.")
    step = _number(table, "step", None, "experiment.")
    if not stop > start:
        raise VehicleError(f"experiment.stop_time: must be > start_time ({start:g}), got {stop:g}")
    if not 0.0 < step <= stop - start:
        raise VehicleError(f"experiment.step: must be in (0, stop_time - start_time], got "
                           f"{step:g}")
    return Experiment(stop_time=stop, step=step, start_time=start)
