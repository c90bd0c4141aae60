"""What a system's FMUs declare, checked before any FMU is instantiated: the variables at the
ends of its connections, its parameter values, the variables it records.

Both the master (:func:`pan_fmu.cosim.simulate`) and :func:`pan_fmu.cosim.pack_ssp` check a
system with these functions, so that an archive packed by the one is run by the other, and a
system the master refuses is not packed.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from pan_fmu.cosim.kinds import Kind, kind_of
from pan_fmu.cosim.links import End, Link, plan_link
from pan_fmu.cosim.system import Component, System
from pan_fmu.cosim.unit_conversion import UnitDefinition
from pan_fmu.fmi.integer import check_integer

__all__ = ["carried", "check_parameters", "end_of", "items", "kind", "parameter_value",
           "plan_links", "settable", "unit_definitions", "variable"]


def variable(description, component: str, name: str, role: str):
    """The model variable ``name``; ``ValueError`` naming ``role`` if there is none."""
    for v in description.modelVariables:
        if v.name == name:
            return v
    raise ValueError(f"{role}: component {component!r} has no variable {name!r}")


def carried(description, v) -> bool:
    """True for a variable of a type the master carries (a scalar of an SSP 1.0 type)."""
    return kind_of(description.fmiVersion, v.type) is not None and not v.dimensions


def kind(description, component: str, name: str, role: str) -> Kind:
    """How the variable ``name`` is carried; ``ValueError`` naming ``role`` for one the
    master does not carry (an FMI 3.0 Binary, Clock or array)."""
    v = variable(description, component, name, role)
    if not carried(description, v):
        what = "an array" if v.dimensions else f"a {v.type}"
        raise ValueError(f"{role}: '{component}.{name}' is {what}, which the master does not "
                         "carry (Real, Integer, Boolean, String and Enumeration scalars)")
    return kind_of(description.fmiVersion, v.type)


def unit_definitions(description) -> dict[str, UnitDefinition]:
    """The FMU's ``UnitDefinitions``, by name."""
    return {u.name: UnitDefinition.read(u) for u in description.unitDefinitions}


def items(v) -> dict[str, int] | None:
    """An Enumeration variable's items, name to value (None for another type)."""
    if v.type != "Enumeration":
        return None
    return {item.name: int(item.value) for item in getattr(v.declaredType, "items", ())}


def end_of(description, component: str, name: str, role: str, connector_unit: str | None,
           system_units: Mapping[str, UnitDefinition]) -> End:
    """The :class:`~pan_fmu.cosim.links.End` of a connection at ``component.name``: its
    unit is the SSD connector's ``connector_unit`` (defined in ``system_units``) if given, else
    the variable's or its declared type's (defined in the FMU or the SSD)."""
    v = variable(description, component, name, role)
    declared = v.declaredType
    unit = v.unit or (declared.unit if declared is not None else None)
    if connector_unit is not None and unit is not None and connector_unit != unit:
        raise ValueError(f"{role}: the SSD gives '{component}.{name}' the unit "
                         f"{connector_unit!r}, its FMU {unit!r}")
    relative = bool(v.relativeQuantity or declared is not None and declared.relativeQuantity)
    units = dict(system_units) if connector_unit is not None else \
        {**system_units, **unit_definitions(description)}
    return End(f"{component}.{name}", v.causality, kind(description, component, name, role),
               connector_unit or unit, units, items(v), relative)


def plan_links(system: System, descriptions: Mapping[str, object]) -> list[Link]:
    """Every connection of ``system`` checked and planned (:func:`~pan_fmu.cosim.links.
    plan_link`), with ``descriptions`` the components' modelDescriptions by name."""
    units = {u.name: u for u in system.units}
    connector_units = {c.name: c.connector_units for c in system.components}
    links = []
    for c in system.connections:
        role = f"connection '{c}'"
        ends = [end_of(descriptions[component], component, name, role,
                       connector_units[component].get(name), units)
                for component, name in ((c.start_component, c.start_variable),
                                        (c.end_component, c.end_variable))]
        links.append(plan_link(c, *ends))
    return links


def settable(v) -> bool:
    """True for a variable whose start value may be set before initialisation (FMI 2.0
    section 3.2.3, FMI 3.0 section 2.3.3): not a constant, and an input, a parameter or a
    variable of initial ``exact`` or ``approx``."""
    return v.variability != "constant" and (
        v.causality in ("input", "parameter") or v.initial in ("exact", "approx"))


def check_parameters(component: Component, description) -> dict[str, tuple[Kind, object]]:
    """``component``'s parameter values, checked: ``name -> (kind, value)``.

    Raises
    ------
    ValueError
        Naming the component and the parameter, for a name the FMU does not have, a variable
        whose start value cannot be set, or a value that does not fit its type.
    """
    checked = {}
    for name, value in component.parameters.items():
        v = variable(description, component.name, name, "parameters")
        if not settable(v):
            raise ValueError(f"parameters: '{component.name}.{name}' is a {v.variability} "
                             f"{v.causality} (initial {v.initial}): its start value cannot "
                             "be set")
        carried_kind = kind(description, component.name, name, "parameters")
        checked[name] = carried_kind, parameter_value(
            f"parameters: component {component.name!r}: {name}", carried_kind, value,
            items(v))
    return checked


def parameter_value(name: str, kind: Kind, value: object,
                    items: Mapping[str, int] | None = None) -> object:
    """``value`` checked against the type ``kind`` (an FMI 2.0 Integer in 32 bits, ...); an
    Enumeration's value may be the name of one of its ``items`` (as an SSV file gives it).

    Raises
    ------
    ValueError
        Naming ``name`` when the value does not fit the type.
    """
    if kind.signal == "Enumeration" and isinstance(value, str):
        if value not in (items or {}):
            raise ValueError(f"{name}: {value!r} is no item of its enumeration "
                             f"({sorted(items or {})})")
        value = items[value]
    if kind.signal in ("Integer", "Enumeration"):
        low, high = kind.bounds
        if kind.dtype == np.int32:
            return check_integer(name, value)
        if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer) \
                or not low <= value <= high:
            raise ValueError(f"{name}: expected an integer in [{low}, {high}] (an FMI "
                             f"{kind.name}), got {value!r}")
        return int(value)
    if kind.signal == "Real":
        if isinstance(value, bool | np.bool_) or not isinstance(
                value, int | float | np.integer | np.floating):
            raise ValueError(f"{name}: expected a Real number, got {value!r}")
        return float(value)
    if kind.signal == "Boolean":
        if not isinstance(value, bool | np.bool_):
            raise ValueError(f"{name}: expected a Boolean, got {value!r}")
        return bool(value)
    if not isinstance(value, str):
        raise ValueError(f"{name}: expected a {kind.name}, got {value!r}")
    return value
