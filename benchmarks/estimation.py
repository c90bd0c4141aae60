"""How the adaptive allocator's estimate of w does on every example vehicle, with its defaults.

For every vehicle file of ``examples/vehicles/`` (the paper's two included, here with the
default estimator instead of the paper's RLS their files select), each allocator as
:meth:`pan_fmu.vehicle.Vehicle.make_allocator` builds it with ``RLSSettings()`` and the
measurement delay found by the allocator (``"auto"``), this prints the trials of
:mod:`pan_fmu.experiment.identification` (the second actuator to 0.5 at 10 s, the last one lost
at 30 s, 50 s in all, each vehicle at its own step):

* **rank**: the smallest rank of the regressor [B diag(u_k)] stacked over 2 s, from the
  commands alone (no excitation) and with the vehicle file's null-space excitation; m means the
  data identify every w_j;
* **drift**: the largest |w_hat - 1| before the first fault, exact y (goal <= 1e-9);
* **open**, **closed**: the time each fault took to be identified within 0.05 with exact y, in
  open loop with sine demands (goal <= 2 s) and in a closed loop with a simple controller
  (goal <= 5 s);
* **noise**: the same within 0.1 with white noise of 1 % of each channel's RMS on y, open and
  closed (goal <= 10 s);
* **delay**: open loop with y delayed by 2 and 3 calls: the delay the allocator found and the
  two identification times.

A second table runs the same trials with the paper's RLS at its defaults (``RLSSettings(
"paper")``, what a vehicle file without an ``[rls]`` table got before the stabilised estimator)
and the delay given, for comparison.

With ``--figure PATH`` it also draws w_hat against the truth in the noisy closed loop of the
octocopter and of the paper's vessel (docs/figures/estimation_vehicles.png).

Usage::

    python benchmarks/estimation.py              # every vehicle, two processes (about 1 min)
    python benchmarks/estimation.py --workers 1 --vehicles hexacopter octocopter
    python benchmarks/estimation.py --figure docs/figures/estimation_vehicles.png
"""

from __future__ import annotations

import argparse
import math
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from datetime import UTC, datetime
from pathlib import Path

from pan_fmu.adaptation.estimation import RLSSettings
from pan_fmu.experiment.identification import Trial, run_trial, stacked_rank
from pan_fmu.vehicle import load_vehicle

VEHICLES = Path(__file__).resolve().parents[1] / "examples" / "vehicles"
#: the goals (s) of the open loop, the closed loop and the noisy runs; the drift's
GOALS = {"open": 2.0, "closed": 5.0, "noise": 10.0}
DRIFT_GOAL = 1e-9
TRIALS = {
    "open": Trial(), "closed": Trial(loop="closed"),
    "noise open": Trial(noise=0.01), "noise closed": Trial(loop="closed", noise=0.01),
    "delay 2": Trial(delay=2), "delay 3": Trial(delay=3),
}


def measure(path: Path, estimator: str) -> dict:
    """The row of one vehicle: ranks, and every trial's drift, times and delay."""
    vehicle = load_vehicle(path)
    if estimator == "stabilised":
        changes = {"rls": RLSSettings()}
    else:
        changes = {"rls": RLSSettings("paper"), "measurement_delay": 1}
    row = {"name": vehicle.name, "size": f"{vehicle.n} x {vehicle.m}",
           "step": vehicle.experiment.step, "rank": (stacked_rank(vehicle, excitation=0.0),
                                                     stacked_rank(vehicle)), "m": vehicle.m}
    for label, trial in TRIALS.items():
        if estimator != "stabilised" and label.startswith("delay"):
            continue
        result = run_trial(vehicle, trial, **changes)
        row[label] = (result.drift, result.identification, int(result.delay[-1]))
    return row


def _seconds(times: list[float]) -> str:
    return " / ".join("never" if math.isinf(t) else f"{t:.2f}" for t in times)


def _met(row: dict) -> bool:
    times_ok = all(max(row[label][1]) <= GOALS[label.split()[0]]
                   for label in ("open", "closed", "noise open", "noise closed"))
    return times_ok and row["open"][0] <= DRIFT_GOAL and row["closed"][0] <= DRIFT_GOAL


def print_table(rows: list[dict], with_delay: bool) -> None:
    head = ["vehicle", "n x m", "step [s]", "rank: commands / excited", "drift",
            "open [s]", "closed [s]", "noise open [s]", "noise closed [s]"]
    if with_delay:
        head += ["delay 2: found, [s]", "delay 3: found, [s]"]
    head.append("goals")
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join("---" for _ in head) + "|")
    for row in rows:
        cells = [row["name"], row["size"], f"{row['step']:g}",
                 f"{row['rank'][0]} / {row['rank'][1]} of {row['m']}",
                 f"{max(row['open'][0], row['closed'][0]):.1e}"]
        cells += [_seconds(row[label][1]) for label in ("open", "closed", "noise open",
                                                        "noise closed")]
        if with_delay:
            cells += [f"{row[label][2]}, {_seconds(row[label][1])}"
                      for label in ("delay 2", "delay 3")]
        cells.append("met" if _met(row) else "missed")
        print("| " + " | ".join(cells) + " |")


#: the vehicles and the trial of the figure
FIGURE = (("octocopter", "Octocopter, 4 x 8, 100 Hz"), ("paper_vessel", "Supply vessel, 3 x 6, "
                                                                        "3.6 Hz"))
FIGURE_TRIAL = Trial(loop="closed", noise=0.01)


def draw_figure(path: Path) -> None:
    """w_hat_j against w_j, in the noisy closed loop, for the vehicles of :data:`FIGURE`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, len(FIGURE), figsize=(11, 3.8), sharey=True)
    for ax, (stem, title) in zip(axes, FIGURE, strict=True):
        result = run_trial(load_vehicle(VEHICLES / f"{stem}.toml"), FIGURE_TRIAL,
                           rls=RLSSettings())
        for j in range(result.w.shape[1]):
            line, = ax.plot(result.t, result.w_hat[:, j], lw=1.0, label=f"w_hat{j + 1}")
            ax.plot(result.t, result.w[:, j], lw=0.8, ls="--", color=line.get_color())
        ax.set(title=title, xlabel="t [s]", ylim=(-0.05, 1.1))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("effectiveness (dashed: truth)")
    axes[-1].legend(fontsize=7, ncol=2, loc="lower left")
    figure.suptitle("The default estimator, closed loop, 1 % noise on y: actuator 2 to 0.5 at "
                    "10 s, the last lost at 30 s", fontsize=10)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--vehicles", nargs="*", default=None,
                        help="vehicle file stems (default: every file of examples/vehicles)")
    parser.add_argument("--figure", type=Path, default=None,
                        help="also draw the figure of w_hat against the truth into this PNG")
    args = parser.parse_args()
    if args.figure is not None:
        draw_figure(args.figure)
    paths = sorted(VEHICLES.glob("*.toml"))
    if args.vehicles:
        paths = [p for p in paths if p.stem in args.vehicles]
    start = time.perf_counter()
    print(f"# estimation benchmark, {datetime.now(UTC):%Y-%m-%d %H:%M} UTC, "
          f"{platform.node()}, Python {platform.python_version()}")
    print("faults: actuator 2 to 0.5 at 10 s, the last actuator lost at 30 s; times from each "
          "fault until |w_hat - w| stays within 0.05 (exact y) or 0.1 (noisy y); "
          "`never`: not within it 1 s before the next fault or the end")
    with ProcessPoolExecutor(args.workers) as pool:
        tables = {}
        for estimator in ("stabilised", "paper"):
            tables[estimator] = list(pool.map(measure, paths, [estimator] * len(paths)))
    print("\n## the default estimator (stabilised), measurement delay found (auto)\n")
    print_table(tables["stabilised"], with_delay=True)
    print("\n## the paper's RLS at its defaults, the delay given, for comparison\n")
    print_table(tables["paper"], with_delay=False)
    print(f"\n{time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
