"""The Pythons an FMU accepts in a host without Python: any CPython 3.10 to 3.13 with NumPy and
SciPy, and a message naming the version found and the versions needed when none can serve.

No CPython but 3.11 installs on this project's machine (Debian 12 has 3.11 only; PyPI and npm
offer no other interpreter that runs offline), so the other versions are reached here through
their message paths, with stand-ins the tests make: a library that answers ``Py_GetVersion``
with another version, and environments whose ``pyvenv.cfg`` names another version. The modules
an FMU imports are checked to parse as Python 3.10 and to import nothing newer.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from test_native_hosts import EMPTY_ENV, Run, compile_host, run_host

from pan_fmu.fmi.build import SUPPORTED_PYTHONS

#: names the standard library gained after 3.10, imported at a module's top level
NEWER_THAN_310 = {"tomllib", "wsgiref.types"}
NEWER_NAMES = {("enum", "StrEnum"), ("typing", "Self"), ("typing", "LiteralString"),
               ("typing", "Never"), ("typing", "assert_never"), ("typing", "Required"),
               ("typing", "NotRequired"), ("typing", "override"), ("datetime", "UTC"),
               ("itertools", "batched")}

IMPORTED = """
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
folder = str(extract(sys.argv[1]))
md = read_model_description(sys.argv[1])
fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
fmu.instantiate()
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.exitInitializationMode()
print(json.dumps(sorted(m.__file__ for m in list(sys.modules.values())
                        if (getattr(m, "__file__", None) or "").startswith(folder))))
"""


def test_the_modules_an_fmu_imports_parse_as_python_310(fmus):
    """Each FMU, instantiated by FMPy in a fresh process, imports its own copy of the package:
    every module it loads parses as Python 3.10 (``ast``'s best effort) and imports, at its top
    level, nothing the standard library gained after 3.10."""
    assert SUPPORTED_PYTHONS[0] == (3, 10)
    files: set[str] = set()
    for fmu in fmus.values():
        done = subprocess.run([sys.executable, "-c", IMPORTED, str(fmu)], capture_output=True,
                              text=True, check=True)
        files.update(json.loads(done.stdout.splitlines()[-1]))
    assert any(f.endswith("pan_fmu/vehicle.py") for f in files), sorted(files)
    newer = []
    for file in files:
        tree = ast.parse(Path(file).read_text(), filename=file, feature_version=(3, 10))
        for node in tree.body:
            if isinstance(node, ast.Import):
                newer += [(file, a.name) for a in node.names if a.name in NEWER_THAN_310]
            elif isinstance(node, ast.ImportFrom):
                newer += [(file, node.module, a.name) for a in node.names
                          if node.module in NEWER_THAN_310 or (node.module, a.name) in NEWER_NAMES]
    assert not newer, newer


# --- the message paths --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    return compile_host(tmp_path_factory.mktemp("host") / "host")


@pytest.fixture(scope="module")
def spec(fmus, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("versions")
    return Run(fmus["ScalarPlant"], folder / "fmu", steps=2).spec(folder / "spec.txt")


def fake_libpython(folder: Path, version: str) -> Path:
    """A shared library whose ``Py_GetVersion`` answers ``version`` (and nothing else)."""
    source = folder / f"fake_{version}.c"
    source.write_text(textwrap.dedent(f"""
        const char* Py_GetVersion(void) {{ return "{version} (stand-in)"; }}
    """))
    library = folder / f"libpython_fake_{version}.so"
    subprocess.run(["cc", "-shared", "-fPIC", str(source), "-o", str(library)], check=True)
    return library


def fake_environment(folder: Path, version: str) -> Path:
    """A virtual environment folder whose ``pyvenv.cfg`` names ``version``, its base
    installation missing; its ``bin/python3`` is this Python (only its name is read)."""
    (folder / "bin").mkdir(parents=True)
    (folder / "bin" / "python3").symlink_to(sys.executable)
    (folder / "pyvenv.cfg").write_text(f"home = {folder}/missing/bin\nversion = {version}\n")
    return folder


def _refused(done: subprocess.CompletedProcess, *words: str) -> None:
    assert done.returncode == 4, done.stderr
    for word in words:
        assert word in done.stderr, (word, done.stderr)


NEEDED = "needs a CPython 3.10 to 3.13 that has NumPy and SciPy"


@pytest.mark.parametrize("version", ["3.9.18", "3.14.0", "2.7.18"])
def test_a_libpython_of_a_version_outside_the_range_is_named(host, spec, tmp_path, version):
    library = fake_libpython(tmp_path, version)
    done = run_host(host, [spec], env={**EMPTY_ENV, "PAN_FMU_LIBPYTHON": str(library)})
    _refused(done, f"{library} is Python {version}", NEEDED, "built with Python 3.11")


def test_a_libpython_of_another_version_than_its_python_is_named(host, spec, tmp_path):
    """A 3.12 library for the recorded 3.11 Python: both versions named."""
    library = fake_libpython(tmp_path, "3.12.4")
    done = run_host(host, [spec], env={**EMPTY_ENV, "PAN_FMU_LIBPYTHON": str(library)})
    _refused(done, f"{library} is Python 3.12.4, but", "is Python 3.11",
             "set PAN_FMU_LIBPYTHON to the libpython of that Python")


def test_an_environment_of_a_version_outside_the_range_is_named(host, spec, tmp_path):
    environment = fake_environment(tmp_path / "old", "3.9.2")
    done = run_host(host, [spec], env={**EMPTY_ENV, "PAN_FMU_PYTHON": str(environment)})
    _refused(done, "is Python 3.9;", NEEDED, "PAN_FMU_PYTHON")


def test_an_environment_of_another_supported_version_is_looked_for_as_such(host, spec,
                                                                         tmp_path):
    """A 3.12 environment is not refused for being 3.12: its libpython3.12 is looked for, and
    the message names the version and where it looked."""
    environment = fake_environment(tmp_path / "py312", "3.12.1")
    done = run_host(host, [spec], env={**EMPTY_ENV, "PAN_FMU_PYTHON": str(environment)})
    _refused(done, "no usable libpython3.12", "(Python 3.12, from PAN_FMU_PYTHON)",
             f"{environment}/missing/lib/libpython3.12.so.1.0 (not found)",
             "--enable-shared")


NOTE = """
import sys
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
fmu = FMU2Slave(guid=md.guid, unzipDirectory=sys.argv[2],
                modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
fmu.instantiate(loggingOn=True)
fmu.setupExperiment(startTime=0.0)
fmu.freeInstance()
"""


def test_a_kernel_cache_of_another_python_is_skipped_with_a_log_line(fmus, tmp_path):
    """numba keeps a cache per Python version: an FMU whose cache record names another Python
    runs its kernels uncompiled (never compiling at start-up) and says why in its log."""
    from fmpy import extract

    unzip = Path(extract(str(fmus["ScalarPlant"]), str(tmp_path / "fmu")))
    record = unzip / "resources" / "pan_fmu" / "kernel_cache.txt"
    shipped = record.read_text()
    here = f"python {sys.version_info.major}.{sys.version_info.minor}\n"
    assert here in shipped
    record.write_text(shipped.replace(here, "python 3.12\n"))
    done = subprocess.run([sys.executable, "-c", NOTE, str(fmus["ScalarPlant"]), str(unzip)],
                          capture_output=True, text=True, check=True, env=EMPTY_ENV)
    assert "the kernels run uncompiled" in done.stdout, done.stdout
    assert "made for numba" in done.stdout and "Python 3.12" in done.stdout, done.stdout
