"""Our master against FMPy and libcosim on the Modelica Reference-FMUs (built by you).

The Reference-FMUs (https://github.com/modelica/Reference-FMUs) are not part of this project;
build them with CMake, once per FMI version, and give this script the two ``fmus`` folders::

    cmake -S Reference-FMUs -B build2 -DFMI_VERSION=2 && cmake --build build2
    cmake -S Reference-FMUs -B build3 -DFMI_VERSION=3 && cmake --build build3
    .venv/bin/python benchmarks/reference_fmus.py build2/fmus build3/fmus

It prints, for every co-simulation FMU alone at three communication steps, the largest
difference of every output between :func:`pan_fmu.cosim.simulate` and FMPy's
``simulate_fmu`` (the FMU's default start time; the rows of a run that an FMU ends, Stair's);
then systems of FMI 2.0 FMUs against libcosim: Dahlquist into a chain of two Feedthroughs
carrying every type libcosim carries (Real, Integer, Boolean, String), an
``ssc:LinearTransformation``; and an FMI 2.0 / FMI 3.0 system against its FMI 2.0 twin.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
from fmpy import read_model_description, simulate_fmu

from pan_fmu.cosim import Component, Connection, LinearTransformation, System, pack_ssp, simulate
from pan_fmu.cosim.libcosim import simulate_libcosim

STEPS = (0.5, 0.1, 0.01)


def _outputs(fmu: Path) -> list[str]:
    description = read_model_description(str(fmu))
    return [v.name for v in description.modelVariables if v.causality == "output"
            and v.type not in ("String", "Binary", "Clock") and not v.dimensions]


def _largest(ours: np.ndarray, theirs: np.ndarray, pairs) -> float:
    """The largest |ours - theirs| over the columns ``pairs`` (our name, their name)."""
    rows = min(len(ours), len(theirs))
    return max((float(np.max(np.abs(ours[a][:rows].astype(float)
                                    - theirs[b][:rows].astype(float)))) for a, b in pairs),
               default=0.0)


def alone(fmu: Path, h: float) -> str:
    """One FMU under our master and under FMPy's simulate_fmu."""
    description = read_model_description(str(fmu))
    start = float(description.defaultExperiment.startTime or 0.0) \
        if description.defaultExperiment else 0.0
    stop = start + (12.0 if description.modelName == "Stair" else 10.0)
    outputs = _outputs(fmu)
    ours = simulate(System("one", (Component("m", fmu),), start_time=start, stop_time=stop,
                           step_size=h), record=[f"m.{o}" for o in outputs])
    theirs = simulate_fmu(str(fmu), start_time=start, stop_time=stop, output_interval=h,
                          output=outputs)
    deviation = _largest(ours, theirs, [(f"m.{o}", o) for o in outputs] + [("time", "time")])
    return (f"{fmu.stem:12s} FMI {description.fmiVersion}  h = {h:<5g} rows "
            f"{len(ours):5d} / {len(theirs):5d}  {ours.status:9s}  max |ours - FMPy| = "
            f"{deviation:.3g}")


def _against_libcosim(system: System, folder: Path, record: list[str]) -> float:
    ssp = pack_ssp(system, folder / f"{system.name}.ssp")
    ours, theirs = simulate(ssp, record=record), simulate_libcosim(ssp, record=record)
    differences = []
    for name in record:
        if ours.dtype[name].kind in "Ob":  # text and booleans: equal or not
            differences.append(0.0 if list(ours[name]) == list(theirs[name]) else np.inf)
        else:
            differences.append(float(np.max(np.abs(ours[name].astype(float)
                                                   - theirs[name].astype(float)))))
    return max(differences)


def systems(fmi2: Path, fmi3: Path) -> list[str]:
    """The systems of the module doc."""
    feed = fmi2 / "Feedthrough.fmu"
    pairs = [("Float64_continuous_output", "Float64_continuous_input"),
             ("Float64_discrete_output", "Float64_discrete_input"),
             ("Int32_output", "Int32_input"), ("Boolean_output", "Boolean_input"),
             ("String_output", "String_input")]
    chain = System(
        "chain", (Component("d", fmi2 / "Dahlquist.fmu"),
                  Component("a", feed, {"Int32_input": 5, "Boolean_input": True,
                                        "String_input": "hello"}),
                  Component("b", feed)),
        (Connection("d", "x", "a", "Float64_continuous_input"),)
        + tuple(Connection("a", o, "b", i) for o, i in pairs), stop_time=2.0, step_size=0.1)
    linear = System("linear", (Component("d", fmi2 / "Dahlquist.fmu"), Component("a", feed)),
                    (Connection("d", "x", "a", "Float64_continuous_input",
                                LinearTransformation(2.0, 1.0)),), stop_time=2.0, step_size=0.1)
    lines = []
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        record = ["d.x"] + [f"{c}.{o}" for c in "ab" for o, _ in pairs]
        lines.append(f"libcosim, Dahlquist -> Feedthrough -> Feedthrough, every type: max "
                     f"|ours - libcosim| = {_against_libcosim(chain, folder, record):.3g}")
        lines.append(f"libcosim, Dahlquist -> 2 x + 1 -> Feedthrough: max |ours - libcosim| = "
                     f"{_against_libcosim(linear, folder, ['a.Float64_continuous_output']):.3g}")
    mixed = System("mixed", (Component("d", fmi3 / "Dahlquist.fmu"), Component("a", feed)),
                   (Connection("d", "x", "a", "Float64_continuous_input"),), stop_time=2.0,
                   step_size=0.1)
    twin = System("twin", (Component("d", fmi2 / "Dahlquist.fmu"), Component("a", feed)),
                  mixed.connections, stop_time=2.0, step_size=0.1)
    record = ["d.x", "a.Float64_continuous_output"]
    difference = _largest(simulate(mixed, record=record), simulate(twin, record=record),
                          [(n, n) for n in record])
    lines.append(f"FMI 3.0 Dahlquist -> FMI 2.0 Feedthrough against its FMI 2.0 twin: max "
                 f"|difference| = {difference:.3g}")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("fmi2", type=Path, help="the FMI 2.0 build's fmus folder")
    parser.add_argument("fmi3", type=Path, help="the FMI 3.0 build's fmus folder")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    for folder in (args.fmi2, args.fmi3):
        for fmu in sorted(folder.glob("*.fmu")):
            if read_model_description(str(fmu)).coSimulation is None:
                print(f"{fmu.stem:12s} no co-simulation interface")
                continue
            for h in STEPS:
                print(alone(fmu, h))
    print("\n".join(systems(args.fmi2, args.fmi3)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
