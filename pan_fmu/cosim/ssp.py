"""Writing a :class:`~pan_fmu.cosim.system.System` as SSP 1.0: the SSD and the ``.ssp`` archive.

The document is shaped so that both readers accept it: FMPy's (it validates against the SSP 1.0
schema and reads inline ``ssd:ParameterValues/ssv:ParameterSet``) and libcosim's (a Boost
property tree that matches the literal prefixes ``ssd:``, ``ssc:``, ``ssv:`` and ``osp:``, wants
every connector typed by an ``ssc:Real``-like child, and takes the step size of its fixed-step
algorithm from the ``com.opensimulationplatform`` annotation of ``ssd:DefaultExperiment``).
Connector and parameter types come from each FMU's modelDescription (an FMI 3.0 ``Float64`` is
written as an ``ssc:Real``, its integer types as ``ssc:Integer``); reals are written with
``repr`` so that every value reads back bit for bit. An Enumeration connector is typed by its
enumeration, defined in the SSD's ``ssd:Enumerations``, and written only where a connection
ends on it (libcosim aborts on any Enumeration connector, so an archive without Enumeration
connections stays one it runs); an SSV Enumeration parameter names its item.

What is packed is checked as the master checks it (:mod:`pan_fmu.cosim.variables`): every
connection from an output to an input of types, units and transformation it runs, every
parameter a settable variable of a value of its type; and the document is validated against the
SSP 1.0 schema before it is written.

Parameter values sit inline in each component's ``ssd:ParameterBindings``, one
``ssv:ParameterSet`` per component, and every component's set carries the same name,
:data:`PARAMETER_SET`. FMPy's reader, libcosim and our master apply each component's inline set
whatever its name. Ecos (``ecospy``) instead gathers the sets of all components by name and
applies only the one named on its command line (``ecos simulate ... --parameterSet defaults``)
or in ``ecos_simulation_init``: with a name per component it would set the parameters of one
component only, and the others would run on the start values of their modelDescription (printed
to 16 significant digits, not always the scenario's float; the scalar loop then diverges). One
name shared by all components makes ``--parameterSet defaults`` give every component its values.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.ssp.ssd import validate_tree
from lxml import etree

from pan_fmu.cosim import variables
from pan_fmu.cosim.kinds import Kind
from pan_fmu.cosim.system import OSP_ANNOTATION, OSP_NAMESPACE, System
from pan_fmu.fmi.members import write_file, write_member

_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": OSP_NAMESPACE,
}
#: name of every component's parameter set (the one to name to Ecos: ``--parameterSet defaults``)
PARAMETER_SET = "defaults"


def _q(tag: str) -> str:
    prefix, name = tag.split(":")
    return f"{{{_NS[prefix]}}}{name}"


def _sub(parent: etree._Element, tag: str, **attributes: str) -> etree._Element:
    return etree.SubElement(parent, _q(tag), attributes)


def resource_name(component_name: str) -> str:
    """Path of a component's FMU inside the archive: ``resources/<name>.fmu``."""
    return f"resources/{component_name}.fmu"


def ssd_document(system: System) -> bytes:
    """Return the ``SystemStructure.ssd`` of ``system`` (UTF-8 XML).

    Parameters
    ----------
    system : System
        Its components' sources must be readable FMUs; each is referred to as
        :func:`resource_name` of the component.

    Returns
    -------
    bytes
        The document, accepted by :func:`fmpy.ssp.ssd.read_ssd` and by libcosim.

    Raises
    ------
    ValueError
        If a parameter or connection names a variable the FMU does not have, a connection is
        one the master does not run (from an output to an input, types, units,
        transformation), a parameter cannot be set or has a value of another type, or the
        document does not validate against the SSP 1.0 schema.
    """
    descriptions = {c.name: _description(c) for c in system.components}
    links = variables.plan_links(system, descriptions)
    root = etree.Element(_q("ssd:SystemStructureDescription"), nsmap=_NS,
                         version="1.0", name=system.name)
    xml_system = _sub(root, "ssd:System", name=system.name)
    elements = _sub(xml_system, "ssd:Elements")
    enumerations: dict[str, tuple] = {}
    connected = {(c.start_component, c.start_variable) for c in system.connections} | {
        (c.end_component, c.end_variable) for c in system.connections}
    for component in system.components:
        _write_component(elements, component, descriptions[component.name], connected,
                         enumerations)
    if system.connections:
        connections = _sub(xml_system, "ssd:Connections")
        for link in links:
            c = link.connection
            node = _sub(connections, "ssd:Connection", startElement=c.start_component,
                        startConnector=c.start_variable, endElement=c.end_component,
                        endConnector=c.end_variable)
            if c.suppress_unit_conversion:
                node.set("suppressUnitConversion", "true")
            if c.transformation is not None:
                node.append(c.transformation.element())
    if enumerations:
        table = _sub(root, "ssd:Enumerations")
        for name, items in enumerations.items():
            enumeration = _sub(table, "ssc:Enumeration", name=name)
            for item, value in items:
                _sub(enumeration, "ssc:Item", name=item, value=str(value))
    if system.units:
        units = _sub(root, "ssd:Units")
        for unit in system.units:
            units.append(unit.element())
    _write_experiment(root, system)
    try:
        validate_tree(root, "SystemStructureDescription.xsd")
    except Exception as error:  # FMPy raises a bare Exception naming the schema's complaints
        raise ValueError(f"system {system.name!r}: the SSD written does not validate: "
                         f"{error}") from None
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _description(component):
    try:
        return read_model_description(str(component.source), validate=False)
    except Exception as error:  # a missing file, no ZIP, a malformed description
        raise ValueError(f"component {component.name!r}: {component.source} is no readable "
                         f"FMU ({error})") from error


def _write_component(elements: etree._Element, component, description,
                     connected: set[tuple[str, str]], enumerations: dict[str, tuple]) -> None:
    """Write one ``ssd:Component`` with its connectors and parameter values."""
    element = _sub(elements, "ssd:Component", name=component.name,
                   type="application/x-fmu-sharedlibrary", source=resource_name(component.name))
    connectors = _sub(element, "ssd:Connectors")
    for v in description.modelVariables:
        if v.causality not in ("input", "output") or not variables.carried(description, v):
            continue
        kind = variables.kind(description, component.name, v.name, "connectors")
        if kind.signal == "Enumeration" and (component.name, v.name) not in connected:
            continue
        connector = _sub(connectors, "ssd:Connector", name=v.name, kind=v.causality)
        typed = _sub(connector, f"ssc:{kind.signal}")
        if kind.signal == "Enumeration":
            typed.set("name", _enumeration(component.name, v, enumerations))
        if v.name in component.connector_units:
            typed.set("unit", component.connector_units[v.name])
    checked = variables.check_parameters(component, description)
    if checked:
        binding = _sub(_sub(element, "ssd:ParameterBindings"), "ssd:ParameterBinding")
        values = _sub(binding, "ssd:ParameterValues")
        parameter_set = _sub(values, "ssv:ParameterSet", version="1.0", name=PARAMETER_SET)
        parameters = _sub(parameter_set, "ssv:Parameters")
        for name, (kind, value) in checked.items():
            v = variables.variable(description, component.name, name, "parameters")
            parameter = _sub(parameters, "ssv:Parameter", name=name)
            _sub(parameter, f"ssv:{kind.signal}",
                 value=_literal(f"parameters: component {component.name!r}: {name}", kind,
                                value, variables.items(v)))


def _enumeration(component: str, v, enumerations: dict[str, tuple]) -> str:
    """The SSD name of ``v``'s enumeration type, added to ``enumerations``: its own name, or
    ``component.name`` where another FMU has a type of that name with other items."""
    items = tuple(sorted(variables.items(v).items(), key=lambda item: item[1]))
    name = v.declaredType.name
    if enumerations.get(name, items) != items:
        name = f"{component}.{name}"
    enumerations[name] = items
    return name


def _literal(name: str, kind: Kind, value, items) -> str:
    if kind.signal == "Real":
        return repr(float(value))
    if kind.signal == "Boolean":
        return "true" if value else "false"
    if kind.signal == "Enumeration":  # SSP 1.0 section 6.3.1: the item's name
        names = [item for item, number in items.items() if number == value]
        if not names:
            raise ValueError(f"{name}: {value} is no item of its enumeration ({items})")
        return names[0]
    if kind.signal == "Integer":
        if not -(2**31) <= value < 2**31:
            raise ValueError(f"{name}: {value} does not fit SSP 1.0's 32-bit ssv:Integer")
        return str(int(value))
    return str(value)


def _write_experiment(root: etree._Element, system: System) -> None:
    attributes = {"startTime": repr(float(system.start_time))}
    if system.stop_time is not None:
        attributes["stopTime"] = repr(float(system.stop_time))
    experiment = _sub(root, "ssd:DefaultExperiment", **attributes)
    if system.step_size is not None:
        annotation = _sub(_sub(experiment, "ssd:Annotations"), "ssc:Annotation",
                          type=OSP_ANNOTATION)
        algorithm = _sub(annotation, "osp:Algorithm")
        _sub(algorithm, "osp:FixedStepAlgorithm", baseStepSize=repr(float(system.step_size)))


def pack_ssp(system: System, path: str | Path) -> Path:
    """Write ``system`` as an SSP archive: ``SystemStructure.ssd`` and ``resources/*.fmu``.

    Parameters
    ----------
    system : System
        The system; its components' sources are copied into the archive.
    path : str or Path
        The ``.ssp`` file to write (its folder is created if missing).

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> from pan_fmu.cosim import read_ssp, simulate                     # doctest: +SKIP
    >>> pack_ssp(system, "build/scalar.ssp")                             # doctest: +SKIP
    PosixPath('build/scalar.ssp')
    """
    path = Path(path)
    document = ssd_document(system)
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:  # every member readable by all
        write_member(zf, "SystemStructure.ssd", document)
        for component in system.components:  # an FMU is a ZIP archive already: stored as it is,
            # no second layer of deflate to inflate when unpacked, for a larger archive
            write_file(zf, component.source, resource_name(component.name),
                       compress_type=zipfile.ZIP_STORED)
    return path
