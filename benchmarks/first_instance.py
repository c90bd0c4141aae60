"""First-instance time of the FMUs in the plain C host: dlopen to the end of the first fmi2DoStep.

    .venv/bin/python benchmarks/first_instance.py [--repeats 5] [--fmus Allocator_n3m6 ...]

Each FMU of ``build/fmus`` (``make build``) is unpacked with ``unzip`` and run for one step by
``tests/native/host.c`` (``--first``), with an empty environment, ``--repeats`` times in each of
these cases (the median and the range are printed):

* ``writable``: unpacked and run by this account (root), the FMU's own folder writable;
* ``read-only, no home``: unpacked by root, run as ``nobody`` with ``HOME=/nonexistent``
  (needs root, ``setpriv`` and ``unshare``; see ``tests/other_user.py``): the FMU can write
  nowhere and loads the kernels it carries in place;
* ``uncompiled``: writable, with ``PAN_FMU_JIT=0`` (no numba at all).

The time covers starting Python, importing NumPy, SciPy and the package, loading the kernels
and the first step. The first run of each case is counted (the FMU's folder is fresh; Python
writes its bytecode there in the writable cases).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from other_user import open_folder, other_user_skip, run_as_other_user, unpacked  # noqa: E402
from test_native_hosts import EMPTY_ENV, Run, compile_host  # noqa: E402

NO_HOME = {"PATH": "/usr/bin:/bin", "HOME": "/nonexistent"}


def first_seconds(command: list[str], first: Path, other_user: bool, reachable: list,
                  env: dict[str, str]) -> float:
    """One run of the host: seconds from its dlopen to the end of the first step."""
    first.unlink(missing_ok=True)
    if other_user:
        done = run_as_other_user(command, reachable, env)
    else:
        done = subprocess.run(command, capture_output=True, text=True, env=env, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{command}: exit {done.returncode}: {done.stderr[-1500:]}")
    return int(first.read_text().split()[1]) * 1e-9


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs per case (default 5)")
    parser.add_argument("--fmus", nargs="+", default=["Allocator_n3m6", "SupplyVessel",
                                                       "ScalarPlant"])
    args = parser.parse_args()
    skip = other_user_skip()
    print("| FMU | case | median (s) | range (s) |")
    print("|---|---|---:|---|")
    with tempfile.TemporaryDirectory(prefix="panfmu_first_") as scratch:
        place = open_folder(Path(scratch))
        host = compile_host(open_folder(place / "bin") / "host")
        out = open_folder(place / "out", owner=skip is None)
        for name in args.fmus:
            fmu = ROOT / "build" / "fmus" / f"{name}.fmu"
            cases = [("writable", False, EMPTY_ENV), ("uncompiled", False,
                                                       {**EMPTY_ENV, "PAN_FMU_JIT": "0"})]
            if skip is None:
                cases.insert(1, ("read-only, no home", True, NO_HOME))
            for case, other_user, env in cases:
                unzip = unpacked(fmu, place / f"{name}_{case[:4]}")
                spec = Run(fmu, unzip, steps=1).spec(place / f"{name}.txt")
                first = out / "first.txt"
                command = [str(host), "--first", str(first), str(spec)]
                times = [first_seconds(command, first, other_user,
                                       [place, sys.prefix, sys.base_prefix], env)
                         for _ in range(args.repeats)]
                print(f"| {name} | {case} | {statistics.median(times):.2f} | "
                      f"{min(times):.2f} to {max(times):.2f} |", flush=True)
        if skip is not None:
            print(f"(read-only case not run: {skip})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
