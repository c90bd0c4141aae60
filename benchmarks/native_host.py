"""Per-step cost of each FMU in a plain C host (dlopen, no Python in the host, empty environment).

``python benchmarks/native_host.py [--steps N] [--repeats R]`` compiles the C host of
``tests/native/host.c`` with ``cc`` against FMPy's FMI headers, runs every FMU of ``build/fmus``
(``make build``) in it on the inputs its block gets in its scenario's closed loop (PAN,
Gauss-Seidel; the first ``--steps`` of them), ``--repeats`` times, and prints, per FMU, the
median and p99 of one step as the host times it (fmi2SetReal of the inputs, fmi2DoStep,
fmi2GetReal of the outputs, monotonic clock; the run with the lowest median), against the
library block alone on the same inputs in this process. The last line gives the vessel
Allocator FMU's median over one PAN ``allocate`` call with a fixed w, measured here the same
way (the best of 5 passes).

The FMU starts the Python recorded at its build, loads the compiled kernels it carries, and runs
its own copy of the package: the cost a C or C++ tool (Ecos, a Simulink S-function, ...) pays.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from fmus import CASES, _stats, input_layout, rows, time_block  # noqa: E402
from loop import loop_inputs, pan_fixed_w  # noqa: E402
from test_native_hosts import EMPTY_ENV, Run, compile_host  # noqa: E402


def host_run(host: Path, specs: list[Path], timing: Path) -> dict[int, list[float]] | None:
    """One run of the C host over ``specs``: spec index -> seconds per step; None if it failed."""
    done = subprocess.run([str(host), "--timing", str(timing), *map(str, specs)],
                          capture_output=True, text=True, env=EMPTY_ENV, timeout=1200)
    if done.returncode != 0:
        print(done.stderr[-2000:], file=sys.stderr)
        return None
    samples: dict[int, list[float]] = {}
    for line in timing.read_text().splitlines():
        spec, _, _, ns = line.split()
        samples.setdefault(int(spec), []).append(int(ns) * 1e-9)
    return samples


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per FMU (default 2000)")
    parser.add_argument("--repeats", type=int, default=3, help="runs of the host (default 3)")
    args = parser.parse_args()

    from pan_fmu.build import build_all
    from pan_fmu.scenarios import SCENARIOS

    fmus = {path.stem: path for path in build_all()}
    scenarios = {name: SCENARIOS[name]() for name in ("scalar", "vessel")}
    recorded = {name: loop_inputs(scenario) for name, scenario in scenarios.items()}
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        host = compile_host(scratch / "host")
        specs, library = [], {}
        for name, (scenario, role) in CASES.items():
            model = scenarios[scenario]
            layout = input_layout(fmus[name])
            inputs = rows(recorded[scenario][role][: args.steps], layout)
            run = Run(fmus[name], scratch / name, steps=len(inputs))
            run.rows = inputs  # the closed loop's, in place of the test's random ones
            specs.append(run.spec(scratch / f"{name}.txt"))
            library[name] = _stats(time_block(model.blocks("pan")[role], model.step, inputs,
                                              layout))
        samples: dict[int, list[float]] = {}
        for _ in range(args.repeats):
            run = host_run(host, specs, scratch / "timing.txt")
            if run is None:
                return 1
            for index, times in run.items():
                if index not in samples or np.median(times) < np.median(samples[index]):
                    samples[index] = times
    print(f"{'FMU':18} {'host med us':>12} {'host p99 us':>12} {'lib med us':>11} {'ratio':>7}")
    medians = {}
    for index, name in enumerate(CASES):
        median, p99 = _stats(samples[index])
        medians[name] = median
        print(f"{name:18} {median:12.1f} {p99:12.1f} {library[name][0]:11.1f} "
              f"{median / library[name][0]:7.2f}")
    steps = recorded["vessel"]["allocator"][: args.steps]
    pan = _stats(pan_fixed_w(scenarios["vessel"], [step["v"] for step in steps]))[0]
    allocator = medians["Allocator_n3m6"]
    print(f"\nAllocator_n3m6 in the C host: median {allocator:.1f} us; PAN allocate with a fixed "
          f"w here: {pan:.1f} us; ratio {allocator / pan:.1f} (goal <= 8)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
