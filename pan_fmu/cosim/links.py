"""A connection checked, and how each value crosses it: types, units, transformations.

A connection goes from an output to an input. What the master lets across (SSP 1.0, sections
4.5.1 and 4.5.2; see docs/cosimulating-your-fmus.md):

* the same SSP type at both ends: Real to Real (FMI 3.0 ``Float32`` and ``Float64`` alike,
  converted between the two ends' units, then through a ``LinearTransformation``), Integer to
  Integer (FMI 3.0's eight integer types alike), Boolean to Boolean, String to String,
  Enumeration to Enumeration of the same items;
* Integer to Enumeration and back (SSP: an Enumeration is an Integer underneath);
* Enumerations of different items through an ``EnumerationMappingTransformation`` (by item
  name; an item not in the table keeps its name) or an ``IntegerMappingTransformation`` (by
  value), when every item of the source maps to an item of the target;
* a ``BooleanMappingTransformation`` on Booleans, an ``IntegerMappingTransformation`` on
  Integers and Enumerations.

Anything else is refused before any FMU is instantiated, with a ``ValueError`` naming the
connection, both ends and both types (or units, or the transformation). A value that cannot
cross at run time (an Integer too large for an ``Int8`` input, an Integer that is no item of the
input's Enumeration) stops the run with a :class:`LinkError` naming the connection and the value.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from pan_fmu.cosim.kinds import Kind
from pan_fmu.cosim.system import Connection
from pan_fmu.cosim.transformations import (
    BooleanMapping,
    EnumerationMapping,
    IntegerMapping,
    LinearTransformation,
)
from pan_fmu.cosim.unit_conversion import UnitDefinition, conversion

__all__ = ["End", "Link", "LinkError", "plan_link"]

_WRAP = 2**64


class LinkError(ValueError):
    """A value that cannot cross a connection (out of the input's range, no item of its
    Enumeration); the message names the connection and the value."""


@dataclass(frozen=True)
class End:
    """What :func:`plan_link` needs of one end of a connection.

    Attributes
    ----------
    label : str
        ``component.variable``.
    causality : str
        The variable's causality.
    kind : Kind
        How its type is carried.
    unit : str or None
        Its unit (the SSD connector's, else the variable's or its declared type's).
    units : mapping of str to UnitDefinition
        The definitions its unit is looked up in.
    items : mapping of str to int, or None
        An Enumeration's items, name to value.
    relative : bool
        A relative quantity (FMI ``relativeQuantity``).
    """

    label: str
    causality: str
    kind: Kind
    unit: str | None = None
    units: Mapping[str, UnitDefinition] | None = None
    items: Mapping[str, int] | None = None
    relative: bool = False

    def describe(self) -> str:
        kind = self.kind.signal if self.kind.signal == self.kind.name \
            else f"{self.kind.signal} ({self.kind.name})"
        return f"{self.label} is {'an' if kind[0] in 'AEIOU' else 'a'} {kind}"


@dataclass(frozen=True)
class Link:
    """A checked connection: the kinds of its ends and the conversion of its values.

    Attributes
    ----------
    connection : Connection
    start, end : Kind
    convert : callable or None
        Takes a value as the bus holds it (float, or int for Integers, Enumerations and
        Booleans, a ``UInt64`` as its 64 bits in an int64, or str) and returns the value for the
        input, in the same form; None when the value crosses unchanged.
    """

    connection: Connection
    start: Kind
    end: Kind
    convert: Callable[[Any], Any] | None = None


def plan_link(connection: Connection, start: End, end: End) -> Link:
    """Check ``connection`` and return how its values cross it.

    Raises
    ------
    ValueError
        Naming the connection, its ends and their types, units or transformation, for a
        connection the master does not run (module doc).
    """
    where = f"connection '{connection}'"
    if start.causality != "output" or end.causality != "input":
        raise ValueError(f"{where} must go from an output to an input, not from "
                         f"{start.causality} to {end.causality}")
    signals = {start.kind.signal, end.kind.signal}
    if len(signals) > 1 and signals != {"Integer", "Enumeration"}:
        raise ValueError(
            f"{where}: {start.describe()} and {end.describe()}: SSP 1.0 connects a type to "
            "itself only (and Integers to Enumerations); convert inside an FMU")
    transformation = connection.transformation
    if transformation is not None and not signals <= set(transformation.signals):
        raise ValueError(f"{where}: a {transformation.tag} applies to "
                         f"{' or '.join(transformation.signals)} ends, and {start.describe()} "
                         f"and {end.describe()}")
    try:
        if signals == {"Real"}:
            return Link(connection, start.kind, end.kind, _real(connection, start, end))
        if signals == {"Boolean"}:
            return Link(connection, start.kind, end.kind, _boolean(transformation))
        if signals == {"String"}:
            return Link(connection, start.kind, end.kind)
        return Link(connection, start.kind, end.kind, _integer(where, transformation, start, end))
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None


def _compose(steps: list[Callable[[float], float]]) -> Callable[[float], float] | None:
    if not steps:
        return None
    if len(steps) == 1:
        return steps[0]
    first, second = steps

    def both(value: float) -> float:
        return second(first(value))
    return both


def _real(connection: Connection, start: End, end: End) -> Callable[[float], float] | None:
    """Unit conversion (unless suppressed), then the linear transformation."""
    steps = []
    if not connection.suppress_unit_conversion:
        try:
            unit = conversion(start.unit, end.unit, start.units or {}, end.units or {},
                              start.relative or end.relative)
        except ValueError as error:
            raise ValueError(f"{start.label} and {end.label}: {error}") from None
        if unit is not None:
            steps.append(unit.apply)
    if isinstance(connection.transformation, LinearTransformation):
        steps.append(connection.transformation.apply)
    return _compose(steps)


def _boolean(transformation) -> Callable[[int], int] | None:
    if not isinstance(transformation, BooleanMapping):
        return None
    table = {int(s): int(t) for s, t in transformation.entries}

    def mapped(value: int) -> int:
        flag = int(value != 0)
        return table.get(flag, flag)
    return mapped


def _item_table(transformation, start: End, end: End) -> dict[int, int] | None:
    """Enumeration to Enumeration: every source item's value to its target value; None where
    the value passes unchanged. Refuses a table that leaves a source item without a target."""
    start_items, end_items = dict(start.items), dict(end.items)
    if isinstance(transformation, EnumerationMapping):
        for names, items, side in ((dict(transformation.entries), start_items, start),
                                   (dict(transformation.entries).values(), end_items, end)):
            unknown = sorted(set(names) - set(items))
            if unknown:
                raise ValueError(f"the EnumerationMappingTransformation names {unknown}, no "
                                 f"items of {side.label} ({sorted(items)})")
        names = {s: transformation.table.get(s, s) for s in start_items}
        missing = sorted(s for s, t in names.items() if t not in end_items)
        if missing:
            raise ValueError(f"the item(s) {missing} of {start.label} have no item of the same "
                             f"name in {end.label} ({sorted(end_items)}); map them in the "
                             "EnumerationMappingTransformation")
        return {start_items[s]: end_items[t] for s, t in names.items()}
    table = transformation.table if isinstance(transformation, IntegerMapping) else {}
    values = {v: table.get(v, v) for v in start_items.values()}
    invalid = sorted(v for v in values.values() if v not in end_items.values())
    if invalid:
        what = "maps items to" if table else "has items of value"
        raise ValueError(f"{start.label} {what} {invalid}, which are no items of {end.label} "
                         f"({end_items}); give an EnumerationMappingTransformation")
    if start_items == end_items and not table:
        return None
    return values


def _integer(where: str, transformation, start: End, end: End) -> Callable[[int], int] | None:
    """Integers and Enumerations: by table, then checked against the input's range or items."""
    unsigned = start.kind.name == "UInt64"
    table: dict[int, int] | None = None
    checked = True  # the value must be checked against the input's range or items
    if start.items is not None and end.items is not None:
        table = _item_table(transformation, start, end)
        checked = False
    elif isinstance(transformation, IntegerMapping):
        table = transformation.table
    low, high = end.kind.bounds
    valid = None if end.items is None else frozenset(end.items.values())
    if checked and valid is None:
        source = start.kind.bounds
        checked = table is not None or not (low <= source[0] and source[1] <= high)
    if table is None and not checked:
        return None
    strict = start.items is not None and end.items is not None

    def convert(value: int) -> int:
        value = int(value) % _WRAP if unsigned else int(value)
        if table is not None:
            mapped = table.get(value)
            if mapped is None and strict:
                raise LinkError(f"{where}: {value} is no item of {start.label}'s enumeration")
            value = value if mapped is None else mapped
        if checked and (not low <= value <= high or valid is not None and value not in valid):
            allowed = f"an item of {sorted(valid)}" if valid is not None else \
                f"values in [{low}, {high}]"
            raise LinkError(f"{where}: {value} cannot reach {end.label}, which takes {allowed}")
        return value - _WRAP if value > 2**63 - 1 else value
    return convert
