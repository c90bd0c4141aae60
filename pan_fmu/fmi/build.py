"""Build one FMU from a slave script: PythonFMU's packing, the native front, validation.

A slave script holds one PythonFMU ``Fmi2Slave`` (a :class:`pan_fmu.fmi.slave.BlockSlave`).
:func:`build_fmu` packs it with PythonFMU, the ``pan_fmu`` package travelling in the FMU's
resources (so the FMU needs only NumPy and SciPy in its Python), with FMU state get/set and
serialisation declared, and with a record of the Python that built it
(``resources/pan_fmu_python.txt``: executable, libpython, version). It then installs the native
front (the C files of ``front/``, compiled with the system C compiler) as the FMU's Linux binary,
PythonFMU's own binary beside it, adds the compiled kernels' numba cache to the FMU's copy of the
package (:func:`kernel_cache`, :mod:`pan_fmu.compiled`), and checks the result with
``fmpy.validation.validate_fmu``. The front starts the recorded Python in a host process that
has none (``PAN_FMU_PYTHON`` names another one; see the front's source and docs/hosts.md).

:mod:`pan_fmu.build` builds every FMU of the project with it (``pan-fmu build``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import warnings
import zipfile
from pathlib import Path

import numpy as np
from pythonfmu.builder import FmuBuilder

from pan_fmu import compiled
from pan_fmu.fmi import runtime
from pan_fmu.fmi.members import write_file, write_member

__all__ = ["build_fmu", "compile_front", "front_sources", "kernel_cache", "package_files",
           "PACKAGE_DIR", "FRONT_DIR"]

#: the ``pan_fmu`` package, whose Python sources travel in every FMU's resources
PACKAGE_DIR = Path(__file__).resolve().parent.parent
#: the native front's C files and headers (``fmi2.c`` holds the FMI functions)
FRONT_DIR = Path(__file__).resolve().parent / "front"
#: name under which PythonFMU's own binary is shipped beside the front
INNER_BINARY = "pythonfmu-export.so"
#: the platforms whose binaries an FMU carries: those the tests run (PythonFMU's others, its
#: win64 binary without the front, are left out)
PLATFORMS = ("linux64",)
#: the record of the building Python in the FMU's resources, read by the front
PYTHON_RECORD = "pan_fmu_python.txt"
#: the oldest and newest CPython the front starts in a host without Python: the models are pure
#: Python, the FMU carries the package, NumPy and SciPy come from that Python's environment
SUPPORTED_PYTHONS = ((3, 10), (3, 13))


def package_files() -> list[Path]:
    """The Python sources of ``pan_fmu`` that an FMU carries, in a stable order."""
    return sorted(PACKAGE_DIR.rglob("*.py"))


def front_sources() -> list[Path]:
    """The native front's C files and headers, in a stable order."""
    return sorted(path for path in FRONT_DIR.iterdir() if path.suffix in (".c", ".h"))


def kernel_cache() -> list[Path]:
    """Compile the kernels for the argument types the FMUs call them with; their cache files.

    Runs a few steps of both scenarios' closed loops (every kernel, with the types a slave
    passes), and PAN's search on its own (which an adaptive PAN runs inside the fused step,
    :mod:`pan_fmu.adaptation.fused`, and PAN without adaptation or with rate limits calls
    itself), and returns :func:`pan_fmu.compiled.cache_files`: shipped in an FMU, they let its
    copy of the package load the compiled kernels instead of running them uncompiled. Empty
    without numba.
    """
    if not compiled.COMPILED:
        return []
    from pan_fmu.allocation import make_allocator
    from pan_fmu.loop import simulate_loop
    from pan_fmu.scenarios import SCENARIOS

    for scenario in (SCENARIOS["scalar"](), SCENARIOS["vessel"]()):
        for method in ("pan", "qp"):
            simulate_loop(scenario, method, stop_time=5 * scenario.step)
        B = scenario.B_matrix
        make_allocator("pan", B, scenario.umin, scenario.umax).allocate(np.zeros(B.shape[0]))
    return compiled.cache_files()


def _stage_package(dest: Path) -> Path:
    """Copy the ``pan_fmu`` sources (Python files only) to ``dest/pan_fmu``."""
    target = dest / "pan_fmu"
    for source in package_files():
        copy = target / source.relative_to(PACKAGE_DIR)
        copy.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(source, copy)
    return target


def python_record() -> str:
    """The record of this Python that the front reads to start it in a host without Python.

    ``executable`` is this environment's interpreter as invoked (a virtual environment's
    ``bin/python``, not the base interpreter it links to, so that Python's start-up finds the
    environment's ``pyvenv.cfg`` and site-packages); ``libpython`` the shared library of the base
    installation; ``version`` its major.minor (the front accepts any of
    :data:`SUPPORTED_PYTHONS`).

    Examples
    --------
    >>> record = dict(line.split("=", 1) for line in python_record().splitlines())
    >>> sorted(record)
    ['executable', 'libpython', 'version']
    """
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    library = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY") or ""
    return (f"executable={os.path.abspath(sys.executable)}\n"
            f"libpython={os.path.join(libdir, library)}\n"
            f"version={sys.version_info.major}.{sys.version_info.minor}\n")


def compile_front(dest: Path) -> Path | None:
    """Compile the native front for this platform into ``dest``; None where not supported.

    Returns
    -------
    pathlib.Path or None
        The shared library, or None on a platform other than Linux x86-64 or without a working
        C compiler ``cc`` (with a warning): the FMUs then keep PythonFMU's binary alone, whose
        only error status is fmi2Fatal.
    """
    if not (sys.platform.startswith("linux") and sys.maxsize > 2**32):
        return None
    import fmpy

    output = dest / "front.so"
    headers = Path(fmpy.__file__).parent / "c-code"
    (_, oldest), (_, newest) = SUPPORTED_PYTHONS
    names = [f'-DINNER_NAME="{INNER_BINARY}"', f'-DPYTHON_RECORD="{PYTHON_RECORD}"',
             f"-DPYTHON_OLDEST={oldest}", f"-DPYTHON_NEWEST={newest}"]
    sources = [str(path) for path in front_sources() if path.suffix == ".c"]
    # -ffp-contract=off: no fused multiply-add, so the front's time grid is Python's to the bit;
    # -fvisibility=hidden: the binary exports the FMI functions only
    command = ["cc", "-shared", "-fPIC", "-O2", "-ffp-contract=off", "-fvisibility=hidden",
               "-Wall", "-Wno-format-truncation", f"-I{headers}",
               *names, *sources, "-o", str(output), "-ldl", "-lpthread", "-lm"]
    try:
        subprocess.run(command, check=True, capture_output=True, text=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        detail = getattr(exc, "stderr", "") or exc
        warnings.warn(f"cannot compile the front in {FRONT_DIR} ({detail}); the FMUs keep "
                      "PythonFMU's binary alone (errors become fmi2Fatal)", stacklevel=2)
        return None
    return output


def _shipped(name: str) -> bool:
    """Whether PythonFMU's member ``name`` stays in the FMU: all but the binaries of platforms
    outside :data:`PLATFORMS`."""
    parts = name.split("/")
    return parts[0] != "binaries" or len(parts) < 3 or parts[1] in PLATFORMS


def _repack(fmu: Path, front: Path | None, cache: list[Path],
            carried: list[tuple[str, Path]] = ()) -> None:
    """Make ``front`` the FMU's Linux binary (PythonFMU's shipped beside it), keep the binaries
    of :data:`PLATFORMS` only, and add the kernel ``cache`` to its copy of the package
    (PythonFMU's packing leaves ``__pycache__`` out), with the record of the numba, Python and
    CPU it is for (:func:`pan_fmu.compiled.cache_target`), and the ``carried`` runtime's files
    (member name, file; :mod:`pan_fmu.fmi.runtime`); every member readable by all
    (:mod:`pan_fmu.fmi.members`)."""
    identifier = fmu.stem
    binary = f"binaries/linux64/{identifier}.so"
    rebuilt = fmu.with_suffix(".tmp")
    packing = zipfile.ZipFile(rebuilt, "w", zipfile.ZIP_DEFLATED)
    with zipfile.ZipFile(fmu) as source, packing as target:
        for item in source.infolist():
            if item.is_dir() or not _shipped(item.filename):
                continue
            inner = front is not None and item.filename == binary
            write_member(target, f"binaries/linux64/{INNER_BINARY}" if inner else item.filename,
                         source.read(item), date_time=item.date_time)
        if front is not None:
            write_file(target, front, binary)
        for path in cache:  # stored, not deflated: twice the size, half the time to unpack,
            # and a master unpacks every FMU of its system for every run
            name = f"resources/pan_fmu/{path.relative_to(PACKAGE_DIR).as_posix()}"
            write_file(target, path, name, compress_type=zipfile.ZIP_STORED)
        if cache:
            write_member(target, f"resources/pan_fmu/{compiled.CACHE_RECORD}",
                         compiled.cache_target())
        for name, path in carried:
            write_file(target, path, name)
    rebuilt.replace(fmu)


def build_fmu(script: Path, out_dir: Path, front: Path | None = None,
              self_contained: bool = False) -> Path:
    """Build one FMU from a slave script.

    Parameters
    ----------
    script : pathlib.Path
        A ``models/panfmu_*.py`` slave script.
    out_dir : pathlib.Path
        Folder that receives ``<ModelName>.fmu``.
    front : pathlib.Path, optional
        The compiled native front (:func:`compile_front`); None keeps PythonFMU's binary.
    self_contained : bool
        Carry this Python, NumPy and SciPy in the FMU (:mod:`pan_fmu.fmi.runtime`), for hosts
        on machines without Python; needs the front. The kernels then run uncompiled.

    Returns
    -------
    pathlib.Path
        The FMU.

    Raises
    ------
    RuntimeError
        If ``fmpy.validation.validate_fmu`` finds a problem in the result, or
        (:class:`pan_fmu.fmi.runtime.RuntimeUnavailable`) this Python cannot be carried.
    """
    from fmpy.validation import validate_fmu

    if self_contained and front is None:
        raise runtime.RuntimeUnavailable("a self-contained FMU needs the native front (a Linux "
                                         "x86-64 machine with a C compiler cc)")
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="panfmu_stage_") as stage:
        package = _stage_package(Path(stage))
        record = Path(stage) / PYTHON_RECORD
        record.write_text(runtime.runtime_record() if self_contained else python_record())
        fmu = Path(FmuBuilder.build_FMU(script, dest=out_dir, project_files=[package, record],
                                        canGetAndSetFMUstate=True, canSerializeFMUstate=True))
        if self_contained:  # no numba in the runtime: no kernel cache
            carried = list(runtime.runtime_files(package_files(), Path(stage)))
            _repack(fmu, front, [], carried)
        else:
            _repack(fmu, front, kernel_cache())
    problems = validate_fmu(str(fmu))
    if problems:
        raise RuntimeError(f"{fmu.name} is not valid: " + "; ".join(problems))
    return fmu
