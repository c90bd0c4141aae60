"""Every script in ``examples/`` runs to completion on a short stop time.

The contract of an example script (README "Command line"): ``python examples/<name>.py
--stop-time T --out DIR`` runs from the repository's root, uses ``build/`` as ``make build``
leaves it, writes only under DIR, and exits with status 0. Data files in examples/ (campaign
configurations...) are not scripts and are not run here.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "examples").glob("*.py"))
STOP_TIME = "3"


def test_there_are_examples():
    names = {p.name for p in SCRIPTS}
    assert {"run_vessel.py", "compare_scalar.py", "allocator_fmu.py"} <= names


@pytest.mark.parametrize("script", SCRIPTS, ids=[p.name for p in SCRIPTS])
def test_example_runs(script, tmp_path):
    process = subprocess.run(
        [sys.executable, str(script), "--stop-time", STOP_TIME, "--out", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )
    assert process.returncode == 0, process.stderr[-3000:]
    assert process.stdout.strip(), "an example prints what it shows"
    assert "Traceback" not in process.stderr
