"""Every script in ``examples/`` runs to completion on a short stop time.

The contract of an example script (README "Command line"): ``python examples/<name>.py
--stop-time T [--out DIR]`` runs from the repository's root, uses ``build/`` as ``make build``
leaves it, writes files only under DIR if it writes any (``--out`` is passed to the scripts
whose source declares it), prints what it shows and exits with status 0. Data files in
examples/ (campaign configurations...) are not scripts and are not run here.

The scripts run with the user's environment: the installed package runs its compiled kernels,
and the FMUs load the kernels' cache they carry (:mod:`pan_fmu.compiled`).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from pan_fmu.experiment.settings import RunSettings
from pan_fmu.loop import simulate_loop

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "examples").glob("*.py"))
STOP_TIME = "3"
#: scripts that run many co-simulations even on a short stop time
SLOW = {"compare_scalar.py"}


def test_there_are_examples():
    names = {p.name for p in SCRIPTS}
    assert {"run_vessel.py", "compare_scalar.py", "allocator_fmu.py", "vehicle_fmu.py"} <= names


def check_allocator_fmu(out: str, folder: Path) -> None:
    """The printed bound check and statuses are those of the CSV the script writes."""
    rows = read_csv(folder / "allocator.csv")
    u = np.column_stack([rows[f"u[{j}]"] for j in range(1, 7)])
    (printed,) = re.findall(r"max \|u\| = ([0-9.]+) \(bound 1\)", out)
    assert float(printed) == pytest.approx(np.abs(u).max(), abs=1e-6) and np.abs(u).max() <= 1.0
    assert f"statuses seen: {sorted(set(rows['status'].astype(int).tolist()))}" in out
    assert "statuses seen: [0, 1]" in out  # the demand outgrows the thrusters


def check_run_vessel(out: str, folder: Path) -> None:
    """The printed final pose is the library loop's for the same settings."""
    loop = simulate_loop(RunSettings("vessel", "pan", seed=7, stop_time=3.0).model, "pan")
    assert f"t = {loop['time'][-1]:.4g} s" in out
    for k, axis in enumerate(("x [L]", "y [L]", "psi [rad]")):
        assert f"{axis:10s} eta = {loop[f'plant.eta[{k + 1}]'][-1]:8.4f}" in out, axis
    assert re.search(r"^\| pan \| .* \| 0 \| 0 \|", out, re.MULTILINE)  # no violation
    assert all(f"wrote {folder}/{n}.png" in out for n in ("positions", "thrusts", "estimates"))


def check_compare_scalar(out: str, folder: Path) -> None:
    for label in ("pan", "direct", "qp"):
        for pe in ("on", "off"):
            assert f"| {label} (PE {pe}) |" in out
    assert out.count("wrote ") == len(list(folder.glob("*.png"))) >= 4


def check_closed_loop_summary(out: str, folder: Path) -> None:
    for name in ("scalar", "vessel"):
        assert f"{name}: PAN + RLS, null-space excitation on/off" in out
        table = out.split(f"{name}: allocators side by side")[1].split("\n\n")[0]
        header, *rows = (re.split(r"\s{2,}", line.strip()) for line in table.splitlines()[1:])
        cells = {row[0]: dict(zip(header, row[1:], strict=True)) for row in rows}
        assert list(cells) == ["pan", "pinv", "rpi", "direct", "qp"]
        assert all(c["violations"] == c["max excess"] == "0" for c in cells.values()), cells
    assert re.search(r"seed 1 twice +True", out) and re.search(r"seed 1 vs 2 +False", out)


def check_vehicle_fmu(out: str, folder: Path) -> None:
    """The exported hexacopter FMU flies: the table's rows, bounds and the final estimate."""
    assert (folder / "Hexacopter.fmu").is_file()
    rows = re.findall(r"^ *([0-9.]+) +([0-9.]+) +([0-3])  \[([0-9. ]+)\]$", out, re.MULTILINE)
    assert [float(t) for t, *_ in rows] == [0.01, 1.01, 2.01, 3.0]
    error, status, w_hat = float(rows[-1][1]), rows[-1][2], rows[-1][3].split()
    assert error < 0.2 and status in "01" and len(w_hat) == 6  # near the set-point at 3 s
    assert "u stayed within [0, 1]" in out
    (final,) = re.findall(r"final w_hat\[2\] = ([0-9.]+)", out)
    assert float(final) == pytest.approx(float(w_hat[1]), abs=0.005)  # the table shows 2 digits


def check_cosimulate_own_fmus(out: str, folder: Path) -> None:
    """The own plant and controller, built and validated, fly with the exported allocator
    under Gauss-Seidel: every row, no warning, u within its bounds."""
    assert "built HexacopterPlant.fmu HexacopterController.fmu Hexacopter.fmu" in out
    assert (folder / "hexacopter.ssp").is_file()
    (low, high), = re.findall(r"gauss-seidel: completed, 301 rows, 0 warnings; u within "
                              r"\[([0-9.]+), ([0-9.]+)\]", out)
    assert 0.0 <= float(low) <= float(high) <= 1.0
    assert "measurement delay found: 1" in out  # the FMU's default finds it
    altitude = [float(a) for a in re.findall(r"^ *[0-9.]+ +(-?[0-9.]+) +[0-3]  \[", out,
                                             re.MULTILINE)]
    assert len(altitude) == 4 and altitude[0] == 0.0 and 0.5 < altitude[-1] < 1.5


#: script -> the check of what it prints (and of the files it says it wrote)
CHECKS = {"allocator_fmu.py": check_allocator_fmu, "run_vessel.py": check_run_vessel,
          "compare_scalar.py": check_compare_scalar,
          "closed_loop_summary.py": check_closed_loop_summary, "vehicle_fmu.py": check_vehicle_fmu,
          "cosimulate_own_fmus.py": check_cosimulate_own_fmus}


def test_every_example_has_a_check():
    assert {p.name for p in SCRIPTS} == set(CHECKS)


@pytest.mark.parametrize("script", [
    pytest.param(p, id=p.name, marks=[pytest.mark.slow] if p.name in SLOW else [])
    for p in SCRIPTS
])
def test_example_runs(script, tmp_path):
    argv = [sys.executable, str(script), "--stop-time", STOP_TIME]
    if '"--out"' in script.read_text(encoding="utf-8"):
        argv += ["--out", str(tmp_path)]
    process = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert process.returncode == 0, process.stderr[-3000:]
    assert "Traceback" not in process.stderr
    CHECKS[script.name](process.stdout, tmp_path)
