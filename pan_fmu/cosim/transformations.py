"""The SSP 1.0 transformations of a connection (``ssc:GTransformationChoice``).

* :class:`LinearTransformation`: target = factor * source + offset, for Reals (after any unit
  conversion, SSP 1.0 section 4.5.2.1);
* :class:`BooleanMapping`, :class:`IntegerMapping` (Integers and Enumerations, by value) and
  :class:`EnumerationMapping` (Enumerations, by item name): a table from source to target
  values; a value the table does not name passes unchanged.

Each reads itself from and writes itself to the SSD's ``ssc:`` element (:func:`read_element`,
:meth:`element`); the master applies them (:mod:`pan_fmu.cosim.links`).

Examples
--------
>>> IntegerMapping({1: 2, 2: 1}).table
{1: 2, 2: 1}
>>> LinearTransformation(2.0, 1.0).apply(3.0)
7.0
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from lxml import etree

__all__ = ["BooleanMapping", "EnumerationMapping", "IntegerMapping", "LinearTransformation",
           "Transformation", "read_element"]

SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"


@dataclass(frozen=True)
class LinearTransformation:
    """``target = factor * source + offset`` (SSP's ``ssc:LinearTransformation``)."""

    factor: float = 1.0
    offset: float = 0.0

    signals = ("Real",)
    tag = "LinearTransformation"

    def __post_init__(self) -> None:
        for name in ("factor", "offset"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value):
                raise ValueError(f"LinearTransformation: {name} must be a finite number, "
                                 f"not {value!r}")
            object.__setattr__(self, name, float(value))

    def apply(self, value: float) -> float:
        """The transformed value, computed as libcosim computes it: ``offset + factor * x``."""
        return self.offset + self.factor * value

    def element(self) -> etree._Element:
        """The ``ssc:LinearTransformation`` element."""
        return etree.Element(f"{{{SSC}}}{self.tag}", factor=repr(float(self.factor)),
                             offset=repr(float(self.offset)))


@dataclass(frozen=True, init=False)
class _Mapping:
    """A table of ``(source, target)`` pairs; each source at most once (SSP 1.0 4.5.2.2-4)."""

    entries: tuple

    signals = ()
    tag = ""

    def __init__(self, entries: Mapping | Iterable[tuple] = ()):
        pairs = tuple(entries.items() if isinstance(entries, Mapping) else entries)
        sources = [self._value(s) for s, _ in pairs]
        repeated = sorted({repr(s) for s in sources if sources.count(s) > 1})
        if repeated:
            raise ValueError(f"{self.tag}: the source value(s) {', '.join(repeated)} are mapped "
                             "more than once")
        object.__setattr__(self, "entries",
                           tuple((self._value(s), self._value(t)) for s, t in pairs))

    @staticmethod
    def _value(value):
        return value

    @property
    def table(self) -> dict:
        """The mapping as a dictionary, source to target."""
        return dict(self.entries)

    def element(self) -> etree._Element:
        """The ``ssc:...MappingTransformation`` element with one ``ssc:MapEntry`` per pair."""
        node = etree.Element(f"{{{SSC}}}{self.tag}")
        for source, target in self.entries:
            etree.SubElement(node, f"{{{SSC}}}MapEntry", source=self._literal(source),
                             target=self._literal(target))
        return node

    @staticmethod
    def _literal(value) -> str:
        return str(value)


class BooleanMapping(_Mapping):
    """``ssc:BooleanMappingTransformation``: Boolean to Boolean, by table."""

    signals = ("Boolean",)
    tag = "BooleanMappingTransformation"

    @staticmethod
    def _value(value) -> bool:
        if isinstance(value, str):
            if value.strip() not in ("true", "false", "1", "0"):
                raise ValueError(f"BooleanMappingTransformation: {value!r} is no xs:boolean")
            return value.strip() in ("true", "1")
        if not isinstance(value, bool):
            raise ValueError(f"BooleanMappingTransformation: {value!r} is no Boolean")
        return value

    @staticmethod
    def _literal(value) -> str:
        return "true" if value else "false"


class IntegerMapping(_Mapping):
    """``ssc:IntegerMappingTransformation``: Integer or Enumeration values, by table."""

    signals = ("Integer", "Enumeration")
    tag = "IntegerMappingTransformation"

    @staticmethod
    def _value(value) -> int:
        if isinstance(value, bool) or not isinstance(value, int | str):
            raise ValueError(f"IntegerMappingTransformation: {value!r} is no Integer")
        try:
            return int(value)
        except ValueError:
            raise ValueError(f"IntegerMappingTransformation: {value!r} is no xs:int") from None


class EnumerationMapping(_Mapping):
    """``ssc:EnumerationMappingTransformation``: Enumeration items, by name."""

    signals = ("Enumeration",)
    tag = "EnumerationMappingTransformation"

    @staticmethod
    def _value(value) -> str:
        if not isinstance(value, str):
            raise ValueError(f"EnumerationMappingTransformation: {value!r} is no item name")
        return value


Transformation = LinearTransformation | BooleanMapping | IntegerMapping | EnumerationMapping
_MAPPINGS = {m.tag: m for m in (BooleanMapping, IntegerMapping, EnumerationMapping)}


def read_element(connection: etree._Element) -> Transformation | None:
    """The transformation of an ``ssd:Connection`` element (its ``ssc:`` child), or None.

    Raises
    ------
    ValueError
        For a transformation in another namespace than ``ssc:`` (SSP 1.0 has none), or a
        mapping that maps a source value twice.
    """
    for child in connection:
        if not isinstance(child.tag, str):
            continue
        name = etree.QName(child)
        if name.localname == LinearTransformation.tag or name.localname in _MAPPINGS:
            if name.namespace != SSC:
                raise ValueError(f"{name.localname} must be in the ssc: namespace ({SSC})")
            if name.localname == LinearTransformation.tag:
                return LinearTransformation(float(child.get("factor", 1.0)),
                                            float(child.get("offset", 0.0)))
            return _MAPPINGS[name.localname](
                [(e.get("source"), e.get("target")) for e in child.iterfind(f"{{{SSC}}}MapEntry")])
    return None
