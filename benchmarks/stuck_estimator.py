"""Identification of stuck and lost actuators by each estimator, over a campaign's fault cases.

Every run of the campaign (its cases x its allocators) is simulated in process
(:func:`pan_fmu.loop.simulate_loop`, which the co-simulation reproduces) once per estimator, and
measured per fault in two ways, each time until the estimates are within the scenario's
tolerance for good, until the next fault: ``run`` (:func:`pan_fmu.metrics.summarize`'s
``identified k``) waits for every w_hat (0 for a stuck actuator) and every position s_hat of
the run, ``own`` (:func:`pan_fmu.metrics.actuator_identification_times`) for the faulty
actuator's own w_hat_j and s_hat_j only. The tables give, per kind of fault, the share
identified within ``--within`` s, the faults never identified in their window and the
distribution of the times, in both ways; then the final
error of the estimates (``w err final``) over the runs with a stuck actuator and over those
with losses only, and the final position error of each stuck actuator.

With ``--bias-drift`` the RLS's ``bias_drift`` replaces the scenario's: how fast the bias
estimate follows the current decides how far the healthy estimates sit below 1 (the table of
the loss-only runs). With ``--bias-frame earth`` the RLS models the bias in the earth frame
(``RLSSettings.bias_frame``: the current fixed in the earth frame, turned into the body frame
by the measured heading). ``--forgetting`` and ``--p-max`` replace the RLS's forgetting
factor and covariance bound (the fast RLS of the stuck estimator's too). ``--misses``
lists the stuck faults that their own estimates do not identify within ``--within`` s,
``--healthy-misses`` the loss-only runs whose healthy w_hat do not all end within 0.02 of 1.

``--oracle`` asks what limits the estimates by giving the estimator what it must otherwise
estimate (an experiment of this script, not an option of the library): ``no-current`` runs the
plant without the current (k_b = 0); ``true-current`` takes the current's true force k_b
J(psi)^T b (the plant's, averaged over the step as the observer's y is) out of y before the
allocator reads it, the RLS's bias estimate left as it is (it then has only the observer's
errors to follow); ``true-current-no-bias`` the same with no bias estimate. ``--loss-only``
runs only the runs whose faults are all losses of effectiveness.

Usage::

    python benchmarks/stuck_estimator.py                          # the vessel campaign, ~8 min
    python benchmarks/stuck_estimator.py --runs 10 --workers 2    # its first 10 cases
    python benchmarks/stuck_estimator.py --bias-drift 2 --estimators paper --workers 2
    python benchmarks/stuck_estimator.py --bias-frame earth --workers 2
    python benchmarks/stuck_estimator.py --estimators paper --loss-only --oracle true-current
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from pan_fmu.adaptation.estimation import BIAS_FRAMES, ESTIMATORS
from pan_fmu.campaign.config import load_config
from pan_fmu.campaign.runners import scenario_of
from pan_fmu.campaign.sampling import RunSpec, draw_runs
from pan_fmu.loop import simulate_loop
from pan_fmu.metrics import (
    actuator_identification_times,
    columns,
    fault_truth,
    faults_within,
    position_scale,
    summarize,
)
from pan_fmu.plants.vessel import rotation

ORACLES = ("none", "no-current", "true-current", "true-current-no-bias")


class CurrentRemoved:
    """The vessel's observer with the current's true force taken out of its y.

    The observer's y is the mean force over the step, B W u + k_b J(psi)^T b (the trapezoidal
    rule over nu); the mean of k_b J(psi)^T b at both ends of the step (the plant's state) is
    subtracted from it, so the estimator sees the thrust and the observer's own error only.
    """

    def __init__(self, observer, plant):
        self.observer, self.plant = observer, plant
        self.previous = self._current()

    def _current(self) -> np.ndarray:
        state = self.plant.state
        return self.plant.k_b * (rotation(state[2]).T @ state[6:9])

    @property
    def outputs(self):
        return self.observer.outputs

    def step(self, t: float, h: float, **inputs):
        out = self.observer.step(t, h, **inputs)
        now = self._current()
        y, self.previous = out.y - 0.5 * (self.previous + now), now
        return out._replace(y=y)


def with_oracle(scenario, oracle: str):
    """``scenario`` with the ``--oracle`` experiment ``oracle`` (:data:`ORACLES`)."""
    if oracle == "no-current":
        return scenario.replace(k_b=0.0)
    if oracle == "true-current-no-bias":
        scenario = scenario.replace(rls=dataclasses.replace(scenario.rls, estimate_bias=False))
    if oracle.startswith("true-current"):

        @dataclasses.dataclass(frozen=True)
        class TrueCurrent(type(scenario)):
            def blocks(self, allocator="pan", algorithm="gauss-seidel", **options):
                blocks = super().blocks(allocator, algorithm, **options)
                blocks["observer"] = CurrentRemoved(blocks["observer"], blocks["plant"])
                return blocks

        return TrueCurrent(**{f.name: getattr(scenario, f.name)
                              for f in dataclasses.fields(scenario)})
    return scenario


def measure(job: tuple[RunSpec, str, dict, str]) -> dict:
    """One run under one estimator (and the changes of its RLS settings, ``bias_drift`` or
    ``bias_frame``, and the ``--oracle`` experiment): per fault its kind, identification times
    and position error; the final errors of the healthy and of the faulty actuators' w_hat (0
    the target of a stuck one)."""
    spec, estimator, changes, oracle = job
    scenario = scenario_of(dataclasses.replace(spec, estimator=estimator))
    if changes:
        scenario = scenario.replace(rls=dataclasses.replace(scenario.rls, **changes))
    scenario = with_oracle(scenario, oracle)
    result = simulate_loop(scenario, spec.allocator)
    summary = summarize(result, scenario)
    within = faults_within(scenario.faults.times, result["time"], scenario.step)
    own = actuator_identification_times(result, within, scenario.identification_tol,
                                        scenario.faults, position_scale(scenario))
    w_hats, s_hats = columns(result, "allocator.w_hat"), columns(result, "allocator.s_hat")
    s_hat = s_hats[-1]
    w_error = np.abs(w_hats[-1] - fault_truth(scenario.faults, result["time"][-1:])[0][0])
    faulty = np.zeros(w_error.size, dtype=bool)
    faulty[[f.actuator - 1 for f in spec.faults]] = True
    faults = sorted(spec.faults, key=lambda f: f.time)
    instants = np.unique([f.time for f in faults]).tolist()  # the schedule's rows, one per time
    rows = [instants.index(f.time) for f in faults]
    ends = [np.searchsorted(result["time"], instants[k + 1]) - 1 if k + 1 < len(instants)
            else result["time"].size - 1 for k in rows]  # the last row of each fault's window
    return {
        "run": spec.run_id,
        "faults": faults,
        "kinds": [f.kind for f in faults],
        "identified": [summary.get(f"identified {k + 1} (s)", np.nan) for k in rows],
        "own": [own[k][f.actuator - 1] if k < len(own) else np.nan
                for k, f in zip(rows, faults, strict=True)],
        "window": [result["time"][e] - f.time for e, f in zip(ends, faults, strict=True)],
        "window end": [(w_hats[e, f.actuator - 1], s_hats[e, f.actuator - 1])
                       for e, f in zip(ends, faults, strict=True)],
        "position errors": [abs(s_hat[f.actuator - 1] - f.value) for f in faults
                            if f.kind == "stuck"],
        "w err final": summary["w err final"],
        "healthy error": float(w_error[~faulty].max(initial=0.0)),
        "faulty error": float(w_error[faulty].max(initial=0.0)),
        "worst healthy": int(np.argmax(np.where(faulty, -1.0, w_error))) + 1,
    }


def _quantiles(values) -> str:
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return "- | - | -"
    return " | ".join(f"{np.quantile(values, q, method='inverted_cdf'):.3g}"
                      for q in (0.5, 0.9, 1.0))


def tables(results: dict[str, list[dict]], within: float) -> str:
    """The markdown tables of the measurements of each estimator."""
    lines = [f"| estimator | faults | estimates | identified within {within:g} s | never | "
             "time median | p90 | max [s] |", "|---|---|---|---:|---:|---:|---:|---:|"]
    for estimator, runs in results.items():
        for kind in ("stuck", "effectiveness"):
            for label, key in (("run", "identified"), ("own", "own")):
                times = np.array([t for r in runs for k, t in zip(r["kinds"], r[key],
                                                                   strict=True) if k == kind])
                if times.size:
                    lines.append(f"| {estimator} | {kind} ({times.size}) | {label} | "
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
    lines += ["", "| estimator | loss-only runs | healthy w_hat within 0.02 of 1 | faulty within "
              "0.05 | healthy error median | p90 | max | faulty error median | p90 | max |",
              "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for estimator, runs in results.items():
        losses = [r for r in runs if "stuck" not in r["kinds"]]
        healthy = [r["healthy error"] for r in losses]
        faulty = [r["faulty error"] for r in losses]
        if losses:
            lines.append(f"| {estimator} | {len(losses)} | "
                         f"{np.mean(np.array(healthy) <= 0.02):.0%} | "
                         f"{np.mean(np.array(faulty) <= 0.05):.0%} | {_quantiles(healthy)} | "
                         f"{_quantiles(faulty)} |")
    lines += ["", "| estimator | stuck actuators | final position error median | p90 | max | "
              "above 0.1 |", "|---|---|---:|---:|---:|---:|"]
    for estimator, runs in results.items():
        errors = [e for r in runs for e in r["position errors"]]
        if errors:
            lines.append(f"| {estimator} | {len(errors)} | {_quantiles(errors)} | "
                         f"{sum(e > 0.1 for e in errors)} |")
    return "\n".join(lines)


def misses(results: dict[str, list[dict]], within: float) -> str:
    """The stuck faults that their own estimates do not identify within ``within`` s: the
    window until the next fault (or the end), the actuator's w_hat_j and position error at its
    end, and the other faults of the run."""
    lines = ["| estimator | run | stuck | own [s] | run [s] | window [s] | w_hat end | "
             "position error end | other faults |", "|---|---|---|---:|---:|---:|---:|---:|---|"]
    for estimator, runs in results.items():
        for r in runs:
            for i, fault in enumerate(r["faults"]):
                if fault.kind != "stuck" or r["own"][i] <= within:
                    continue
                w_hat, s_hat = r["window end"][i]
                others = " ".join(f.token() for f in r["faults"] if f is not fault) or "-"
                lines.append(f"| {estimator} | {r['run']} | {fault.token()} | {r['own'][i]:.4g} "
                             f"| {r['identified'][i]:.4g} | {r['window'][i]:.4g} | "
                             f"{w_hat:.3f} | {s_hat - fault.value:+.3f} | {others} |")
    return "\n".join(lines)


def healthy_misses(results: dict[str, list[dict]], tol: float = 0.02) -> str:
    """The loss-only runs whose worst healthy |w_hat - 1| ends above ``tol``: which thruster,
    and the run's faults."""
    lines = ["| estimator | run | worst healthy thruster | its final error | faults |",
             "|---|---|---:|---:|---|"]
    for estimator, runs in results.items():
        for r in runs:
            if "stuck" not in r["kinds"] and r["healthy error"] > tol:
                lines.append(f"| {estimator} | {r['run']} | {r['worst healthy']} | "
                             f"{r['healthy error']:.3g} | "
                             f"{' '.join(f.token() for f in r['faults'])} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="examples/campaign_vessel.toml",
                        help="the campaign whose cases are run (default: the vessel campaign)")
    parser.add_argument("--runs", type=int, default=None,
                        help="only the first RUNS cases (default: all of the campaign's)")
    parser.add_argument("--estimators", default="paper,stuck",
                        help="comma-separated, of " + ", ".join(ESTIMATORS)
                        + " (default: paper,stuck, the two the scenario's tuning is for)")
    parser.add_argument("--within", type=float, default=100.0,
                        help="the identification time that counts (s), default 100")
    parser.add_argument("--bias-drift", type=float, default=None,
                        help="the RLS's bias_drift instead of the scenario's")
    parser.add_argument("--bias-frame", choices=BIAS_FRAMES, default=None,
                        help="the RLS's bias_frame instead of the scenario's (body)")
    parser.add_argument("--forgetting", type=float, default=None,
                        help="the RLS's forgetting factor instead of the scenario's (0.99)")
    parser.add_argument("--p-max", type=float, default=None,
                        help="the RLS's covariance bound p_max instead of the scenario's (10)")
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    parser.add_argument("--oracle", choices=ORACLES, default="none",
                        help="give the estimator the current (an experiment, see above)")
    parser.add_argument("--loss-only", action="store_true",
                        help="only the runs whose faults are all losses of effectiveness")
    parser.add_argument("--misses", action="store_true",
                        help="list the stuck faults not identified by their own estimates")
    parser.add_argument("--healthy-misses", action="store_true",
                        help="list the loss-only runs with a healthy w_hat not within 0.02 of 1")
    args = parser.parse_args(argv)
    estimators = args.estimators.split(",")
    unknown = sorted(set(estimators) - set(ESTIMATORS))
    if unknown or args.workers < 1 or (args.runs is not None and args.runs < 1):
        parser.error(f"--estimators must name {', '.join(ESTIMATORS)}; --workers and --runs "
                     f"must be >= 1 (got {args.estimators!r}, {args.workers}, {args.runs})")
    config = load_config(args.config, runs=args.runs)
    specs = [s for s in draw_runs(config) if s.faults and not (
        args.loss_only and any(f.kind == "stuck" for f in s.faults))]
    changes = {name: value for name, value in (("bias_drift", args.bias_drift),
                                                ("bias_frame", args.bias_frame),
                                                ("forgetting", args.forgetting),
                                                ("p_max", args.p_max))
               if value is not None}
    results = {}
    with ProcessPoolExecutor(args.workers) as pool:
        for estimator in estimators:
            jobs = [(s, estimator, changes, args.oracle) for s in specs]
            results[estimator] = list(pool.map(measure, jobs))
    tuning = "".join(f", RLS {name} {value}" for name, value in changes.items())
    tuning += "" if args.oracle == "none" else f", oracle {args.oracle}"
    print(f"{args.config}: {len(specs)} runs with faults ({config.runs} cases x "
          f"{', '.join(config.allocators)}), in-process loop{tuning}\n")
    print(tables(results, args.within))
    if args.misses:
        print("\n" + misses(results, args.within))
    if args.healthy_misses:
        print("\n" + healthy_misses(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
