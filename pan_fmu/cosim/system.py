"""The structure of a co-simulated system, built in Python or resolved from an SSP archive.

A :class:`System` names its components (each an FMU file and the parameter values to give it),
the connections from outputs to inputs (each with an optional SSP transformation), the unit
definitions of its connectors and the default experiment. :func:`read_ssp` resolves it from an
``.ssp`` archive with FMPy's own reader (:func:`fmpy.ssp.ssd.read_ssd`); FMPy's
``get_connections`` fails on an input left unconnected, so the connections are taken from the
parsed ``System`` directly. What FMPy's reader drops or misreads is read here from the same
document with FMPy's namespace table: ``DefaultExperiment`` (its two times and the OSP step
size annotation ``osp:FixedStepAlgorithm baseStepSize``, the one libcosim reads), the
connections' ``ssc:`` transformations and ``suppressUnitConversion`` (FMPy looks for an
``ssd:LinearTransformation``, which the schema does not allow), and the connectors' units.

Parameter values are applied as SSP 1.0 section 5.3.1 orders them: each component's
``ParameterBinding`` elements in document order, then the system's, whose names are
``component.variable`` (a binding's ``prefix`` is put before every name of its set): a later
binding overrides an earlier one, the system's override the components'. A Real given in a unit
(``ssv:Real/@unit``) other than its variable's is converted through the SSD's and the FMU's
unit definitions, or refused.
"""

from __future__ import annotations

import math
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from fmpy.ssp.ssd import Component as SsdComponent
from fmpy.ssp.ssd import ns as SSP_NAMESPACES
from fmpy.ssp.ssd import read_ssd
from lxml import etree

from pan_fmu.cosim.transformations import Transformation, read_element
from pan_fmu.cosim.unit_conversion import UnitDefinition, conversion

#: namespace of the OSP annotations libcosim reads (step size of its fixed-step algorithm)
OSP_NAMESPACE = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OSP_ANNOTATION = "com.opensimulationplatform"

ParameterValue = float | int | bool | str


@dataclass(frozen=True)
class Component:
    """One FMU of the system.

    Parameters
    ----------
    name : str
        Instance name, unique in the system (``plant``, ``allocator``...).
    source : Path
        The ``.fmu`` file, or the folder of an unpacked FMU (its ``modelDescription.xml`` at the
        top), which :func:`~pan_fmu.cosim.simulate` uses in place, as FMPy's
        ``simulate_fmu`` does: a caller that runs one system many times unpacks it once.
    parameters : mapping of str to float, int, bool or str
        Start values given to the FMU before initialisation, by variable name.
    connector_units : mapping of str to str
        Units of some of its connectors (an SSD connector's ``ssc:Real/@unit``), which must be
        defined in the system's ``units``; a connector not named here has its variable's unit.
    """

    name: str
    source: Path
    parameters: Mapping[str, ParameterValue] = field(default_factory=dict)
    connector_units: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """A link from ``start_component.start_variable`` (output) to ``end_component.end_variable``.

    Parameters
    ----------
    start_component, start_variable : str
        The output that provides the value.
    end_component, end_variable : str
        The input that receives it.
    transformation : LinearTransformation, BooleanMapping, IntegerMapping or EnumerationMapping
        Applied to every value on its way (:mod:`pan_fmu.cosim.transformations`); None: none.
    suppress_unit_conversion : bool
        SSP's ``suppressUnitConversion``: the value is not converted between the two ends'
        units (nor are they checked).
    """

    start_component: str
    start_variable: str
    end_component: str
    end_variable: str
    transformation: Transformation | None = None
    suppress_unit_conversion: bool = False

    def __str__(self) -> str:
        return (
            f"{self.start_component}.{self.start_variable} -> "
            f"{self.end_component}.{self.end_variable}"
        )


@dataclass(frozen=True)
class System:
    """A system of FMUs with its default experiment.

    Parameters
    ----------
    name : str
        Name of the system.
    components : tuple of Component
        The FMUs, in the order used to break ties when ordering a Gauss-Seidel sweep.
    connections : tuple of Connection
        Output-to-input links; an input may be left unconnected, never connected twice.
    start_time, stop_time, step_size : float or None
        The default experiment (s); ``None`` when not given.
    units : tuple of UnitDefinition
        Definitions of the units its components' ``connector_units`` name (an SSD's
        ``ssd:Units``).

    Examples
    --------
    >>> system = System("demo", (Component("a", Path("a.fmu")), Component("b", Path("b.fmu"))),
    ...                 (Connection("a", "y", "b", "u"),), stop_time=1.0, step_size=0.1)
    >>> [str(c) for c in system.connections]
    ['a.y -> b.u']
    """

    name: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...] = ()
    start_time: float = 0.0
    stop_time: float | None = None
    step_size: float | None = None
    units: tuple[UnitDefinition, ...] = ()

    def __post_init__(self) -> None:
        if not self.components:
            raise ValueError("components: a system needs at least one component")
        for c in self.components:
            if not isinstance(c.name, str) or not c.name or any(ch in c.name for ch in "./\\"):
                raise ValueError(f"components: name {c.name!r} must be a non-empty text without "
                                 "'.', '/' or '\\' (results name columns 'component.variable')")
        if isinstance(self.start_time, bool) or not isinstance(self.start_time, int | float) \
                or not math.isfinite(self.start_time):
            raise ValueError(f"start_time must be a finite number (s), not {self.start_time!r}")
        names = [c.name for c in self.components]
        duplicated = sorted({n for n in names if names.count(n) > 1})
        if duplicated:
            raise ValueError(f"components: duplicated component name(s) {duplicated}")
        targets = [(c.end_component, c.end_variable) for c in self.connections]
        for connection in self.connections:
            for end in (connection.start_component, connection.end_component):
                if end not in names:
                    raise ValueError(
                        f"connections: '{connection}' names the unknown component {end!r}"
                    )
            if targets.count((connection.end_component, connection.end_variable)) > 1:
                raise ValueError(f"connections: input of '{connection}' is connected twice")
        defined = {u.name for u in self.units}
        for c in self.components:
            for connector, unit in c.connector_units.items():
                if unit not in defined:
                    raise ValueError(f"components: connector '{c.name}.{connector}' has the unit "
                                     f"{unit!r}, which the system's units do not define")

    def with_parameters(self, values: Mapping[str, Mapping[str, object]]) -> System:
        """This system with some components' parameter values set: component -> name -> value.

        Examples
        --------
        >>> system = System("demo", (Component("a", Path("a.fmu"), {"k": 1.0}),))
        >>> system.with_parameters({"a": {"k": 2.0}}).component("a").parameters
        {'k': 2.0}
        """
        components = tuple(replace(c, parameters={**c.parameters, **values.get(c.name, {})})
                           for c in self.components)
        return replace(self, components=components)

    def component(self, name: str) -> Component:
        """Return the component called ``name`` (``KeyError`` naming it if there is none)."""
        for component in self.components:
            if component.name == name:
                return component
        raise KeyError(f"no component named {name!r} in system {self.name!r}")


def read_ssp(ssp: str | Path, folder: str | Path) -> System:
    """Resolve the system of an SSP archive whose members are extracted in ``folder``.

    Parameters
    ----------
    ssp : str or Path
        The ``.ssp`` archive (read by :func:`fmpy.ssp.ssd.read_ssd`).
    folder : str or Path
        Where the archive is extracted (see :func:`pan_fmu.cosim.archive.unpacked`): the
        components' sources are resolved relative to it.

    Returns
    -------
    System
        Components with their parameter values (the components' and the system's bindings,
        module doc), connections with their transformations, unit definitions, default
        experiment.

    Raises
    ------
    ValueError
        If the SSD is invalid, names a component's source outside the archive or a missing
        one, a connection names an unknown component or connector, a parameter of the system
        names no component, or it holds what the master does not run (sub-systems, signal
        dictionaries, parameter mappings).
    """
    try:
        ssd = read_ssd(str(ssp))
    except (KeyError, OSError, zipfile.BadZipFile, etree.XMLSyntaxError) as error:
        raise ValueError(f"ssp {str(ssp)!r}: cannot read SystemStructure.ssd ({error})") from error
    except Exception as error:  # FMPy raises a bare Exception when validation fails
        raise ValueError(f"ssp {str(ssp)!r}: {error}") from error
    folder = Path(folder).resolve()
    where = f"ssp {str(ssp)!r}"
    elements = [e for e in ssd.system.elements if isinstance(e, SsdComponent)]
    others = [e.name for e in ssd.system.elements if not isinstance(e, SsdComponent)]
    if others:
        raise ValueError(f"{where}: only FMU components are supported, not {others}")
    root = _document(ssp)
    system_node = root.find("ssd:System", namespaces=SSP_NAMESPACES)
    parameters = _system_parameters(ssd.system, [e.name for e in elements], where)
    units = tuple(UnitDefinition.read(u) for u in ssd.units)
    components = tuple(_component(e, _element_node(system_node, e.name), folder, where,
                                  parameters.get(e.name, {}), {u.name: u for u in units})
                       for e in elements)
    connectors = {(e.name, c.name) for e in elements for c in e.connectors}
    nodes = system_node.findall("ssd:Connections/ssd:Connection", namespaces=SSP_NAMESPACES)
    connections = tuple(_connection(node, connectors, where) for node in nodes)
    start, stop, step = _default_experiment(root)
    return System(ssd.name or ssd.system.name, components, connections, start, stop, step,
                  units)


def _document(ssp: str | Path) -> etree._Element:
    with zipfile.ZipFile(ssp) as zf, zf.open("SystemStructure.ssd") as xml:
        return etree.parse(xml).getroot()


def _element_node(system: etree._Element, name: str) -> etree._Element:
    """The ``ssd:Component`` element called ``name``."""
    for node in system.iterfind("ssd:Elements/ssd:Component", namespaces=SSP_NAMESPACES):
        if node.get("name") == name:
            return node
    raise ValueError(f"no component {name!r}")  # FMPy's reader listed it: cannot happen


def _binding_values(element, where: str) -> list[tuple[str, ParameterValue, str | None]]:
    """``(name, value, unit)`` of every parameter of the element's bindings, in document order,
    each name behind its binding's ``prefix``; ``where`` names the element for the errors."""
    values = []
    for binding in element.parameterBindings:
        if binding.parameterMapping:
            raise ValueError(f"{where}: parameter mappings (ssd:ParameterMapping) are not "
                             "supported")
        for parameter_set in binding.parameterValues:
            for p in parameter_set.parameters:
                name = (binding.prefix or "") + p.name
                try:
                    values.append((name, parameter_value(p.type, p.value), p.unit))
                except (ValueError, TypeError):
                    raise ValueError(f"{where}: parameter {name!r}: {p.value!r} is no "
                                     f"{p.type} value") from None
    return values


def _system_parameters(system, names: list[str], where: str) -> dict[str, dict]:
    """The system's parameter values and units, by component: a name ``component.variable``."""
    parameters: dict[str, dict] = {}
    for name, value, unit in _binding_values(system, f"{where}: system {system.name!r}"):
        component, dot, variable = name.partition(".")
        if not dot or component not in names:
            raise ValueError(f"{where}: parameter {name!r} of the system names no component "
                             f"(its names are 'component.variable', components {names})")
        parameters.setdefault(component, {})[variable] = value, unit
    return parameters


def _component(element: SsdComponent, node: etree._Element, folder: Path, where: str,
               overrides: Mapping[str, tuple], units: Mapping[str, UnitDefinition]) -> Component:
    source = (folder / (element.source or "")).resolve()
    if not source.is_relative_to(folder):
        raise ValueError(f"{where}: component {element.name!r} has a source outside it")
    if not source.is_file():
        raise ValueError(
            f"{where}: component {element.name!r} has the missing source {element.source!r}")
    where = f"{where}: component {element.name!r}"
    parameters = {name: (value, unit) for name, value, unit in _binding_values(element, where)}
    parameters.update(overrides)
    connector_units = {
        c.get("name"): c.find("ssc:Real", namespaces=SSP_NAMESPACES).get("unit")
        for c in node.iterfind("ssd:Connectors/ssd:Connector", namespaces=SSP_NAMESPACES)
        if c.find("ssc:Real[@unit]", namespaces=SSP_NAMESPACES) is not None}
    return Component(element.name, source, _in_variable_units(parameters, source, units, where),
                     connector_units)


def _in_variable_units(parameters: Mapping[str, tuple], source: Path,
                       units: Mapping[str, UnitDefinition], where: str) -> dict:
    """The parameter values, each given in a unit converted to its variable's unit (through
    the SSD's and the FMU's unit definitions; SSP 1.0 section 6.3.1)."""
    with_units = {n: u for n, (_, u) in parameters.items() if u is not None}
    values = {n: value for n, (value, _) in parameters.items()}
    if not with_units:
        return values
    from fmpy import read_model_description

    description = read_model_description(str(source), validate=False)
    variables = {v.name: v for v in description.modelVariables}
    fmu_units = {u.name: UnitDefinition.read(u) for u in description.unitDefinitions}
    for name, unit in with_units.items():
        v = variables.get(name)
        target = v and (v.unit or (v.declaredType.unit if v.declaredType else None))
        try:
            change = conversion(unit, target, units, {**units, **fmu_units},
                                bool(v and v.relativeQuantity))
        except ValueError as error:
            raise ValueError(f"{where}: parameter {name!r} in {unit!r}: {error}") from None
        if change is not None:
            values[name] = change.apply(values[name])
    return values


def _connection(node: etree._Element, connectors: set[tuple[str, str]],
                where: str) -> Connection:
    ends = (node.get("startElement"), node.get("startConnector"), node.get("endElement"),
            node.get("endConnector"))
    label = f"{ends[0]}.{ends[1]} -> {ends[2]}.{ends[3]}"
    for end in (ends[:2], ends[2:]):
        if end not in connectors:
            raise ValueError(
                f"{where}: connection '{label}' names {'.'.join(map(str, end))!r}, which is "
                "no connector of a component of the system")
    try:
        transformation = read_element(node)
    except ValueError as error:
        raise ValueError(f"{where}: connection '{label}': {error}") from None
    suppress = node.get("suppressUnitConversion", "false").strip() in ("true", "1")
    return Connection(*ends, transformation=transformation, suppress_unit_conversion=suppress)


def parameter_value(kind: str, text: str) -> ParameterValue:
    """Convert an SSV literal to the Python value of its type (an Enumeration's is the name of
    its item, SSP 1.0 section 6.3.1; the FMU's items give its value)."""
    if kind == "Real":
        return float(text)
    if kind == "Integer":
        return int(text)
    if kind == "Boolean":
        return text.strip().lower() in ("true", "1")
    return text


def _default_experiment(root: etree._Element) -> tuple[float, float | None, float | None]:
    """Start time, stop time and OSP base step size of the SSD (FMPy's reader drops them)."""
    namespaces = {**SSP_NAMESPACES, "osp": OSP_NAMESPACE}
    experiment = root.find("ssd:DefaultExperiment", namespaces=namespaces)
    if experiment is None:
        return 0.0, None, None
    start = float(experiment.get("startTime", 0.0))
    stop = experiment.get("stopTime")
    steps = experiment.xpath(
        f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']"
        "/osp:Algorithm/osp:FixedStepAlgorithm/@baseStepSize",
        namespaces=namespaces,
    )
    return start, None if stop is None else float(stop), float(steps[0]) if steps else None
