"""Per-block cost of the in-process closed loop, against one PAN call with a fixed w.

``python benchmarks/loop.py [--scenarios scalar vessel] [--repeats 3]`` runs each scenario's
closed loop (:func:`pan_fmu.loop.simulate_loop`, PAN, Gauss-Seidel) ``--repeats`` times and
prints, per communication step, the median and p99 wall time of each block's ``step`` (plant,
observer, controller, the adaptive allocator), the whole loop per step and the loop's own
bookkeeping (the whole loop minus the medians of its blocks), all in the same run, then the two
ratios the closed loop is judged by:

* ``AdaptiveAllocator.step`` / one PAN ``allocate`` call with a fixed w (the factorisation of
  that w cached), on the demands v the loop fed its allocator;
* the whole loop per communication step / the same PAN call.

The loop's total is measured without the per-block clocks (a separate run) as the CPU time of
this process per step, the best of the runs: on a shared machine the wall time of a whole run
also counts the time other jobs held the core, which the medians of the short calls leave out.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pan_fmu.allocation import make_allocator
from pan_fmu.compiled import COMPILED
from pan_fmu.loop import simulate_loop
from pan_fmu.scenarios import ORDER, SCENARIOS


class _Timed:
    """A block whose ``step`` calls are timed and whose inputs are kept."""

    def __init__(self, block, samples: list, inputs: list):
        self.block, self.samples, self.inputs = block, samples, inputs

    @property
    def outputs(self):
        return self.block.outputs

    def step(self, t, h, **inputs):
        self.inputs.append({name: np.array(value, dtype=float) for name, value in inputs.items()})
        start = time.perf_counter()
        out = self.block.step(t, h, **inputs)
        self.samples.append(time.perf_counter() - start)
        return out


class _TimedScenario:
    """The attributes :func:`simulate_loop` reads from a scenario, with timed blocks."""

    def __init__(self, scenario, samples: dict, inputs: dict):
        self.scenario, self.samples, self.inputs = scenario, samples, inputs
        self.connections, self.step, self.steps = (scenario.connections, scenario.step,
                                                   scenario.steps)

    def blocks(self, allocator, algorithm, **options):
        blocks = self.scenario.blocks(allocator, algorithm, **options)
        return {name: _Timed(block, self.samples[name], self.inputs[name])
                for name, block in blocks.items()}


def loop_inputs(scenario, samples: dict | None = None) -> dict[str, list[dict]]:
    """The inputs each block of ``scenario``'s closed loop (PAN, Gauss-Seidel) was given, per
    step; with ``samples`` (block -> list), the wall time of each ``step`` call is appended."""
    inputs: dict[str, list[dict]] = {block: [] for block in ORDER}
    samples = {block: [] for block in ORDER} if samples is None else samples
    simulate_loop(_TimedScenario(scenario, samples, inputs), "pan")
    return inputs


def pan_fixed_w(scenario, demands: list[np.ndarray], passes: int = 5) -> list[float]:
    """Wall time of PAN's ``allocate(v, w)`` with one w (healthy), its factorisation cached:
    the samples of the pass over ``demands`` with the lowest median, of ``passes`` (a pass
    that another job slowed down does not make the ratios to PAN look better)."""
    alloc = make_allocator("pan", scenario.B_matrix, scenario.umin, scenario.umax)
    w = np.ones(scenario.B_matrix.shape[1])
    alloc.allocate(demands[0], w)
    best: list[float] = []
    for _ in range(passes):
        samples = []
        for v in demands:
            start = time.perf_counter()
            alloc.allocate(v, w)
            samples.append(time.perf_counter() - start)
        if not best or np.median(samples) < np.median(best):
            best = samples
    return best


def measure(name: str, repeats: int) -> dict[str, list[float]]:
    """Per-step samples (s) of every block, the whole loop and PAN with a fixed w."""
    scenario = SCENARIOS[name]()
    samples: dict[str, list[float]] = {block: [] for block in ORDER}
    samples["loop"], samples["pan"] = [], []
    for _ in range(repeats):
        demands = [step["v"] for step in loop_inputs(scenario, samples)["allocator"]]
        start = time.process_time()
        simulate_loop(scenario, "pan")
        samples["loop"].append((time.process_time() - start) / scenario.steps)
        samples["pan"] += pan_fixed_w(scenario, demands)
    return samples


def _us(values: list[float]) -> tuple[float, float]:
    """Median and p99 in microseconds."""
    array = np.array(values) * 1e6
    return float(np.median(array)), float(np.percentile(array, 99))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=["scalar", "vessel"],
                        choices=sorted(SCENARIOS))
    parser.add_argument("--repeats", type=int, default=3, help="loop runs per scenario")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    print(f"kernel {'compiled' if COMPILED else 'uncompiled'}; per communication step, us")
    print("| scenario | block | median [us] | p99 [us] | median / PAN |")
    print("|---|---|---:|---:|---:|")
    ratios = []
    for name in args.scenarios:
        samples = measure(name, args.repeats)
        pan = _us(samples["pan"])[0]
        blocks = sum(_us(samples[block])[0] for block in ORDER)
        loop = 1e6 * min(samples["loop"])
        nan = float("nan")
        rows = [(block, *_us(samples[block])) for block in ORDER]
        rows += [("bookkeeping (loop - blocks)", loop - blocks, nan),
                 ("whole loop (CPU, best run)", loop, nan),
                 ("PAN allocate, fixed w", *_us(samples["pan"]))]
        for label, med, p99 in rows:
            p99_s = "-" if np.isnan(p99) else f"{p99:.1f}"
            print(f"| {name} | {label} | {med:.1f} | {p99_s} | {med / pan:.1f} |")
        ratios.append(f"- {name}: AdaptiveAllocator.step / PAN = "
                      f"{_us(samples['allocator'])[0] / pan:.1f} (goal <= 8); "
                      f"loop per step / PAN = {loop / pan:.1f} (goal <= 20)")
    print("\n".join(ratios))


if __name__ == "__main__":
    main()
