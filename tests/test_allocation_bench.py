"""The Table II benchmark runs, small, and prints its table (timings are printed, not asserted)."""

import subprocess
import sys
from pathlib import Path

from pan_fmu.cli import main

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["--faults", "2", "--sizes", "2", "--demands", "8", "--repeat", "1", "--no-compile-time"]


def test_benchmark_script_prints_table_ii():
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "allocation.py"), *SMALL],
                          capture_output=True, text=True, check=True)
    out = proc.stdout
    for row in ("| pan |", "| pan (literal) |", "| pinv |", "| rpi |", "| direct (HiGHS) |",
                "| qp (DAQP) |", "| raw DAQP solve of (44) |", "| raw HiGHS solve (Bodson LP) |"):
        assert out.count(row) == 2, row  # one row in each problem set
    assert "| 0.5804 |" in out and "| 11.1 |" in out and "| 10.4 |" in out  # the paper's figures
    assert "PAN median / raw DAQP median" in out


def test_bench_command_rejects_bad_counts(capsys):
    assert main(["bench", "--demands", "0", "--no-compile-time"]) == 2
    assert "--demands" in capsys.readouterr().err
