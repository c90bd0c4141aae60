"""The co-simulation's steps against the in-process loop's, run after run in one process.

``benchmarks/cosim.py`` times each engine in fresh processes, which is fair to every engine but
exposes the ratio of two medians to the machine's slow spells (a shared virtual machine runs
the same work 10 to 40 % slower for seconds at a time). Here, in one process with the modules
imported and the kernels loaded, each round times the in-process loop, our master's run of the
scenario's archive and its set-up (a run of one communication step) one right after the
other, so that the three fall in the same spell; each round gives the ratio of the
co-simulation's steps (run less set-up) to the loop, and the table gives the median and the
range over the rounds, per scenario and algorithm. Usage::

    .venv/bin/python benchmarks/cosim_paired.py [--rounds 7] [--scenarios scalar vessel]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from cosim import ROOT, _archives, _warm


def paired(scenario: str, archive: str, algorithm: str, rounds: int
           ) -> tuple[float, float, float, list[float]]:
    """Median loop, co-simulation and set-up wall times (s) and the rounds' step ratios."""
    from pan_fmu.cosim import simulate
    from pan_fmu.loop import simulate_loop
    from pan_fmu.scenarios import SCENARIOS

    step = SCENARIOS[scenario]().step
    loops, runs, setups = [], [], []
    for _ in range(rounds):
        for times, run in ((loops, lambda: simulate_loop(scenario, "pan", algorithm=algorithm)),
                           (runs, lambda: simulate(archive, algorithm=algorithm)),
                           (setups, lambda: simulate(archive, stop_time=step,
                                                     algorithm=algorithm))):
            start = time.perf_counter()
            run()
            times.append(time.perf_counter() - start)
    ratios = sorted((run - setup) / loop for loop, run, setup in zip(loops, runs, setups,
                                                                     strict=True))
    return statistics.median(loops), statistics.median(runs), statistics.median(setups), ratios


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7, help="rounds per scenario and algorithm")
    parser.add_argument("--scenarios", nargs="+", default=["scalar", "vessel"])
    parser.add_argument("--build", type=Path, default=ROOT / "build")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error("--rounds must be >= 1")
    archives = _archives(args.build)
    _warm()
    print(f"{'scenario':8} {'algorithm':12} {'loop [s]':>9} {'co-sim [s]':>11} "
          f"{'set-up [s]':>11} {'steps/loop median':>18} {'range':>12}")
    for scenario in args.scenarios:
        for algorithm in ("gauss-seidel", "jacobi"):
            loop, run, setup, ratios = paired(scenario, str(archives[scenario, algorithm]),
                                              algorithm, args.rounds)
            print(f"{scenario:8} {algorithm:12} {loop:9.3f} {run:11.3f} {setup:11.3f} "
                  f"{statistics.median(ratios):18.2f} {ratios[0]:5.2f}-{ratios[-1]:<5.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
