"""Shared by the test FMUs: the parts of a modelDescription PythonFMU does not write.

* ``FEEDTHROUGH`` maps an output name to the inputs it depends on directly; every other output
  depends on no input directly. (PythonFMU writes ``<Unknown index=.../>`` without
  ``dependencies``, which FMI 2.0 reads as "depends on every input".)
* ``UNITS`` maps a Real variable to its unit, ``UNIT_DEFINITIONS`` a unit to its
  ``BaseUnit`` attributes (written as ``UnitDefinitions``).
* ``ENUMERATIONS`` maps an Integer variable to an enumeration type's name, ``ENUMERATION_TYPES``
  a type's name to its ``(item, value)`` pairs: the variable becomes an ``Enumeration`` of that
  ``declaredType`` (PythonFMU gets and sets it as an Integer, as FMI 2.0 does).
"""

from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Slave


class DeclaredSlave(Fmi2Slave):
    """An Fmi2Slave whose modelDescription lists each output's direct dependencies, its units
    and its enumerations."""

    FEEDTHROUGH: dict[str, tuple[str, ...]] = {}
    UNITS: dict[str, str] = {}
    UNIT_DEFINITIONS: dict[str, dict[str, str]] = {}
    ENUMERATIONS: dict[str, str] = {}
    ENUMERATION_TYPES: dict[str, tuple[tuple[str, int], ...]] = {}

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        index = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
        outputs = [v for v in self.vars.values() if v.causality == Fmi2Causality.output]
        for unknown, variable in zip(root.iter("Unknown"), outputs, strict=True):
            inputs = self.FEEDTHROUGH.get(variable.name, ())
            unknown.set("dependencies", " ".join(str(index[n]) for n in inputs))
        for node in root.find("ModelVariables"):
            name = node.get("name")
            if name in self.UNITS:
                node[0].set("unit", self.UNITS[name])
            if name in self.ENUMERATIONS:
                node[0].tag = "Enumeration"
                node[0].set("declaredType", self.ENUMERATIONS[name])
        position = list(root).index(root.find("CoSimulation")) + 1
        if self.ENUMERATION_TYPES:
            types = Element("TypeDefinitions")
            for name, items in self.ENUMERATION_TYPES.items():
                enumeration = SubElement(SubElement(types, "SimpleType", name=name),
                                         "Enumeration")
                for item, value in items:
                    SubElement(enumeration, "Item", name=item, value=str(value))
            root.insert(position, types)
        if self.UNIT_DEFINITIONS:
            units = Element("UnitDefinitions")
            for name, base in self.UNIT_DEFINITIONS.items():
                SubElement(SubElement(units, "Unit", name=name), "BaseUnit", base)
            root.insert(position, units)
        return root
