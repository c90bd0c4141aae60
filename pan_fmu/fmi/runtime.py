"""The Python runtime a self-contained FMU carries (``pan-fmu build --self-contained``).

A self-contained FMU runs where no Python is installed: it carries, under ``resources/python/``,
the interpreter that builds it laid out as a relocatable installation (its ``bin/python3.X``,
``lib/libpython3.X.so.1.0``, the standard library and its extension modules), with NumPy and
SciPy in that installation's ``site-packages``. The build record names these paths relative
to ``resources/`` (:func:`runtime_record`); the native front then starts that Python, which
finds its own prefix from its program name (``lib/python3.X/os.py`` beside it), and the FMU's
copy of ``pan_fmu`` runs on it exactly as on an installed Python.

What is left out, to keep the FMU small ("pruned"): the standard library's test suites, IDLE, Tk,
turtle, lib2to3, ensurepip, venv and the static library; the extension modules of tests, Tk,
curses, readline and the databases; every ``__pycache__`` (its bytecode is written anew, as
checked-hash ``.pyc`` files that stay valid wherever the FMU is unpacked, so that a read-only
FMU does not compile its modules on every start); NumPy's and SciPy's tests, headers and type
stubs; and every SciPy subpackage the package does not import (:func:`scipy_subpackages`).
DAQP is carried when it is installed (the QP allocator and PAN's fallback then answer as in the
ordinary FMU, bit for bit); numba is not (with llvmlite, over 100 MB): the kernels run
uncompiled, which gives the same numbers (:mod:`pan_fmu.compiled`). The interpreter must have
been built with a shared libpython (``--enable-shared``), as pyenv's and the distributions'
are.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import os
import py_compile
import shutil
import subprocess
import sys
import sysconfig
from collections.abc import Iterator
from pathlib import Path

__all__ = ["RUNTIME_DIR", "RuntimeUnavailable", "runtime_files", "runtime_record",
           "scipy_subpackages"]

#: where the runtime sits in the FMU, under ``resources/``
RUNTIME_DIR = "python"
#: the packages of site-packages the runtime carries: needed, and carried when installed
NEEDED = ("numpy", "scipy")
OPTIONAL = ("daqp",)
#: the standard library's entries left out, at any depth (its test suites among them)
STDLIB_LEFT_OUT = {"test", "tests", "idle_test", "idlelib", "tkinter", "turtledemo", "turtle.py",
                   "lib2to3", "ensurepip", "venv", "pydoc_data", "site-packages", "__pycache__",
                   "__phello__"}
#: extension modules left out (their name up to the first dot)
DYNLOAD_LEFT_OUT = ("_test", "_ctypes_test", "xxlimited", "_xxtestfuzz", "_tkinter", "_curses",
                    "readline", "_dbm", "_gdbm", "_sqlite3", "nis")
#: parts of NumPy's and SciPy's trees left out
PACKAGE_LEFT_OUT = {"tests", "__pycache__", "include"}
SUFFIXES_LEFT_OUT = (".pyi", ".pxd", ".h", ".c", ".cpp", ".pyx")


class RuntimeUnavailable(RuntimeError):
    """This Python cannot be carried (no shared libpython, no NumPy or SciPy)."""


def _python_paths() -> dict[str, Path]:
    """The files and folders of this interpreter's installation the runtime is made of."""
    library = Path(sysconfig.get_config_var("LIBDIR") or "") / (
        sysconfig.get_config_var("INSTSONAME") or "")
    if not sysconfig.get_config_var("Py_ENABLE_SHARED") or not library.is_file():
        raise RuntimeUnavailable(f"{sys.executable} has no shared libpython ({library}): a "
                            "self-contained FMU needs a Python built with --enable-shared")
    for name in NEEDED:
        if importlib.util.find_spec(name) is None:
            raise RuntimeUnavailable(f"{sys.executable} lacks {name}")
    return {"executable": Path(os.path.realpath(sys._base_executable)), "libpython": library,
            "stdlib": Path(sysconfig.get_paths()["stdlib"]),
            "dynload": Path(sysconfig.get_config_var("DESTSHARED"))}


def _version() -> str:
    return f"{sys.version_info.major}.{sys.version_info.minor}"


def runtime_record() -> str:
    """The build record of a self-contained FMU: the carried Python, relative to ``resources/``
    (the front reads a relative path there as inside the FMU)."""
    version = _version()
    return (f"executable={RUNTIME_DIR}/bin/python{version}\n"
            f"libpython={RUNTIME_DIR}/lib/{_python_paths()['libpython'].name}\n"
            f"version={version}\n")


def scipy_subpackages(sources: list[Path]) -> list[str]:
    """The SciPy subpackages that importing every ``scipy.*`` module named in ``sources``
    brings in (SciPy's own imports included), found in a fresh interpreter."""
    named: set[str] = set()
    for source in sources:
        for node in ast.walk(ast.parse(source.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("scipy."):
                named.add(node.module)
            elif isinstance(node, ast.Import):
                named.update(a.name for a in node.names if a.name.startswith("scipy."))
    probe = ("import importlib, json, sys\n"
             f"for name in {sorted(named)!r}:\n    importlib.import_module(name)\n"
             "print(json.dumps(sorted({m.split('.')[1] for m in sys.modules"
             " if m.startswith('scipy.')})))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          check=True)
    return json.loads(done.stdout.splitlines()[-1])


def _tree(root: Path, left_out: set[str], suffixes: tuple[str, ...] = ()) -> Iterator[Path]:
    """The files under ``root``, without the entries named in ``left_out`` at any depth."""
    for folder, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d not in left_out)
        for name in sorted(files):
            if name not in left_out and not name.endswith(suffixes):
                yield Path(folder) / name


def _stripped(library: Path, scratch: Path) -> Path:
    """A copy of ``library`` without its debugging sections (the library itself where
    ``strip`` is missing or fails)."""
    copy = scratch / library.name
    shutil.copy2(library, copy)
    try:
        subprocess.run(["strip", "--strip-debug", str(copy)], check=True, capture_output=True)
    except (OSError, subprocess.CalledProcessError):
        return library
    return copy


def _bytecode(source: Path, name: str, scratch: Path) -> tuple[str, Path] | None:
    """The checked-hash ``.pyc`` of ``source`` (member ``name``), or None if it does not compile
    (a module of another Python version the standard library keeps as data)."""
    member = Path(name)
    pyc = f"{member.parent.as_posix()}/__pycache__/{member.stem}.{sys.implementation.cache_tag}.pyc"
    target = scratch / "pyc" / pyc
    try:
        py_compile.compile(str(source), cfile=str(target), dfile=name, doraise=True,
                           invalidation_mode=py_compile.PycInvalidationMode.CHECKED_HASH)
    except py_compile.PyCompileError:
        return None
    return pyc, target


def _site_files(name: str, site: str, subpackages: set[str]) -> list[tuple[str, Path]]:
    """The files of the installed top-level package or module ``name`` (none if it is not
    installed) and of the shared libraries its wheel brings (``<name>.libs``), as members
    under ``site``; of SciPy, only ``subpackages``."""
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.origin:
        return []
    origin = Path(spec.origin)
    if not spec.submodule_search_locations:  # a module: one file
        return [(f"{site}/{origin.name}", origin)]
    root, files = origin.parent, []
    for path in _tree(root, PACKAGE_LEFT_OUT, SUFFIXES_LEFT_OUT):
        parts = path.relative_to(root).parts
        if name == "scipy" and len(parts) > 1 and parts[0] not in subpackages:
            continue
        files.append((f"{site}/{name}/{'/'.join(parts)}", path))
    for libs in root.parent.glob(f"{name}.libs"):
        files += [(f"{site}/{libs.name}/{p.name}", p) for p in sorted(libs.iterdir())]
    return files


def runtime_files(sources: list[Path], scratch: Path) -> Iterator[tuple[str, Path]]:
    """Every file of the runtime, as (member name in the FMU, file to copy).

    Parameters
    ----------
    sources : list of pathlib.Path
        The Python sources the FMU carries (for :func:`scipy_subpackages`).
    scratch : pathlib.Path
        A folder for the stripped libpython and the bytecode.

    Raises
    ------
    RuntimeUnavailable
        If this Python cannot be carried.
    """
    paths = _python_paths()
    version = _version()
    top = f"resources/{RUNTIME_DIR}"
    lib = f"{top}/lib/python{version}"
    yield f"{top}/bin/python{version}", paths["executable"]
    yield f"{top}/lib/{paths['libpython'].name}", _stripped(paths["libpython"], scratch)
    files: list[tuple[str, Path]] = []
    for path in _tree(paths["stdlib"], STDLIB_LEFT_OUT | {"lib-dynload"}):
        if not path.relative_to(paths["stdlib"]).parts[0].startswith("config-"):
            files.append((f"{lib}/{path.relative_to(paths['stdlib']).as_posix()}", path))
    for path in _tree(paths["dynload"], set()):
        if not path.name.split(".")[0].startswith(DYNLOAD_LEFT_OUT):
            files.append((f"{lib}/lib-dynload/{path.name}", path))
    subpackages = set(scipy_subpackages(sources))
    for name in NEEDED + OPTIONAL:
        files += _site_files(name, f"{lib}/site-packages", subpackages)
    for name, path in files:
        yield name, path
        if name.endswith(".py"):
            compiled = _bytecode(path, name[len("resources/"):], scratch)
            if compiled is not None:
                yield f"resources/{compiled[0]}", compiled[1]
