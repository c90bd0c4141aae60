"""The core install: ``pip install pan-fmu`` without extras allocates, builds FMUs, co-simulates.

A fresh virtual environment (``python -m venv``) gets the project from a copy of this checkout,
installed as a wheel with the core dependencies only (pip builds it in its own isolated
environment, with pip's cache). In that environment, with no numba, DAQP, Dask, tqdm or
libcosimpy: every command's ``--help``; PAN on the vessel's B (55) (uncompiled kernel, BVLS for
the QP fallback); ``pan-fmu export allocator`` of a vehicle file; the scalar scenario's FMUs built
from the checkout's slave scripts, packed as an SSP, and ``pan-fmu run scalar`` on it; the
commands whose extra is missing end with one line naming it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy.util import read_csv

ROOT = Path(__file__).resolve().parents[1]
#: the optional packages, none of which the core install may bring
OPTIONAL = ("numba", "llvmlite", "daqp", "dask", "distributed", "tqdm", "libcosimpy")
#: what the checkout's copy leaves out: VCS, environments, outputs, caches
NOT_COPIED = shutil.ignore_patterns(".git", ".venv", "build", "out", "__pycache__", "*.egg-info",
                                    ".*_cache", ".hypothesis")

CHECKS = """
import importlib.util, json, sys
import numpy as np
import pan_fmu
from pan_fmu.allocation import make_allocator
from pan_fmu.compiled import COMPILED
from pan_fmu.allocation.qp import QP_BACKEND
from pan_fmu.cli import COMMANDS, main
from pan_fmu.plants.vessel import B_VESSEL

helps = {}
for name in [None, *COMMANDS]:
    try:
        main([name, "--help"] if name else ["--help"])
    except SystemExit as done:
        helps[name or ""] = done.code
u = np.array([0.3, -0.2, 0.5, 0.1, -0.4, 0.2])
v = B_VESSEL @ u
results = {name: make_allocator(name, B_VESSEL, -1.0, 1.0).allocate(v) for name in ("pan", "qp")}
print(json.dumps({
    "package": pan_fmu.__file__,
    "present": [m for m in sys.argv[1:] if importlib.util.find_spec(m)],
    "helps": helps, "compiled": COMPILED, "qp_backend": QP_BACKEND,
    "status": {n: r.status for n, r in results.items()},
    "error": {n: float(np.max(np.abs(B_VESSEL @ r.u - v))) for n, r in results.items()},
    "size": float(np.max(np.abs(v))),
}))
"""

BUILD_SCALAR = """
import sys
from pathlib import Path
from pan_fmu.cosim import pack_ssp
from pan_fmu.cosim.scenario_systems import scenario_system
from pan_fmu.fmi.build import build_fmu, compile_front
from pan_fmu.fmi.export import export_allocator

src, out = Path(sys.argv[1]), Path(sys.argv[2])
front = compile_front(out)
for part in ("plant", "observer", "controller"):
    build_fmu(src / "models" / f"panfmu_scalar_{part}.py", out / "fmus", front)
export_allocator(src / "examples" / "vehicles" / "paper_scalar.toml", out / "fmus", front)
print(pack_ssp(scenario_system("scalar", out / "fmus"), out / "scalar.ssp"))
"""


def _run(*args: str | Path, cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=900)


@pytest.mark.slow
def test_core_install_allocates_builds_and_cosimulates(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=NOT_COPIED)
    # the environment of a new shell: nothing of this test's environment leaks in
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH")}
    subprocess.run([sys.executable, "-m", "venv", str(tmp_path / "venv")], check=True)
    bin_dir = tmp_path / "venv" / "bin"
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    python = bin_dir / "python"
    install = _run(python, "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                   src, cwd=tmp_path, env=env)
    assert install.returncode == 0, install.stderr

    checked = _run(python, "-c", CHECKS, *OPTIONAL, cwd=tmp_path, env=env)
    assert checked.returncode == 0, checked.stderr
    facts = json.loads(checked.stdout.splitlines()[-1])
    assert "site-packages" in facts["package"]  # the wheel, not the copy
    assert facts["present"] == []
    assert set(facts["helps"].values()) == {0}, facts["helps"]
    assert (facts["compiled"], facts["qp_backend"]) == (False, "bvls")
    assert facts["status"] == {"pan": "exact", "qp": "exact"}
    for name, error in facts["error"].items():
        assert error <= 1e-6 * facts["size"], name
    assert _run(bin_dir / "pan-fmu", "--help", cwd=tmp_path, env=env).returncode == 0

    exported = _run(bin_dir / "pan-fmu", "export", "allocator",
                    src / "examples" / "vehicles" / "hexacopter.toml", "--out", tmp_path / "fmu",
                    cwd=tmp_path, env=env)
    assert exported.returncode == 0, exported.stderr
    assert [p.suffix for p in (tmp_path / "fmu").iterdir()] == [".fmu"]

    built = _run(python, "-c", BUILD_SCALAR, src, tmp_path / "build", cwd=tmp_path, env=env)
    assert built.returncode == 0, built.stderr
    out = tmp_path / "run"
    ran = _run(bin_dir / "pan-fmu", "run", "scalar", "--stop-time", "5", "--build-dir",
               tmp_path / "build", "--out", out, cwd=tmp_path, env=env)
    assert ran.returncode == 0, ran.stderr
    assert "Traceback" not in ran.stderr
    result = read_csv(out / "result.csv")
    assert result["time"][-1] == pytest.approx(5.0)
    # the master's steps ran compiled: the wheel carries stepper.c, compiled beside it
    steppers = list((Path(facts["package"]).parent / "cosim" / "__pycache__").glob("stepper-*.so"))
    assert len(steppers) == 1, steppers
    assert (out / "report.md").is_file()
    assert list(out.glob("*.png"))  # matplotlib comes with python-control

    for argv, message in (
        (["campaign", "scalar", "--out", tmp_path / "campaign"],
         "pan-fmu campaign needs Dask: pip install 'pan-fmu[campaign]'"),
        (["bench"], "pan-fmu bench needs DAQP: pip install 'pan-fmu[qp]'"),
    ):
        refused = _run(bin_dir / "pan-fmu", *argv, cwd=tmp_path, env=env)
        assert (refused.returncode, refused.stderr.strip()) == (2, message)
    # pan-fmu build builds the checkout's models: not in a wheel, and it says so
    unbuilt = _run(bin_dir / "pan-fmu", "build", "--out", tmp_path / "none", cwd=tmp_path,
                   env=env)
    assert unbuilt.returncode == 1
    assert "pip install -e" in unbuilt.stderr
