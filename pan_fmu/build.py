"""Build every FMU of the project from the slave scripts in ``models/`` (``pan-fmu build``).

Each script ``models/panfmu_*.py`` holds one PythonFMU ``Fmi2Slave`` (a
:class:`pan_fmu.slave.BlockSlave`). :func:`build_fmu` packs it with PythonFMU, the ``pan_fmu``
package travelling in the FMU's resources (so the FMU needs only NumPy and SciPy in its Python
host), and with FMU state get/set and serialisation declared. It then installs the status front
``fmi2_status.c`` (compiled with the system C compiler) as the FMU's Linux binary, with
PythonFMU's own binary beside it, and checks the result with ``fmpy.validation.validate_fmu``.

Builds are incremental: an FMU is rebuilt only when its script, the ``pan_fmu`` sources, the
front or the PythonFMU version changed (a digest is kept beside the FMUs).
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import subprocess
import sys
import tempfile
import warnings
import zipfile
from pathlib import Path

import pythonfmu
from pythonfmu.builder import FmuBuilder

__all__ = [
    "model_scripts", "build_fmu", "build_all", "compile_front", "configure_build", "run_build",
]

PACKAGE_DIR = Path(__file__).resolve().parent
ROOT = PACKAGE_DIR.parent
MODELS_DIR = ROOT / "models"
FRONT_SOURCE = PACKAGE_DIR / "fmi2_status.c"
#: name under which PythonFMU's own binary is shipped beside the front
INNER_BINARY = "pythonfmu-export.so"



def model_scripts() -> list[Path]:
    """The slave scripts ``models/panfmu_*.py``, one FMU each, in name order."""
    return sorted(MODELS_DIR.glob("panfmu_*.py"))


def _digest(script: Path) -> str:
    """Digest of everything an FMU is built from."""
    sha = hashlib.sha256(pythonfmu.__version__.encode())
    for path in [script, FRONT_SOURCE, *sorted(PACKAGE_DIR.rglob("*.py"))]:
        sha.update(path.relative_to(ROOT).as_posix().encode())
        sha.update(path.read_bytes())
    return sha.hexdigest()


def _stage_package(dest: Path) -> Path:
    """Copy the ``pan_fmu`` sources (Python files only) to ``dest/pan_fmu``."""
    target = dest / "pan_fmu"
    for source in PACKAGE_DIR.rglob("*.py"):
        copy = target / source.relative_to(PACKAGE_DIR)
        copy.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(source, copy)
    return target


def compile_front(dest: Path) -> Path | None:
    """Compile the status front for this platform into ``dest``; None where not supported.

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

    output = dest / "fmi2_status.so"
    headers = Path(fmpy.__file__).parent / "c-code"
    command = ["cc", "-shared", "-fPIC", "-O2", "-Wall", f"-I{headers}", str(FRONT_SOURCE),
               "-o", str(output), "-ldl"]
    try:
        subprocess.run(command, check=True, capture_output=True, text=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        detail = getattr(exc, "stderr", "") or exc
        warnings.warn(f"cannot compile {FRONT_SOURCE.name} ({detail}); the FMUs keep "
                      "PythonFMU's binary alone (errors become fmi2Fatal)", stacklevel=2)
        return None
    return output


def _install_front(fmu: Path, front: Path) -> None:
    """Make ``front`` the FMU's Linux binary, PythonFMU's binary shipped beside it."""
    with zipfile.ZipFile(fmu) as source:
        identifier = fmu.stem
        binary = f"binaries/linux64/{identifier}.so"
        rebuilt = fmu.with_suffix(".tmp")
        with zipfile.ZipFile(rebuilt, "w", zipfile.ZIP_DEFLATED) as target:
            for item in source.infolist():
                data = source.read(item)
                name = f"binaries/linux64/{INNER_BINARY}" if item.filename == binary else None
                target.writestr(name or item.filename, data)
            target.write(front, binary)
    rebuilt.replace(fmu)


def build_fmu(script: Path, out_dir: Path, front: Path | None = None) -> Path:
    """Build one FMU from a slave script.

    Parameters
    ----------
    script : pathlib.Path
        A ``models/panfmu_*.py`` slave script.
    out_dir : pathlib.Path
        Folder that receives ``<ModelName>.fmu``.
    front : pathlib.Path, optional
        The compiled status front (:func:`compile_front`); None keeps PythonFMU's binary.

    Returns
    -------
    pathlib.Path
        The FMU.

    Raises
    ------
    RuntimeError
        If ``fmpy.validation.validate_fmu`` finds a problem in the result.
    """
    from fmpy.validation import validate_fmu

    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="panfmu_stage_") as stage:
        package = _stage_package(Path(stage))
        fmu = FmuBuilder.build_FMU(script, dest=out_dir, project_files=[package],
                                   canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    fmu = Path(fmu)
    if front is not None:
        _install_front(fmu, front)
    problems = validate_fmu(str(fmu))
    if problems:
        raise RuntimeError(f"{fmu.name} is not valid: " + "; ".join(problems))
    return fmu


def build_all(out_dir: str | Path = ROOT / "build" / "fmus", force: bool = False) -> list[Path]:
    """Build the FMU of every :func:`model_scripts` into ``out_dir``, skipping up-to-date ones.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        Destination folder (default ``build/fmus`` of the project).
    force : bool
        Rebuild even when nothing changed.

    Returns
    -------
    list of pathlib.Path
        The FMUs, in the order of :func:`model_scripts`.

    Examples
    --------
    >>> paths = build_all("build/fmus")  # doctest: +SKIP
    >>> [p.name for p in paths][:2]  # doctest: +SKIP
    ['ScalarPlant.fmu', 'ScalarObserver.fmu']
    """
    out_dir = Path(out_dir)
    stamps = out_dir / ".stamps"
    stamps.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    with tempfile.TemporaryDirectory(prefix="panfmu_front_") as scratch:
        front: Path | None = None
        for script in model_scripts():
            name = script.stem
            digest = _digest(script)
            stamp = stamps / name
            if not force and stamp.exists():
                recorded, fmu_name = stamp.read_text().split()
                if recorded == digest and (out_dir / fmu_name).exists():
                    paths.append(out_dir / fmu_name)
                    continue
            front = front or compile_front(Path(scratch))
            fmu = build_fmu(script, out_dir, front)
            stamp.write_text(f"{digest} {fmu.name}\n")
            paths.append(fmu)
    return paths


def configure_build(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``pan-fmu build``."""
    parser.add_argument("--out", default=str(ROOT / "build" / "fmus"),
                        help="folder for the FMUs (default: build/fmus)")
    parser.add_argument("--force", action="store_true", help="rebuild even if up to date")


def run_build(args: argparse.Namespace) -> int:
    """Build the FMUs, then the scenario archives ``scalar.ssp`` and ``vessel.ssp`` beside their
    folder (:func:`pan_fmu.cosim.scenario_systems.pack_scenarios`); print one path per line."""
    from pan_fmu.cosim.scenario_systems import pack_scenarios

    for path in build_all(args.out, force=args.force):
        print(path)
    for path in pack_scenarios(args.out, Path(args.out).parent):
        print(path)
    return 0
