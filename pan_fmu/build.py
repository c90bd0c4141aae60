"""Build every FMU of the project and the scenario archives (``pan-fmu build``).

Each script ``models/panfmu_*.py`` holds one FMU slave (plants, observers, controllers);
:func:`build_all` builds each with :func:`pan_fmu.fmi.build.build_fmu`, and exports the
Allocator FMUs of the paper's vehicle files ``examples/vehicles/paper_*.toml`` with
:func:`pan_fmu.fmi.export.export_allocator` (the path of ``pan-fmu export allocator``, which
ends in the same ``build_fmu``). :func:`run_build` then packs the scenario archives
``scalar.ssp`` and ``vessel.ssp`` (:func:`pan_fmu.cosim.scenario_systems.pack_scenarios`).

Builds are incremental: an FMU is rebuilt only when its script or vehicle file, the ``pan_fmu``
sources, the front or the PythonFMU version changed (a digest is kept beside the FMUs).
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
from pathlib import Path

import pythonfmu

from pan_fmu.fmi.build import (
    PACKAGE_DIR,
    build_fmu,
    compile_front,
    front_sources,
    package_files,
    python_record,
)
from pan_fmu.fmi.export import export_allocator
from pan_fmu.fmi.runtime import RuntimeUnavailable

__all__ = ["ROOT", "model_scripts", "paper_vehicles", "build_all", "configure_build",
           "run_build"]

#: the project's folder (the source checkout ``pan-fmu`` is installed from)
ROOT = PACKAGE_DIR.parent
MODELS_DIR = ROOT / "models"
VEHICLES_DIR = ROOT / "examples" / "vehicles"


def model_scripts() -> list[Path]:
    """The slave scripts ``models/panfmu_*.py``, one FMU each, in name order."""
    return sorted(MODELS_DIR.glob("panfmu_*.py"))


def paper_vehicles() -> list[Path]:
    """The vehicle files of the paper's two allocators, ``examples/vehicles/paper_*.toml``."""
    return sorted(VEHICLES_DIR.glob("paper_*.toml"))


def _digest(source: Path, self_contained: bool = False) -> str:
    """Digest of everything an FMU is built from (its script or vehicle file, and the rest)."""
    sha = hashlib.sha256((pythonfmu.__version__ + python_record()
                          + ("self-contained" if self_contained else "")).encode())
    for path in [source, *front_sources(), *package_files()]:
        sha.update(path.relative_to(ROOT).as_posix().encode())
        sha.update(path.read_bytes())
    return sha.hexdigest()


def build_all(out_dir: str | Path = ROOT / "build" / "fmus", force: bool = False,
              self_contained: bool = False) -> list[Path]:
    """Build the FMU of every :func:`model_scripts` and :func:`paper_vehicles` into ``out_dir``,
    skipping up-to-date ones.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        Destination folder (default ``build/fmus`` of the project).
    force : bool
        Rebuild even when nothing changed.
    self_contained : bool
        FMUs that carry this Python, NumPy and SciPy (:mod:`pan_fmu.fmi.runtime`).

    Returns
    -------
    list of pathlib.Path
        The FMUs, in the order of :func:`model_scripts`, then of :func:`paper_vehicles`.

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
        for source in model_scripts() + paper_vehicles():
            digest = _digest(source, self_contained)
            stamp = stamps / source.stem
            if not force and stamp.exists():
                recorded, fmu_name = stamp.read_text().split()
                if recorded == digest and (out_dir / fmu_name).exists():
                    paths.append(out_dir / fmu_name)
                    continue
            front = front or compile_front(Path(scratch))
            build = export_allocator if source.suffix == ".toml" else build_fmu
            fmu = build(source, out_dir, front, self_contained=self_contained)
            stamp.write_text(f"{digest} {fmu.name}\n")
            paths.append(fmu)
    return paths


def configure_build(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``pan-fmu build``."""
    parser.add_argument("--out", default=str(ROOT / "build" / "fmus"),
                        help="folder for the FMUs (default: build/fmus)")
    parser.add_argument("--force", action="store_true", help="rebuild even if up to date")
    parser.add_argument("--self-contained", action="store_true",
                        help="FMUs that carry this Python, NumPy and SciPy, for machines "
                        "without Python (docs/hosts.md)")


def run_build(args: argparse.Namespace) -> int:
    """Build the FMUs, then the scenario archives ``scalar.ssp`` and ``vessel.ssp`` beside their
    folder (:func:`pan_fmu.cosim.scenario_systems.pack_scenarios`); print one path per line."""
    from pan_fmu.cosim.scenario_systems import pack_scenarios

    if not model_scripts():  # installed from a wheel: the models are in the source checkout
        print(f"pan-fmu build: error: no slave scripts {MODELS_DIR}/panfmu_*.py; pan-fmu build "
              "builds the models of a source checkout installed with pip install -e",
              file=sys.stderr)
        return 1
    try:
        paths = build_all(args.out, force=args.force, self_contained=args.self_contained)
    except RuntimeUnavailable as exc:  # --self-contained with a Python that cannot be carried
        print(f"pan-fmu build: error: {exc}", file=sys.stderr)
        return 1
    for path in paths:
        print(path)
    for path in pack_scenarios(args.out, Path(args.out).parent):
        print(path)
    return 0
