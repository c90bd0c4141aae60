"""Wall time and real-time factor of each scenario through each co-simulation engine.

Engines, on the ``.ssp`` archive of ``pan-fmu build`` (or one built on the fly), packed for the
engine's algorithm (the allocator's ``measurement_delay``: 1 under Gauss-Seidel, 3 under Jacobi,
the in-process loop's):

* ``ours``: :func:`pan_fmu.cosim.simulate`, Jacobi and Gauss-Seidel; ``ours-py``, the same
  with its steps in Python (``PAN_FMU_NATIVE_MASTER=0``: as where no C compiler is found);
* ``libcosim``: :func:`pan_fmu.cosim.libcosim.simulate_libcosim` (Jacobi, its fixed-step
  algorithm, a time-series observer on every output);
* ``fmpy``: ``fmpy.ssp.simulation.simulate_ssp`` (Jacobi-like, connectors started at 0, the
  SSD's parameter values ignored: it runs, it does not compute the same numbers);
* ``loop``: :func:`pan_fmu.loop.simulate_loop`, the same library blocks with no FMI.

Every run is timed end to end (archive to result, FMU unpacking and loading included) in a
fresh process whose Python modules are imported, and whose compiled kernels are loaded, before
the clock starts, so no engine inherits another's caches or pays for imports. The engines take
turns (each repeat runs every engine once), so that a slow spell of a shared machine falls on
all of them alike rather than on one engine's runs; the table gives the medians of
``--repeats`` runs of the wall time, the real-time factor (simulated time / wall
time), the CPU time of the process (all threads; on a shared machine a fairer comparison than
wall time) and its ratios to libcosim and
to the in-process loop. The set-up (unpacking, loading, initialising: a run of one
communication step) is then taken off each engine's wall and CPU time, and the last two
columns compare what is left, the cost of the steps, with the loop's. Usage::

    .venv/bin/python benchmarks/cosim.py [--repeats 3] [--stop-time S] [--scenarios scalar vessel]
"""

from __future__ import annotations

import argparse
import atexit
import multiprocessing
import os
import shutil
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _warm() -> None:
    """Import what every engine uses and load the kernels, so that no run is timed doing it."""
    import fmpy.ssp.simulation  # noqa: F401
    import libcosimpy.CosimExecution  # noqa: F401

    import pan_fmu.cosim.libcosim  # noqa: F401
    import pan_fmu.fmi.allocator_slave  # noqa: F401
    from pan_fmu.loop import simulate_loop

    for scenario in ("scalar", "vessel"):  # numba loads the compiled kernels on their first call
        simulate_loop(scenario, "pan", stop_time=1.0)
    # the first LAPACK calls wake OpenBLAS's worker threads, which then spin for about 0.1 s
    # of CPU before they sleep: not in the timed run
    time.sleep(0.5)


def _timed(engine: str, ssp: str, scenario: str, stop: float,
           algorithm: str) -> tuple[float, float]:
    """Wall and CPU time (s, all threads) of one run, measured in the worker process."""
    from pan_fmu.fmi import teardown

    teardown.guard()  # the worker ends before PythonFMU's native teardown (pan_fmu.fmi.teardown)
    teardown.set_exit_status(0)
    _warm()
    if engine == "ours-py":
        os.environ["PAN_FMU_NATIVE_MASTER"] = "0"  # read on the master's first run
    start, cpu = time.perf_counter(), time.process_time()
    if engine in ("ours", "ours-py"):
        from pan_fmu.cosim import simulate

        simulate(ssp, stop_time=stop, algorithm=algorithm)
    elif engine == "libcosim":
        from pan_fmu.cosim.libcosim import simulate_libcosim

        simulate_libcosim(ssp, stop_time=stop)
    elif engine == "fmpy":
        from fmpy.ssp.simulation import simulate_ssp

        simulate_ssp(ssp, stop_time=stop, step_size=_default_step(ssp))
    else:
        from pan_fmu.loop import simulate_loop

        simulate_loop(scenario, "pan", algorithm=algorithm, stop_time=stop)
    return time.perf_counter() - start, time.process_time() - cpu


def _isolated(function, *args):
    """``function(*args)`` in a fresh spawned process."""
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=context) as pool:
        return pool.submit(function, *args).result()


def _default_step(ssp: str) -> float:
    """The archive's communication step (s)."""
    from pan_fmu.cosim.archive import unpacked
    from pan_fmu.cosim.system import read_ssp

    with unpacked(ssp) as folder:
        return read_ssp(ssp, folder).step_size


def _archives(build: Path) -> dict[tuple[str, str], Path]:
    """``(scenario, algorithm) -> archive``: ``build/<scenario>.ssp`` (``pan-fmu build``'s, its
    allocator's ``measurement_delay`` that of Gauss-Seidel) for Gauss-Seidel, and the same FMUs
    packed for Jacobi (``measurement_delay`` 3) in a temporary folder, so that every engine's
    allocator pairs each y with the command that produced it, as the in-process loop of the
    same algorithm does; all built into a temporary folder when ``build`` has none."""
    from pan_fmu.cosim.scenario_systems import pack_scenarios

    folder = Path(tempfile.mkdtemp(prefix="pan_fmu_bench_"))
    atexit.register(shutil.rmtree, folder, True)
    fmus = build / "fmus"
    found = {(name, "gauss-seidel"): build / f"{name}.ssp" for name in ("scalar", "vessel")}
    if not (all(p.is_file() for p in found.values()) and fmus.is_dir()):
        from pan_fmu.build import build_all

        fmus = folder / "fmus"
        build_all(fmus)
        found = {(p.stem, "gauss-seidel"): p
                 for p in pack_scenarios(fmus, folder / "gauss-seidel", "gauss-seidel")}
    return found | {(p.stem, "jacobi"): p
                    for p in pack_scenarios(fmus, folder / "jacobi", "jacobi")}


ENGINES = [("ours", "jacobi"), ("ours", "gauss-seidel"), ("ours-py", "gauss-seidel"),
           ("libcosim", "jacobi"),
           ("fmpy", "jacobi"), ("loop", "jacobi"), ("loop", "gauss-seidel")]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per engine (median)")
    parser.add_argument("--stop-time", type=float, default=None,
                        help="simulated time (s) of every run; default: each scenario's")
    parser.add_argument("--scenarios", nargs="+", default=["scalar", "vessel"])
    parser.add_argument("--build", type=Path, default=ROOT / "build")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")

    from pan_fmu.scenarios import SCENARIOS

    archives = _archives(args.build)
    rows = []
    for scenario in args.scenarios:
        model = SCENARIOS[scenario]()
        stop = model.step * round((args.stop_time or model.stop_time) / model.step)
        runs = {key: [] for key in ENGINES}
        setups = {key: [] for key in ENGINES}
        failed = set()
        for _ in range(args.repeats):  # round robin: a slow spell of the machine hits all alike
            for engine, algorithm in ENGINES:
                if (engine, algorithm) in failed:
                    continue
                archive = str(archives[scenario, algorithm])
                try:
                    runs[engine, algorithm].append(
                        _isolated(_timed, engine, archive, scenario, stop, algorithm))
                    setups[engine, algorithm].append(
                        _isolated(_timed, engine, archive, scenario, model.step, algorithm))
                except Exception as error:  # an engine that cannot run this archive
                    print(f"{scenario} {engine}: cannot run ({error})", file=sys.stderr)
                    failed.add((engine, algorithm))
        times = {key: _medians(runs[key], setups[key]) if key not in failed else None
                 for key in ENGINES}
        rows += [(scenario, stop, engine, algorithm, t, times)
                 for (engine, algorithm), t in times.items()]
    _print(rows)
    return 0


def _medians(runs: list[tuple[float, float]], setups: list[tuple[float, float]]
             ) -> tuple[float, float, float, float]:
    """Medians of the runs' wall and CPU times and of the set-ups' wall and CPU times."""
    return (statistics.median(w for w, _ in runs), statistics.median(c for _, c in runs),
            statistics.median(w for w, _ in setups), statistics.median(c for _, c in setups))


def _print(rows) -> None:
    header = (f"{'scenario':8} {'engine':9} {'algorithm':12} {'sim [s]':>8} {'wall [s]':>9} "
              f"{'RTF':>7} {'CPU [s]':>8} {'CPU/libcosim':>13} {'CPU/loop':>9} "
              f"{'set-up wall/CPU [s]':>20} {'steps wall/loop':>16} {'steps CPU/loop':>15}")
    print(header)
    print("-" * len(header))
    for scenario, stop, engine, algorithm, t, times in rows:
        if t is None:
            print(f"{scenario:8} {engine:9} {algorithm:12} {stop:8.1f} {'-':>9}")
            continue
        wall, cpu, setup_wall, setup_cpu = t
        libcosim = times.get(("libcosim", "jacobi"))
        loop = times.get(("loop", algorithm)) or times.get(("loop", "jacobi"))
        ratio_l = f"{cpu / libcosim[1]:13.2f}" if libcosim else f"{'-':>13}"
        ratio_p = f"{cpu / loop[1]:9.2f}" if loop else f"{'-':>9}"
        steps = (f"{(wall - setup_wall) / (loop[0] - loop[2]):16.2f} "
                 f"{(cpu - setup_cpu) / (loop[1] - loop[3]):15.2f}"
                 if loop else f"{'-':>16} {'-':>15}")
        setup = f"{setup_wall:.3f}/{setup_cpu:.3f}"
        print(f"{scenario:8} {engine:9} {algorithm:12} {stop:8.1f} {wall:9.3f} {stop / wall:7.1f} "
              f"{cpu:8.3f} {ratio_l} {ratio_p} {setup:>20} {steps}")


if __name__ == "__main__":
    sys.exit(main())
