"""Per-step cost of each FMU through FMPy, against the library block it wraps.

``python benchmarks/fmus.py [--steps N]`` builds the FMUs (incrementally, into build/fmus) and
prints, for each FMU, the median and p99 wall time of one communication step as a master does
it (setReal of the inputs, doStep, getReal of the outputs) and of the bare ``block.step`` of the
same library block in the same run, and their ratio (the FMI overhead of PythonFMU + FMPy). The
inputs are those the block gets in its scenario's closed loop (PAN, Gauss-Seidel), the first
``--steps`` of them.

The last line times the vessel's Allocator FMU (PAN, RLS with bias, excitation on: its defaults)
in a fresh host, a Python process that imports FMPy and not ``pan_fmu`` (as ``fmpy.simulate_fmu``
alone, or a host in another language, would run it: the FMU's own copy of the package, with the
kernels it carries), against one PAN ``allocate`` call with a fixed w measured here.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

#: FMU -> (scenario, block of the closed loop)
CASES = {
    "ScalarPlant": ("scalar", "plant"),
    "ScalarObserver": ("scalar", "observer"),
    "ScalarController": ("scalar", "controller"),
    "Allocator_n1m3": ("scalar", "allocator"),
    "SupplyVessel": ("vessel", "plant"),
    "VesselObserver": ("vessel", "observer"),
    "DPController": ("vessel", "controller"),
    "Allocator_n3m6": ("vessel", "allocator"),
}

#: run in a fresh interpreter: this file's ``time_fmu`` without importing pan_fmu
_FRESH_HOST = """
import sys, numpy as np
sys.path.insert(0, sys.argv[1])
from fmus import time_fmu
inputs = np.load(sys.argv[3])
phases = []
samples = np.array(time_fmu(sys.argv[2], float(sys.argv[4]), inputs, phases)) * 1e6
assert "pan_fmu" not in sys.modules or "resources" in sys.modules["pan_fmu"].__file__
print(*np.median(np.array(phases) * 1e6, axis=0), np.median(samples), np.percentile(samples, 99))
"""


def _stats(samples: list[float]) -> tuple[float, float]:
    values = np.array(samples) * 1e6
    return float(np.median(values)), float(np.percentile(values, 99))


def time_fmu(path, h: float, inputs: np.ndarray, phases: list | None = None) -> list[float]:
    """Wall time of setReal(inputs) + doStep + getReal(outputs), one sample per step; with
    ``phases``, the time of each of the three calls is appended to it, a tuple per step."""
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), instanceName="bench",
                    modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    ins = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    outs = [v.valueReference for v in md.modelVariables
            if v.causality == "output" and v.type == "Real"]
    samples = []
    for k, row in enumerate(inputs):
        start = time.perf_counter()
        fmu.setReal(ins, list(row[: len(ins)]))
        set_done = time.perf_counter()
        fmu.doStep(k * h, h)
        step_done = time.perf_counter()
        fmu.getReal(outs)
        samples.append(time.perf_counter() - start)
        if phases is not None:
            phases.append((set_done - start, step_done - set_done, start + samples[-1] - step_done))
    fmu.terminate()
    fmu.freeInstance()
    return samples


def time_block(block, h: float, inputs: np.ndarray, names: list[tuple[str, int]]) -> list[float]:
    """Wall time of block.step with the same inputs, split as the FMU's inputs are."""
    samples = []
    for k, row in enumerate(inputs):
        kwargs, offset = {}, 0
        for name, size in names:
            kwargs[name] = row[offset] if size == 0 else row[offset:offset + size]
            offset += max(size, 1)
        start = time.perf_counter()
        block.step(k * h, h, **kwargs)
        samples.append(time.perf_counter() - start)
    return samples


def input_layout(path) -> list[tuple[str, int]]:
    """(base name, size; 0 for a scalar) of the FMU's inputs, in value-reference order."""
    layout: dict[str, int] = {}
    for v in read_model_description(str(path)).modelVariables:
        if v.causality == "input":
            base = v.name.split("[")[0]
            layout[base] = layout.get(base, -1) + 1 if "[" in v.name else 0
    return [(name, size + 1 if size else 0) for name, size in layout.items()]


def rows(steps: list[dict], layout: list[tuple[str, int]]) -> np.ndarray:
    """The recorded inputs of each step as one row in the FMU's input order (``layout``); an
    input the block was not given in the loop (the scalar Allocator's heading ``psi``) is 0,
    what an unconnected FMU input reads."""
    return np.array([np.concatenate([np.ravel(step.get(name, np.zeros(max(size, 1))))
                                     for name, size in layout])
                     for step in steps])


def fresh_host(path, inputs: np.ndarray, h: float) -> list[float]:
    """Medians of setReal, doStep and getReal, and median and p99 of the whole step (us), of
    an FMU in a host that has not imported pan_fmu."""
    with tempfile.TemporaryDirectory() as folder:
        recorded = Path(folder) / "inputs.npy"
        np.save(recorded, inputs)
        proc = subprocess.run([sys.executable, "-c", _FRESH_HOST, str(Path(__file__).parent),
                               str(path), str(recorded), str(h)],
                              capture_output=True, text=True, check=True)
    return [float(word) for word in proc.stdout.split()[-5:]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per FMU (default 2000)")
    args = parser.parse_args()
    from loop import loop_inputs, pan_fixed_w  # benchmarks/loop.py, beside this script

    from pan_fmu.build import build_all
    from pan_fmu.scenarios import SCENARIOS

    fmus = {path.stem: path for path in build_all()}
    scenarios = {name: SCENARIOS[name]() for name in ("scalar", "vessel")}
    recorded = {name: loop_inputs(scenario) for name, scenario in scenarios.items()}
    print(f"{'FMU':18} {'FMU med us':>11} {'FMU p99 us':>11} {'lib med us':>11} "
          f"{'lib p99 us':>11} {'ratio':>7}")
    for name, (scenario, role) in CASES.items():
        model = scenarios[scenario]
        block = model.blocks("pan")[role]
        layout = input_layout(fmus[name])
        inputs = rows(recorded[scenario][role][: args.steps], layout)
        fmu_med, fmu_p99 = _stats(time_fmu(fmus[name], model.step, inputs))
        lib_med, lib_p99 = _stats(time_block(block, model.step, inputs, layout))
        print(f"{name:18} {fmu_med:11.1f} {fmu_p99:11.1f} {lib_med:11.1f} {lib_p99:11.1f} "
              f"{fmu_med / lib_med:7.2f}")
    vessel = scenarios["vessel"]
    steps = recorded["vessel"]["allocator"][: args.steps]
    pan = _stats(pan_fixed_w(vessel, [step["v"] for step in steps]))[0]
    allocator = fmus["Allocator_n3m6"]
    set_med, step_med, get_med, fresh_med, fresh_p99 = fresh_host(
        allocator, rows(steps, input_layout(allocator)), vessel.step)
    print(f"\nAllocator_n3m6 in a fresh host (FMPy, no pan_fmu imported): median {fresh_med:.1f} "
          f"us (setReal {set_med:.1f}, doStep {step_med:.1f}, getReal {get_med:.1f}), p99 "
          f"{fresh_p99:.1f} us; PAN allocate with a fixed w here: {pan:.1f} us; "
          f"ratio {fresh_med / pan:.1f} (goal <= 8); doStep alone {step_med / pan:.1f}, FMPy's "
          f"setReal and getReal {(set_med + get_med) / pan:.1f}")


if __name__ == "__main__":
    main()
