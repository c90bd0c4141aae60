"""Small C test FMUs, compiled by the tests with the system C compiler against FMPy's FMI
headers (``fmpy/c-code``): ``tests/cosim_fmus/c/signals3.c`` (FMI 3.0: every type) and
``ending2.c`` (FMI 2.0: a run that ends with fmi2Discard).

FMPy binds every function of its FMI version when it loads an FMU, so each library also gets a
stub for every function its source does not define (found with ``nm``): it answers the
FMI Error status and is never called by these tests. The modelDescription is written here, so
that one source serves several FMUs (other units, other enumeration items).
"""

from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path

import fmpy

SOURCES = Path(__file__).parent / "cosim_fmus" / "c"
HEADERS = Path(fmpy.__file__).parent / "c-code"
#: the binaries folder of each FMI version on this platform
PLATFORMS = {"2": fmpy.platform, "3": fmpy.platform_tuple}
MODE_ITEMS = (("off", 1), ("on", 2), ("fault", 3))


def _library(source: Path, version: str, target: Path) -> Path:
    """``source`` compiled into the shared library ``target``, with stubs for the functions
    it leaves out."""
    header = (HEADERS / f"fmi{version}Functions.h").read_text()
    names = set(re.findall(rf"FMI{version}_Export\s+(fmi{version}\w+)TYPE\s+\1\s*;", header))
    flags = ["cc", "-fPIC", "-O1", "-Wall", "-Werror", f"-I{HEADERS}"]
    objects = target.parent / f"{target.stem}.o"
    subprocess.run([*flags, "-c", str(source), "-o", str(objects)], check=True,
                   capture_output=True)
    symbols = subprocess.run(["nm", "-g", "--defined-only", str(objects)], check=True,
                             capture_output=True, text=True).stdout
    defined = {line.split()[-1] for line in symbols.splitlines() if line.strip()}
    stubs = target.parent / f"{target.stem}_stubs.c"
    stubs.write_text("".join(f"int {name}(void) {{ return 3; }}\n"
                             for name in sorted(names - defined)))
    subprocess.run([*flags, "-shared", str(objects), str(stubs), "-o", str(target)],
                   check=True, capture_output=True)
    return target


def build(source: str, identifier: str, version: str, description: str, dest: Path,
          name: str | None = None) -> Path:
    """The FMU ``dest/<name>.fmu`` of the C file ``source`` with ``description``."""
    dest.mkdir(parents=True, exist_ok=True)
    library = _library(SOURCES / source, version,
                       dest / f"{name or identifier}{fmpy.sharedLibraryExtension}")
    fmu = dest / f"{name or identifier}.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", description)
        zf.write(library, f"binaries/{PLATFORMS[version]}/{identifier}"
                          f"{fmpy.sharedLibraryExtension}")
    return fmu


def signals3_description(unit: str = "m", mode_items=MODE_ITEMS, identifier="signals3") -> str:
    """The FMI 3.0 modelDescription of ``signals3.c``, ``x_in``, ``x`` and ``x_copy`` in
    ``unit`` (one of m, mm, s), ``mode_*`` of the enumeration ``mode_items``."""
    units = {"m": 'm="1"', "mm": 'm="1" factor="0.001"', "s": 's="1"'}
    items = "".join(f'<Item name="{n}" value="{v}"/>' for n, v in mode_items)
    variables = [
        ("Float64", "time", "independent", "continuous", None, ""),
        ("Float64", "x_in", "input", "continuous", "0.5", f'unit="{unit}"'),
        ("Float64", "x", "output", "continuous", None, f'unit="{unit}"'),
        ("Float64", "x_copy", "output", "continuous", None, f'unit="{unit}"'),
        ("Float32", "f_in", "input", "continuous", "0.25", ""),
        ("Float32", "f_copy", "output", "continuous", None, ""),
        ("Int32", "n_in", "input", "discrete", "7", ""),
        ("Int32", "n", "output", "discrete", None, ""),
        ("Int32", "n_copy", "output", "discrete", None, ""),
        ("Int8", "small_in", "input", "discrete", "-3", ""),
        ("Int8", "small_copy", "output", "discrete", None, ""),
        ("UInt64", "big_in", "input", "discrete", "1", ""),
        ("UInt64", "big", "output", "discrete", None, ""),
        ("UInt64", "big_copy", "output", "discrete", None, ""),
        ("Boolean", "flag_in", "input", "discrete", "true", ""),
        ("Boolean", "flag", "output", "discrete", None, ""),
        ("Boolean", "flag_copy", "output", "discrete", None, ""),
        ("String", "text_in", "input", "discrete", "start", ""),
        ("String", "text", "output", "discrete", None, ""),
        ("String", "text_copy", "output", "discrete", None, ""),
        ("Enumeration", "mode_in", "input", "discrete", "2", 'declaredType="Mode"'),
        ("Enumeration", "mode", "output", "discrete", None, 'declaredType="Mode"'),
        ("Enumeration", "mode_copy", "output", "discrete", None, 'declaredType="Mode"'),
        ("Float64", "discard_time", "parameter", "tunable", "1e30", ""),
        ("Float64", "terminate_time", "parameter", "tunable", "1e30", ""),
        ("Float64", "gain", "parameter", "tunable", "1", ""),
    ]
    nodes, outputs = [], []
    for vr, (kind, name, causality, variability, start, extra) in enumerate(variables):
        if kind == "String" and start is not None:
            body, start_attribute = f'<Start value="{start}"/>', ""
        else:
            body, start_attribute = "", "" if start is None else f' start="{start}"'
        nodes.append(f'<{kind} name="{name}" valueReference="{vr}" causality="{causality}" '
                     f'variability="{variability}"{start_attribute} {extra}>{body}</{kind}>')
        if causality == "output":
            outputs.append(vr)
    structure = "".join(f'<Output valueReference="{vr}" dependencies=""/>' for vr in outputs) \
        + "".join(f'<InitialUnknown valueReference="{vr}" dependencies=""/>' for vr in outputs)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Signals3"
  instantiationToken="{{8c4e810f-3df3-4a00-8276-176fa3c9f003}}">
  <CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions><Unit name="{unit}"><BaseUnit {units[unit]}/></Unit></UnitDefinitions>
  <TypeDefinitions><EnumerationType name="Mode">{items}</EnumerationType></TypeDefinitions>
  <LogCategories><Category name="logEvents"/></LogCategories>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>{"".join(nodes)}</ModelVariables>
  <ModelStructure>{structure}</ModelStructure>
</fmiModelDescription>
"""


def ending2_description() -> str:
    """The FMI 2.0 modelDescription of ``ending2.c``."""
    return """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Ending2"
  guid="{0c8e4a3e-8a33-4c7d-9d7c-2f3f5f1e2a01}" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="ending2" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="12" stepSize="1"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="output" variability="continuous"
      initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="n" valueReference="1" causality="output" variability="discrete"
      initial="exact"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="end_time" valueReference="2" causality="parameter"
      variability="fixed"><Real start="1e30"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="3" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="4" causality="output" variability="continuous"
      initial="exact"><Real start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1" dependencies=""/><Unknown index="2" dependencies=""/>
      <Unknown index="5" dependencies=""/></Outputs>
  </ModelStructure>
</fmiModelDescription>
"""
