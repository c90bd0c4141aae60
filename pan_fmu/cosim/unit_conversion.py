"""The units of a connection's two ends: checked, and the conversion between them.

A unit is defined, in an FMU's ``UnitDefinitions`` as in an SSD's ``ssd:Units``, by its SI
base-unit exponents (kg, m, s, A, K, mol, cd, rad) and the factor and offset that take a value to
them: ``base = factor * value + offset`` (FMI 2.0 section 2.2.2, SSP 1.0 section 4.4.2). Two
ends in the same unit, or one without a unit, pass the value unchanged; two ends in units with
the same exponents convert it, ``target = (factor_s * x + offset_s - offset_t) / factor_t`` (the
offsets left out for a ``relativeQuantity``); any other pair is refused, naming both units.

Examples
--------
>>> m = UnitDefinition("m", (0, 1, 0, 0, 0, 0, 0, 0))
>>> mm = UnitDefinition("mm", (0, 1, 0, 0, 0, 0, 0, 0), factor=0.001)
>>> UnitConversion(m, mm).apply(1.5)
1500.0
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from lxml import etree

__all__ = ["BASE_UNITS", "UnitConversion", "UnitDefinition", "conversion"]

#: the SI base units of FMI 2.0 and SSP 1.0, in the order of :attr:`UnitDefinition.exponents`
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"


@dataclass(frozen=True)
class UnitDefinition:
    """A named unit: its SI base-unit exponents, factor and offset."""

    name: str
    exponents: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0

    @classmethod
    def read(cls, unit) -> UnitDefinition:
        """From FMPy's ``Unit`` of a modelDescription (``.baseUnit``) or of an SSD (flat)."""
        base = getattr(unit, "baseUnit", unit)
        if base is None:  # a Unit without BaseUnit: dimensionless, factor 1
            return cls(unit.name, (0,) * len(BASE_UNITS))
        return cls(unit.name, tuple(int(getattr(base, b)) for b in BASE_UNITS),
                   float(base.factor), float(base.offset))

    def element(self) -> etree._Element:
        """The ``ssc:Unit`` element of an SSD's ``ssd:Units``."""
        node = etree.Element(f"{{{_SSC}}}Unit", name=self.name)
        base = {b: str(e) for b, e in zip(BASE_UNITS, self.exponents, strict=True) if e}
        if self.factor != 1.0:
            base["factor"] = repr(self.factor)
        if self.offset != 0.0:
            base["offset"] = repr(self.offset)
        etree.SubElement(node, f"{{{_SSC}}}BaseUnit", base)
        return node

    def describe(self) -> str:
        """The unit in SI base units, as ``0.001 m``, ``m.s-1`` or ``1``."""
        powers = ".".join(b if e == 1 else f"{b}{e}"
                          for b, e in zip(BASE_UNITS, self.exponents, strict=True) if e) or "1"
        scale = "" if self.factor == 1.0 else f"{self.factor:g} "
        shift = "" if self.offset == 0.0 else f" + {self.offset:g}"
        return f"{scale}{powers}{shift}"


@dataclass(frozen=True)
class UnitConversion:
    """The conversion of a value from the unit ``source`` to the unit ``target``."""

    source: UnitDefinition
    target: UnitDefinition
    relative: bool = False

    def apply(self, value: float) -> float:
        """``value`` (in ``source``) in ``target``."""
        if self.relative:
            return self.source.factor * value / self.target.factor
        return (self.source.factor * value + self.source.offset - self.target.offset) \
            / self.target.factor


def conversion(start: str | None, end: str | None,
               start_units: Mapping[str, UnitDefinition],
               end_units: Mapping[str, UnitDefinition], relative: bool = False,
               ) -> UnitConversion | None:
    """The conversion from the unit ``start`` to the unit ``end``, or None where the value
    passes unchanged (the same unit, units of the same definition, or an end without a unit).

    Parameters
    ----------
    start, end : str or None
        The two ends' unit names.
    start_units, end_units : mapping of str to UnitDefinition
        The definitions each end's unit name is looked up in.
    relative : bool
        A relative quantity (a difference): the offsets do not apply.

    Raises
    ------
    ValueError
        If a unit has no definition, or the two have different base-unit exponents (the
        message names both units; the caller adds the connection).
    """
    if start is None or end is None or start == end:
        return None
    missing = [n for n, table in ((start, start_units), (end, end_units)) if n not in table]
    if missing:
        raise ValueError(f"the unit(s) {', '.join(map(repr, missing))} have no definition, so "
                         f"{start!r} cannot be converted to {end!r}")
    source, target = start_units[start], end_units[end]
    if source.exponents != target.exponents:
        raise ValueError(f"{start!r} ({source.describe()}) cannot be converted to {end!r} "
                         f"({target.describe()})")
    if (source.factor, source.offset) == (target.factor, target.offset) or \
            relative and source.factor == target.factor:
        return None
    return UnitConversion(source, target, relative)
