"""Campaign throughput: runs per second with 1 and 2 Dask workers, and the speed-up.

    .venv/bin/python benchmarks/campaign.py [--scenario vessel] [--runs 24] [--repeats 2]

Each worker count gets a fresh LocalCluster (one thread per worker process), warmed up by one run
on every worker (imports, compilation, FMU unpacking), then the same campaign, written to its own
temporary ``summary.csv`` as in ``pan-fmu campaign``. The table gives the wall time of the
campaign, runs per second, the median and p99 of the per-run times measured on the workers, the
share of the wall time the workers spent in runs (below 100 %: scheduling overhead; per-run times
that grow with the workers: the cores are shared with something else), and the rate over the best
one-worker rate. The worker counts alternate ``--repeats`` times and the last line gives the
speed-up of the best rates, the least disturbed by other jobs on the machine. Goal: at least 1.7
with two workers on two cores.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from pan_fmu.campaign.config import default_config
from pan_fmu.campaign.engine import dask_client, run_pending
from pan_fmu.campaign.runners import make_runner
from pan_fmu.campaign.sampling import draw_runs
from pan_fmu.campaign.store import SummaryStore
from pan_fmu.campaign.task import execute


def measure(config, workers: int) -> dict[str, float]:
    """Run ``config`` on ``workers`` local workers; return its timings."""
    runner = make_runner(config)
    specs = draw_runs(config)
    with tempfile.TemporaryDirectory(prefix="pan_fmu_bench_") as out, \
            dask_client(workers) as client:
        client.wait_for_workers(workers)
        warm = [client.submit(execute, specs[0], runner, pure=False, workers=[w])
                for w in client.scheduler_info()["workers"]]
        client.gather(warm)
        store = SummaryStore(out, config.to_dict(), runner.metric_names)
        start = time.perf_counter()
        failed = run_pending(client, specs, runner, store, progress=False)
        wall = time.perf_counter() - start
        per_run = np.array([float(r["wall_s"]) for r in store.rows()])
    return {"workers": workers, "runs": len(specs), "failed": failed, "wall": wall,
            "rate": len(specs) / wall, "median": float(np.median(per_run)),
            "p99": float(np.quantile(per_run, 0.99)),
            "busy": float(per_run.sum()) / (wall * workers)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="vessel", choices=("scalar", "vessel"))
    parser.add_argument("--runs", type=int, default=24, help="fault cases (default 24)")
    parser.add_argument("--allocators", default="pan", help="comma-separated (default pan)")
    parser.add_argument("--stop-time", type=float, default=139.25,
                        help="simulated s per run (default 139.25: 500 vessel steps)")
    parser.add_argument("--runner", default="cosim", choices=("cosim", "loop"))
    parser.add_argument("--repeats", type=int, default=2,
                        help="measurements per worker count, alternated (default 2)")
    args = parser.parse_args()
    config = default_config(args.scenario, runs=args.runs, seed=1, stop_time=args.stop_time,
                            allocators=tuple(args.allocators.split(",")), runner=args.runner)
    rows = [measure(config, workers) for _ in range(args.repeats) for workers in (1, 2)]
    best = {w: max(r["rate"] for r in rows if r["workers"] == w) for w in (1, 2)}
    print(f"campaign benchmark: {args.scenario}, runner {args.runner}, {rows[0]['runs']} runs of "
          f"{config.stop_time:g} s, allocators {args.allocators}")
    print("| workers | runs | failed | wall [s] | runs/s | per run median [s] | p99 [s] | "
          "workers busy | speed-up |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        print(f"| {r['workers']} | {r['runs']} | {r['failed']} | {r['wall']:.2f} | "
              f"{r['rate']:.3f} | {r['median']:.3f} | {r['p99']:.3f} | {r['busy']:.0%} | "
              f"{r['rate'] / best[1]:.2f} |")
    print(f"speed-up, best of {args.repeats} each: {best[2] / best[1]:.2f} "
          f"({best[1]:.3f} -> {best[2]:.3f} runs/s)")


if __name__ == "__main__":
    main()
