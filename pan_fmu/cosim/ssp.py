"""Writing a :class:`~pan_fmu.cosim.system.System` as SSP 1.0: the SSD and the ``.ssp`` archive.

The document is shaped so that both readers accept it: FMPy's (it validates against the SSP 1.0
schema and reads inline ``ssd:ParameterValues/ssv:ParameterSet``) and libcosim's (a Boost
property tree that matches the literal prefixes ``ssd:``, ``ssc:``, ``ssv:`` and ``osp:``, wants
every connector typed by an ``ssc:Real``-like child, and takes the step size of its fixed-step
algorithm from the ``com.opensimulationplatform`` annotation of ``ssd:DefaultExperiment``).
Connector and parameter types come from each FMU's modelDescription; reals are written with
``repr`` so that every value reads back bit for bit.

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
from lxml import etree

from pan_fmu.cosim.system import OSP_ANNOTATION, OSP_NAMESPACE, ParameterValue, System
from pan_fmu.fmi.members import write_file, write_member

_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": OSP_NAMESPACE,
}
_CONNECTOR_TYPES = ("Real", "Integer", "Boolean", "String")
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
        If a parameter or connection names a variable the FMU does not have.
    """
    root = etree.Element(_q("ssd:SystemStructureDescription"), nsmap=_NS,
                         version="1.0", name=system.name)
    xml_system = _sub(root, "ssd:System", name=system.name)
    elements = _sub(xml_system, "ssd:Elements")
    variables = {}
    for component in system.components:
        variables[component.name] = _write_component(elements, component)
    if system.connections:
        connections = _sub(xml_system, "ssd:Connections")
        for c in system.connections:
            for end, name in ((c.start_component, c.start_variable),
                              (c.end_component, c.end_variable)):
                if name not in variables[end]:
                    raise ValueError(f"connections: '{c}': {end!r} has no variable {name!r}")
            _sub(connections, "ssd:Connection", startElement=c.start_component,
                 startConnector=c.start_variable, endElement=c.end_component,
                 endConnector=c.end_variable)
    _write_experiment(root, system)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _write_component(elements: etree._Element, component) -> dict[str, str]:
    """Write one ``ssd:Component``; return the FMU's variable types by name."""
    description = read_model_description(str(component.source), validate=False)
    types = {v.name: v.type for v in description.modelVariables}
    element = _sub(elements, "ssd:Component", name=component.name,
                   type="application/x-fmu-sharedlibrary", source=resource_name(component.name))
    connectors = _sub(element, "ssd:Connectors")
    for v in description.modelVariables:
        if v.causality in ("input", "output") and v.type in _CONNECTOR_TYPES:
            connector = _sub(connectors, "ssd:Connector", name=v.name, kind=v.causality)
            _sub(connector, f"ssc:{v.type}")
    if component.parameters:
        binding = _sub(_sub(element, "ssd:ParameterBindings"), "ssd:ParameterBinding")
        values = _sub(binding, "ssd:ParameterValues")
        parameter_set = _sub(values, "ssv:ParameterSet", version="1.0", name=PARAMETER_SET)
        parameters = _sub(parameter_set, "ssv:Parameters")
        for name, value in component.parameters.items():
            if name not in types:
                raise ValueError(
                    f"parameters: component {component.name!r} ({component.source.name}) "
                    f"has no variable {name!r}"
                )
            parameter = _sub(parameters, "ssv:Parameter", name=name)
            _sub(parameter, f"ssv:{types[name]}", value=_literal(types[name], value))
    return types


def _literal(kind: str, value: ParameterValue) -> str:
    if kind == "Real":
        return repr(float(value))
    if kind == "Boolean":
        return "true" if value else "false"
    if kind in ("Integer", "Enumeration"):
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
