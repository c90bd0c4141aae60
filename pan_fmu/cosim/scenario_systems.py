"""The paper's two scenarios as co-simulation systems, and their SSP archives.

:func:`scenario_system` wires the four FMUs of a scenario (SSP component names ``plant``,
``observer``, ``controller``, ``allocator``, in the Gauss-Seidel order of the timing convention,
docs/closed-loop.md) as :attr:`pan_fmu.scenarios.ScalarScenario.connections` says, element by
element (``allocator.u[2] -> plant.u[2]``; an output named by one of its elements is that element,
the vessel's ``plant.eta[3] -> allocator.psi``). Every parameter of every FMU is written into the
system with its value: the value the FMU's slave (``models/``) takes from the defaults of
:mod:`pan_fmu.scenarios` (:func:`slave_parameters`; ``tests/test_cosim_scenarios.py`` checks
them against the scenario dataclasses). The allocator's ``measurement_delay`` is its FMU's
default, 0: the FMU finds the delay from the data, so the archive runs under either master
algorithm; for a chosen algorithm it is fixed at the delay of that algorithm in the paper's loop
(:data:`pan_fmu.adaptation.adaptive.MEASUREMENT_DELAY`), as the in-process loop sets it. The
default experiment is the scenario's stop time and communication step.

:func:`pack_scenarios` writes ``build/scalar.ssp`` and ``build/vessel.ssp`` (the delay found
by the allocator: the archives run under Jacobi and Gauss-Seidel alike).
"""

from __future__ import annotations

import re
import types
import zipfile
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from pan_fmu.adaptation.adaptive import MEASUREMENT_DELAY
from pan_fmu.cosim.ssp import pack_ssp
from pan_fmu.cosim.system import Component, Connection, ParameterValue, System
from pan_fmu.fmi.slave import element_names
from pan_fmu.scenarios import ORDER, SCENARIOS

#: scenario -> SSP component name -> FMU model name (``build/fmus/<name>.fmu``)
FMU_NAMES: dict[str, dict[str, str]] = {
    "scalar": {"plant": "ScalarPlant", "observer": "ScalarObserver",
               "controller": "ScalarController", "allocator": "Allocator_n1m3"},
    "vessel": {"plant": "SupplyVessel", "observer": "VesselObserver",
               "controller": "DPController", "allocator": "Allocator_n3m6"},
}

_ELEMENT = re.compile(r"^(?P<base>[^\[]+)(?P<index>\[.*\])?$")


def slave_parameters(fmu: str | Path) -> dict[str, ParameterValue]:
    """Every parameter of a pan-fmu FMU with the exact value its slave gives it.

    The slave class (the modelDescription's ``modelName``) is instantiated from the FMU's own
    slave script (``resources/slavemodule.txt`` names it) with this ``pan_fmu``, as PythonFMU
    does at build time; its parameters are the scenario defaults. (The modelDescription's start
    values are those values printed to 16 significant digits by PythonFMU, not always the same
    float.)

    Raises
    ------
    ValueError
        If the script is missing or, with this ``pan_fmu``, declares other parameters than the
        FMU (a stale build).
    """
    description = read_model_description(str(fmu), validate=False)
    with zipfile.ZipFile(fmu) as zf:
        module_name = zf.read("resources/slavemodule.txt").decode("utf-8").strip()
        try:
            source = zf.read(f"resources/{module_name}.py").decode("utf-8")
        except KeyError:
            raise ValueError(f"fmu {fmu}: its slave script {module_name}.py is missing") from None
    module = types.ModuleType(module_name)
    exec(compile(source, f"{fmu}/resources/{module_name}.py", "exec"), module.__dict__)
    slave = getattr(module, description.modelName)(instance_name="ssp")
    values = {element: np.asarray(value)[index].item()
              for name, value in slave.parameters().items()
              for element, index in element_names(name, np.shape(value))}
    declared = [v.name for v in description.modelVariables if v.causality == "parameter"]
    if sorted(values) != sorted(declared):
        raise ValueError(f"fmu {fmu}: its parameters differ from those of this pan_fmu: "
                         "rebuild it")
    return {name: values[name] for name in declared}


def _elements(fmu: Path, causality: str) -> dict[str, list[str]]:
    """Base name -> structured element names (``u`` -> ``u[1]``, ``u[2]``...) of a causality."""
    out: dict[str, list[str]] = {}
    for v in read_model_description(str(fmu), validate=False).modelVariables:
        if v.causality == causality:
            out.setdefault(_ELEMENT.match(v.name)["base"], []).append(v.name)
    return out


def _element_names(fmu: Path, output: str) -> list[str]:
    """The structured element names of an output named by its base (``eta``: ``eta[1]``..) or
    by one of its elements (``eta[3]``)."""
    if _ELEMENT.match(output)["index"]:
        return [output]
    return _elements(fmu, "output")[output]


def scenario_system(name: str, fmu_dir: str | Path, algorithm: str | None = None) -> System:
    """The system of scenario ``name`` over the FMUs in ``fmu_dir``.

    Parameters
    ----------
    name : {"scalar", "vessel"}
        The scenario of :data:`pan_fmu.scenarios.SCENARIOS`.
    fmu_dir : str or Path
        Folder with the FMUs of :data:`FMU_NAMES` (``build/fmus``).
    algorithm : {"gauss-seidel", "jacobi"}, optional
        Master algorithm the allocator's ``measurement_delay`` is fixed for; by default the
        allocator finds it (``measurement_delay`` 0).

    Returns
    -------
    System
        Components in :data:`pan_fmu.scenarios.ORDER`, every parameter given, connections
        element by element, default experiment of the scenario.

    Raises
    ------
    ValueError
        For an unknown scenario or algorithm, a missing FMU, or a connection whose two ends
        have different sizes.

    Examples
    --------
    >>> system = scenario_system("scalar", "build/fmus")              # doctest: +SKIP
    >>> str(system.connections[0])                                     # doctest: +SKIP
    'allocator.u[1] -> plant.u[1]'
    """
    if name not in SCENARIOS:
        raise ValueError(f"scenario must be one of {sorted(SCENARIOS)}, not {name!r}")
    if algorithm is not None and algorithm not in MEASUREMENT_DELAY:
        raise ValueError(f"algorithm must be one of {sorted(MEASUREMENT_DELAY)}, not {algorithm!r}")
    scenario = SCENARIOS[name]()
    sources = {c: Path(fmu_dir) / f"{FMU_NAMES[name][c]}.fmu" for c in ORDER}
    for component, source in sources.items():
        if not source.is_file():
            raise ValueError(f"fmu_dir: the {component} FMU {source} is missing (pan-fmu build)")
    components = []
    for component in ORDER:
        parameters = slave_parameters(sources[component])
        if component == "allocator" and algorithm is not None:
            parameters["measurement_delay"] = MEASUREMENT_DELAY[algorithm]
        components.append(Component(component, sources[component], parameters))
    connections = []
    for (target, variable), (source, output) in scenario.connections.items():
        ends = _elements(sources[target], "input")[variable]
        starts = _element_names(sources[source], output)
        if len(ends) != len(starts):
            raise ValueError(f"{source}.{output} has {len(starts)} elements, "
                             f"{target}.{variable} {len(ends)}")
        connections += [Connection(source, s, target, e) for s, e in zip(starts, ends, strict=True)]
    return System(name, tuple(components), tuple(connections), 0.0,
                  float(scenario.stop_time), float(scenario.step))


def pack_scenarios(fmu_dir: str | Path, out_dir: str | Path,
                   algorithm: str | None = None) -> list[Path]:
    """Write ``<out_dir>/scalar.ssp`` and ``<out_dir>/vessel.ssp`` from the FMUs in ``fmu_dir``
    (``algorithm`` as :func:`scenario_system` takes it).

    Returns
    -------
    list of Path
        The archives written.
    """
    return [pack_ssp(scenario_system(name, fmu_dir, algorithm), Path(out_dir) / f"{name}.ssp")
            for name in SCENARIOS]
