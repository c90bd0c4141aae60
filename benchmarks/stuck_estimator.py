"""Identification of stuck and lost actuators by each estimator, over a campaign's fault cases.

Every run of the campaign (its cases x its allocators) is simulated in process
(:func:`pan_fmu.loop.simulate_loop`, which the co-simulation reproduces) once per estimator, and
measured per fault with :func:`pan_fmu.metrics.summarize`: the time until every w_hat (0 for a
stuck actuator) and every position s_hat are within the scenario's tolerance for good, until
the next fault. The tables give, per kind of fault, the share identified within ``--within`` s,
the faults never identified in their window and the distribution of the times; then the final
error of the estimates (``w err final``) over the runs with a stuck actuator and over those
with losses only, and the final position error of each stuck actuator.

Usage::

    python benchmarks/stuck_estimator.py                          # the vessel campaign, ~8 min
    python benchmarks/stuck_estimator.py --runs 10 --workers 2    # its first 10 cases
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from pan_fmu.adaptation.estimation import ESTIMATORS
from pan_fmu.campaign.config import load_config
from pan_fmu.campaign.runners import scenario_of
from pan_fmu.campaign.sampling import RunSpec, draw_runs
from pan_fmu.loop import simulate_loop
from pan_fmu.metrics import columns, summarize


def measure(job: tuple[RunSpec, str]) -> dict:
    """One run under one estimator: per fault its kind, identification time, position error."""
    spec, estimator = job
    scenario = scenario_of(dataclasses.replace(spec, estimator=estimator))
    result = simulate_loop(scenario, spec.allocator)
    summary = summarize(result, scenario)
    s_hat = columns(result, "allocator.s_hat")[-1]
    faults = sorted(spec.faults, key=lambda f: f.time)
    instants = np.unique([f.time for f in faults]).tolist()  # the schedule's rows, one per time
    return {
        "kinds": [f.kind for f in faults],
        "identified": [summary.get(f"identified {instants.index(f.time) + 1} (s)", np.nan)
                       for f in faults],
        "position errors": [abs(s_hat[f.actuator - 1] - f.value) for f in faults
                            if f.kind == "stuck"],
        "w err final": summary["w err final"],
    }


def _quantiles(values) -> str:
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return "- | - | -"
    return " | ".join(f"{np.quantile(values, q, method='inverted_cdf'):.3g}"
                      for q in (0.5, 0.9, 1.0))


def tables(results: dict[str, list[dict]], within: float) -> str:
    """The markdown tables of the measurements of each estimator."""
    lines = [f"| estimator | faults | identified within {within:g} s | never | time median | "
             "p90 | max [s] |", "|---|---|---:|---:|---:|---:|---:|"]
    for estimator, runs in results.items():
        for kind in ("stuck", "effectiveness"):
            times = np.array([t for r in runs for k, t in zip(r["kinds"], r["identified"],
                                                               strict=True) if k == kind])
            if times.size:
                lines.append(f"| {estimator} | {kind} ({times.size}) | "
                             f"{np.mean(times <= within):.0%} | "
                             f"{np.count_nonzero(np.isinf(times))} | {_quantiles(times)} |")
    lines += ["", "| estimator | runs | w err final median | p90 | max | above 0.1 |",
              "|---|---|---:|---:|---:|---:|"]
    for estimator, runs in results.items():
        for label, keep in (("with a stuck actuator", True), ("losses only", False)):
            errors = [r["w err final"] for r in runs if ("stuck" in r["kinds"]) == keep]
            if errors:
                lines.append(f"| {estimator} | {label} ({len(errors)}) | {_quantiles(errors)} | "
                             f"{sum(e > 0.1 for e in errors)} |")
    lines += ["", "| estimator | stuck actuators | final position error median | p90 | max | "
              "above 0.1 |", "|---|---|---:|---:|---:|---:|"]
    for estimator, runs in results.items():
        errors = [e for r in runs for e in r["position errors"]]
        if errors:
            lines.append(f"| {estimator} | {len(errors)} | {_quantiles(errors)} | "
                         f"{sum(e > 0.1 for e in errors)} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="examples/campaign_vessel.toml",
                        help="the campaign whose cases are run (default: the vessel campaign)")
    parser.add_argument("--runs", type=int, default=None,
                        help="only the first RUNS cases (default: all of the campaign's)")
    parser.add_argument("--estimators", default=",".join(ESTIMATORS),
                        help="comma-separated, of " + ", ".join(ESTIMATORS))
    parser.add_argument("--within", type=float, default=100.0,
                        help="the identification time that counts (s), default 100")
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    args = parser.parse_args(argv)
    estimators = args.estimators.split(",")
    unknown = sorted(set(estimators) - set(ESTIMATORS))
    if unknown or args.workers < 1 or (args.runs is not None and args.runs < 1):
        parser.error(f"--estimators must name {', '.join(ESTIMATORS)}; --workers and --runs "
                     f"must be >= 1 (got {args.estimators!r}, {args.workers}, {args.runs})")
    config = load_config(args.config, runs=args.runs)
    specs = [s for s in draw_runs(config) if s.faults]
    results = {}
    with ProcessPoolExecutor(args.workers) as pool:
        for estimator in estimators:
            results[estimator] = list(pool.map(measure, [(s, estimator) for s in specs]))
    print(f"{args.config}: {len(specs)} runs with faults ({config.runs} cases x "
          f"{', '.join(config.allocators)}), in-process loop\n")
    print(tables(results, args.within))
    return 0


if __name__ == "__main__":
    sys.exit(main())
