"""The built FMUs, loaded through FMPy: validity, interface, equivalence with the library blocks,
FMU state, several instances, bad parameters, non-finite inputs, self-containment."""

from __future__ import annotations

import ctypes
import dataclasses
import json
import subprocess
import sys
import weakref
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy
from fmpy.util import read_csv, write_csv
from fmpy.validation import validate_fmu

from pan_fmu.adaptation.adaptive import AdaptiveAllocator
from pan_fmu.allocation import ALLOCATORS
from pan_fmu.blocks import variables
from pan_fmu.build import build_all
from pan_fmu.scenarios import ScalarScenario, VesselScenario

FMU_NAMES = {
    "Allocator_n1m3", "Allocator_n3m6", "DPController", "ScalarController", "ScalarObserver",
    "ScalarPlant", "SupplyVessel", "VesselObserver",
}
SCALAR, VESSEL = ScalarScenario(), VesselScenario()
FMI_ERROR, FMI_WARNING = 3, 1


def _route(env, instance, status, category, message) -> None:
    target = _INSTANCES.get(instance.decode("utf-8", "replace"))
    if target is not None:
        target.log.append((status, message.decode()))


#: FMPy's native log proxy (addLoggerProxy) holds one logger per process, the last one it was
#: given, and a freed one crashes the next FMU that logs through FMPy: every Instance shares this
#: one, never freed, which hands each message to the live Instance of that instance name
_INSTANCES: weakref.WeakValueDictionary[str, Instance] = weakref.WeakValueDictionary()
_LOGGER = fmi2CallbackLoggerTYPE(_route)


class Instance:
    """One FMU instance through FMPy's FMU2Slave, with its log and the status of each call."""

    def __init__(self, path: Path, name: str = "instance", unzip: str | None = None):
        self.md = read_model_description(str(path))
        self.unzip = unzip or extract(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        self.calls: list[str] = []
        self.fmu = FMU2Slave(
            guid=self.md.guid, unzipDirectory=self.unzip, instanceName=name,
            modelIdentifier=self.md.coSimulation.modelIdentifier, fmiCallLogger=self.calls.append,
        )
        _INSTANCES[name] = self
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = _LOGGER
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(ctypes.CDLL(None).calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(ctypes.CDLL(None).free)
        addLoggerProxy(ctypes.byref(self.callbacks))
        self.fmu.instantiate(callbacks=self.callbacks)

    def start(self, **parameters) -> None:
        """Set up, set parameters (base name -> value, array or scalar), initialise."""
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in parameters.items():
            self.set(name, value)
        self.fmu.exitInitializationMode()

    def names(self, base: str) -> list[str]:
        return [n for n in self.vars if n == base or n.startswith(base + "[")]

    def set(self, base: str, value) -> None:
        names = self.names(base)
        kind = self.vars[names[0]].type
        refs = [self.vars[n].valueReference for n in names]
        if kind == "String":
            self.fmu.setString(refs, [value])
            return
        cast = {"Real": float, "Integer": int, "Boolean": bool}[kind]
        setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                  "Boolean": self.fmu.setBoolean}[kind]
        setter(refs, [cast(v) for v in np.ravel(value)])

    def get(self, base: str) -> np.ndarray:
        names = self.names(base)
        kind = self.vars[names[0]].type
        getter = self.fmu.getReal if kind == "Real" else self.fmu.getInteger
        return np.array(getter([self.vars[n].valueReference for n in names]))

    def step(self, t: float, h: float, **inputs) -> None:
        for name, value in inputs.items():
            self.set(name, value)
        self.fmu.doStep(t, h)

    def outputs(self) -> dict[str, float]:
        out = [v for v in self.md.modelVariables if v.causality == "output"]
        real = [v for v in out if v.type == "Real"]
        integer = [v for v in out if v.type == "Integer"]
        values = dict(zip([v.name for v in real],
                          self.fmu.getReal([v.valueReference for v in real]), strict=True))
        if integer:
            values.update(zip([v.name for v in integer],
                              self.fmu.getInteger([v.valueReference for v in integer]),
                              strict=True))
        return values

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def last_status(instance: Instance, function: str) -> str:
    """The status FMPy's call logger recorded for the last call of ``function``."""
    return [line for line in instance.calls if line.startswith(function)][-1].rsplit(" ", 1)[-1]


# --- what the library says the FMUs must reproduce --------------------------------------------

def scalar_inputs(rng, k):
    return {"u": rng.uniform(-5, 5, 3)}


def vessel_inputs(rng, k):
    return {"u": rng.uniform(-1, 1, 6)}


CASES = {
    # FMU -> (library block factory, random inputs, step, parameters set on the FMU)
    "ScalarPlant": (lambda: SCALAR.replace(x0=0.3).make_plant(), scalar_inputs, 0.1,
                    {"x0": 0.3}),
    "ScalarObserver": (SCALAR.make_observer,
                       lambda rng, k: {"x": rng.normal(), "u": rng.uniform(-5, 5, 3)}, 0.1, {}),
    "ScalarController": (SCALAR.make_controller, lambda rng, k: {"x": rng.normal(0, 3)}, 0.1, {}),
    "SupplyVessel": (lambda: VESSEL.replace(seed=7).make_plant(), vessel_inputs, 0.2785,
                     {"seed": 7}),
    "VesselObserver": (VESSEL.make_observer,
                       lambda rng, k: {"eta": rng.normal(size=3), "nu": rng.normal(0, .1, 3),
                                       "u": rng.uniform(-1, 1, 6)}, 0.2785, {}),
    "DPController": (VESSEL.make_controller,
                     lambda rng, k: {"eta": rng.normal(size=3), "nu": rng.normal(0, .1, 3)},
                     0.2785, {}),
}


def allocator_inputs(n, scale):
    def inputs(rng, k):
        return {"v": rng.normal(0, scale, n), "y": rng.normal(0, scale, n)}
    return inputs


for _method in ALLOCATORS:
    CASES[f"Allocator_n1m3:{_method}"] = (
        lambda m=_method: SCALAR.make_allocator(m), allocator_inputs(1, 6.0), 0.1,
        {"method": _method})
    CASES[f"Allocator_n3m6:{_method}"] = (
        lambda m=_method: VESSEL.make_allocator(m), allocator_inputs(3, 0.01), 0.2785,
        {"method": _method})


_STUCK = VESSEL.replace(rls=dataclasses.replace(VESSEL.rls, estimator="stuck"))
CASES["Allocator_n3m6:stuck"] = (lambda: _STUCK.make_allocator("pan"), allocator_inputs(3, 0.01),
                                 0.2785, {"rls_estimator": "stuck"})
_EARTH = VESSEL.replace(rls=dataclasses.replace(VESSEL.rls, estimator="stuck", bias_frame="earth"))


def _with_heading(rng, k):
    return {**allocator_inputs(3, 0.01)(rng, k), "psi": 0.05 * k}


CASES["Allocator_n3m6:earth"] = (lambda: _EARTH.make_allocator("pan"), _with_heading, 0.2785,
                                 {"rls_estimator": "stuck", "rls_bias_frame": "earth"})


def run_pair(path: Path, block, make_inputs, h, parameters, steps=60, seed=1):
    """Step the FMU and the library block side by side; return the largest difference."""
    fmu = Instance(path)
    fmu.start(**parameters)
    rng = np.random.default_rng(seed)
    assert fmu.outputs() == pytest.approx(variables(block.outputs), rel=0, abs=0)
    worst = 0.0
    for k in range(steps):
        inputs = make_inputs(rng, k)
        expected = variables(block.step(k * h, h, **inputs))
        fmu.step(k * h, h, **inputs)
        got = fmu.outputs()
        assert set(got) == set(expected)
        worst = max(worst, max(abs(got[n] - expected[n]) for n in expected))
    fmu.close()
    return worst


# --- tests ------------------------------------------------------------------------------------

def test_every_fmu_is_built_and_valid(fmus):
    assert set(fmus) == FMU_NAMES
    for name, path in fmus.items():
        assert validate_fmu(str(path)) == [], name


def test_interface_units_descriptions_and_structure(fmus):
    for name, path in fmus.items():
        md = read_model_description(str(path))
        by_index = {i: v for i, v in enumerate(md.modelVariables, start=1)}
        for v in md.modelVariables:
            assert v.description, f"{name}.{v.name} has no description"
            physical = v.type == "Real" and v.causality in {"input", "output"}
            assert not physical or v.unit, f"{name}.{v.name} has no unit"
        outputs = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
        initial = {u.variable.name for u in md.initialUnknowns}
        assert initial == set(outputs)
        inputs = {v.name.split("[")[0] for v in md.modelVariables if v.causality == "input"}
        bases = {n: {d.split("[")[0] for d in deps} for n, deps in outputs.items()}
        if name in {"ScalarPlant", "SupplyVessel"}:
            assert all(not deps for deps in bases.values()), name
        elif "Observer" in name:
            assert all(deps == inputs - {"u"} for deps in bases.values()), name
        else:
            assert all(deps == inputs for deps in bases.values()), name
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        assert by_index  # indices resolve (FMPy resolved dependencies by index above)


def test_initial_unknowns_name_the_parameters_behind_each_start(fmus):
    def initial(name):
        md = read_model_description(str(fmus[name]))
        return {u.variable.name: {d.name.split("[")[0] for d in u.dependencies}
                for u in md.initialUnknowns}

    plant, allocator = initial("ScalarPlant"), initial("Allocator_n3m6")
    assert plant["x"] == {"x0"}
    assert plant["w[2]"] == {"fault_count", "fault_time", "fault_w", "fault_stuck", "fault_value"}
    assert allocator["u[1]"] == set() and allocator["w_hat[6]"] == {"w0"}
    assert initial("SupplyVessel")["nu[3]"] == {"nu0"}


def test_build_is_incremental(fmus):
    folder = next(iter(fmus.values())).parent
    first = {path: path.stat().st_mtime_ns for path in build_all(folder)}
    assert {path: path.stat().st_mtime_ns for path in build_all(folder)} == first


def test_units_are_defined_with_bis_factors(fmus):
    md = read_model_description(str(fmus["SupplyVessel"]))
    units = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert units["bis.length"].factor == pytest.approx(76.2)
    assert units["bis.velocity"].factor == pytest.approx(np.sqrt(9.81 * 76.2))
    eta = {v.name: v.unit for v in md.modelVariables if v.name.startswith("eta[")}
    assert eta == {"eta[1]": "bis.length", "eta[2]": "bis.length", "eta[3]": "rad"}


@pytest.mark.parametrize("case", sorted(CASES))
def test_fmu_matches_library_block_step_for_step(fmus, case):
    make_block, make_inputs, h, parameters = CASES[case]
    worst = run_pair(fmus[case.split(":")[0]], make_block(), make_inputs, h, parameters)
    assert worst == 0.0


def test_simulate_fmu_with_csv_inputs(fmus, tmp_path):
    """FMPy's simulate_fmu with a CSV of inputs gives what the library block gives for them."""
    t = np.arange(0.0, 3.0, 0.1)
    blocks = {"ScalarPlant": SCALAR.make_plant, "ScalarController": SCALAR.make_controller,
              "Allocator_n1m3": lambda: SCALAR.make_allocator("pan")}
    for name, make_block in blocks.items():
        md = read_model_description(str(fmus[name]))
        inputs = [v.name for v in md.modelVariables if v.causality == "input"]
        rows = np.zeros(t.size, dtype=[("time", float)] + [(n, float) for n in inputs])
        rows["time"] = t
        for k, n in enumerate(inputs):
            rows[n] = 2.0 * np.sin(t + k)
        csv = tmp_path / f"{name}.csv"
        write_csv(str(csv), rows)
        result = simulate_fmu(str(fmus[name]), stop_time=2.0, output_interval=0.1,
                              input=read_csv(str(csv)))
        assert result["time"][-1] == pytest.approx(2.0)
        block = make_block()
        for k, row in enumerate(result[1:]):
            by_base = {}
            for n in inputs:
                by_base.setdefault(n.split("[")[0], []).append(rows[n][k])
            expected = variables(block.step(t[k], 0.1, **by_base))
            got = {field: row[field] for field in expected}
            assert got == pytest.approx(expected, rel=1e-9, abs=1e-12), (name, k)
    for name in ("SupplyVessel", "ScalarObserver"):
        result = simulate_fmu(str(fmus[name]), stop_time=1.0)
        assert result.size > 1


@pytest.mark.parametrize("name,steps_h,parameters", [
    ("Allocator_n3m6", 0.2785, {"method": "pan", "excitation": 0.05}),
    ("Allocator_n3m6", 0.2785, {"method": "pan", "rls_estimator": "stuck"}),
    ("Allocator_n3m6", 0.2785, {"rls_estimator": "stuck", "rls_bias_frame": "earth"}),
    ("Allocator_n3m6", 0.2785, {"rls_estimator": "stabilised", "measurement_delay": 0}),
    ("SupplyVessel", 0.2785, {"seed": 3}),
    ("ScalarPlant", 0.1, {"x0": 1.0}),
])
def test_state_save_step_restore_gives_the_same_numbers(fmus, name, steps_h, parameters):
    fmu = Instance(fmus[name])
    fmu.start(**parameters)
    inputs = [i for i in fmu.vars if fmu.vars[i].causality == "input"]
    rng = np.random.default_rng(5)
    feed = rng.uniform(-0.01, 0.01, (60, len(inputs)))

    def run(k0, k1):
        trace = []
        for k in range(k0, k1):
            fmu.fmu.setReal([fmu.vars[i].valueReference for i in inputs], list(feed[k]))
            fmu.fmu.doStep(k * steps_h, steps_h)
            trace.append(fmu.outputs())
        return trace

    run(0, 20)
    state = fmu.fmu.getFMUstate()
    serialized = fmu.fmu.serializeFMUstate(state)
    first = run(20, 40)
    fmu.fmu.setFMUstate(state)
    assert run(20, 40) == first
    fmu.fmu.freeFMUstate(state)
    fmu.close()
    other = Instance(fmus[name], name="restored")
    other.start(**parameters)
    restored = other.fmu.deSerializeFMUstate(serialized)
    other.fmu.setFMUstate(restored)
    fmu = other
    assert run(20, 40) == first
    other.close()


def test_state_covers_the_rls_covariance(fmus):
    """Restoring a state taken before the fault was learned forgets what was learned since."""
    fmu = Instance(fmus["Allocator_n1m3"])
    fmu.start(method="pinv", excitation=0.3)
    rng = np.random.default_rng(0)
    state = fmu.fmu.getFMUstate()
    w_true = np.array([1.0, 0.5, 0.0])
    u = np.zeros(3)
    for k in range(200):
        v = rng.uniform(-5, 5, 1)
        fmu.step(0.1 * k, 0.1, v=v, y=[float(np.dot(w_true, u))])
        u = fmu.get("u")
    learned = fmu.get("w_hat")
    assert np.abs(learned - w_true).max() < 0.05
    fmu.fmu.setFMUstate(state)
    fmu.step(0.0, 0.1, v=[1.0], y=[0.0])
    assert np.allclose(fmu.get("w_hat"), 1.0)
    fmu.close()


def test_several_fmus_and_instances_in_one_process(fmus):
    """Two allocator instances with different settings, the other size, and the plants, in turn."""
    pairs = [
        (Instance(fmus["Allocator_n1m3"], "a"), {"method": "pan"}, SCALAR.make_allocator("pan")),
        (Instance(fmus["Allocator_n1m3"], "b"), {"method": "qp", "umax": [2.0, 3.0, 4.0]},
         AdaptiveAllocator(SCALAR.B_matrix, SCALAR.umin, [2.0, 3.0, 4.0], method="qp",
                           rls=SCALAR.rls, excitation=SCALAR.excitation,
                           excitation_period=SCALAR.excitation_period)),
        (Instance(fmus["Allocator_n3m6"], "c"), {}, VESSEL.make_allocator("pan")),
        (Instance(fmus["ScalarPlant"], "d"), {}, SCALAR.make_plant()),
        (Instance(fmus["SupplyVessel"], "e"), {}, VESSEL.make_plant()),
    ]
    for fmu, parameters, _ in pairs:
        fmu.start(**parameters)
    rng = np.random.default_rng(2)
    for k in range(30):
        for fmu, _, block in pairs:
            inputs = {name: rng.normal(0, 0.5, fmu.get(name).size)
                      for name in ("v", "y", "u") if fmu.names(name)
                      and fmu.vars[fmu.names(name)[0]].causality == "input"}
            expected = variables(block.step(0.1 * k, 0.1, **inputs))
            fmu.step(0.1 * k, 0.1, **inputs)
            assert fmu.outputs() == expected
    for fmu, _, _ in pairs:
        fmu.close()


def test_many_instances_of_one_fmu_one_after_another(fmus):
    """PythonFMU's binary releases a reference to the script's globals per instance (see
    pan_fmu.fmi.slave.balance_module_references): without the fix the third instance crashed."""
    unzip = extract(str(fmus["Allocator_n1m3"]))
    for k in range(12):
        fmu = Instance(fmus["Allocator_n1m3"], name=f"i{k}", unzip=unzip)
        fmu.start()
        fmu.step(0.0, 0.1, v=[1.0], y=[0.0])
        assert fmu.get("status")[0] == 0
        fmu.close()


@pytest.mark.parametrize("name,parameter,value,named", [
    ("Allocator_n1m3", "umin", [6.0, -5.0, -5.0], "umin"),
    ("Allocator_n3m6", "B", np.where(np.eye(3, 6) > 0, np.nan, VESSEL.B_matrix), "B[1,1]"),
    ("Allocator_n1m3", "rls_forgetting", 1.5, "rls_forgetting"),
    ("Allocator_n1m3", "rls_forgetting", 0.0, "rls_forgetting"),
    ("Allocator_n1m3", "method", "simplex", "method"),
    ("Allocator_n3m6", "rls_estimator", "kalman",
     "rls_estimator must be one of stabilised, paper, stuck"),
    ("ScalarPlant", "fault_count", 99, "fault_count"),
    ("ScalarPlant", "fault_w", np.full((6, 3), 2.0), "fault_w"),
    ("DPController", "ref_time", [0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0], "ref_time"),
    ("SupplyVessel", "substeps", 0, "substeps"),
    ("SupplyVessel", "substeps", 10**9, "substeps must be in [1, 1000]"),
    ("SupplyVessel", "M", np.zeros((3, 3)), "M must be invertible"),
    ("SupplyVessel", "seed", -1, "seed must be an integer >= 0"),
    ("Allocator_n1m3", "excitation", -1.0, "excitation must be in [0, 1]"),
    ("Allocator_n1m3", "excitation", 1e307, "excitation must be in [0, 1]"),
    ("Allocator_n1m3", "excitation_period", 0.0, "excitation_period must be"),
])
def test_bad_parameter_is_fmi2error_naming_it(fmus, name, parameter, value, named):
    fmu = Instance(fmus[name])
    with pytest.raises(FMICallException, match="status 3"):
        fmu.start(**{parameter: value})
    errors = [message for status, message in fmu.log if status == FMI_ERROR]
    assert errors and named in errors[0], fmu.log
    with pytest.raises(FMICallException, match="status 3"):
        fmu.fmu.doStep(0.0, 0.1)
    fmu.close()


def test_rls_estimator_alone_switches_the_estimator_and_a_setting_it_ignores_is_refused(fmus):
    """The paper's vessel allocator carries the paper's tuning as start values: rls_estimator
    = stabilised alone switches to the default estimator (the paper's settings, at their start
    values, are set aside); a paper setting changed with it would have no effect: refused."""
    fmu = Instance(fmus["Allocator_n3m6"])
    fmu.start(rls_estimator="stabilised")
    fmu.step(0.0, 0.2785, v=[0.001, 0.0, 0.0], y=[0.0, 0.0, 0.0])
    assert last_status(fmu, "fmi2DoStep") == "OK"
    fmu.close()
    fmu = Instance(fmus["Allocator_n3m6"])
    with pytest.raises(FMICallException, match="status 3"):
        fmu.start(rls_estimator="stabilised", rls_forgetting=0.9)
    errors = [message for status, message in fmu.log if status == FMI_ERROR]
    assert "rls_forgetting is a setting of the paper and stuck estimators" in errors[0]
    fmu.close()


def test_a_fixed_parameter_set_after_initialisation_is_fmi2error_and_unchanged(fmus):
    """FMI 2.0: a parameter of variability fixed cannot change after initialisation."""
    plant = Instance(fmus["ScalarPlant"])
    plant.start(A=0.5)
    with pytest.raises(FMICallException, match="status 3"):
        plant.set("A", 9.0)
    assert plant.get("A")[0] == 0.5
    assert plant.log[-1][0] == FMI_ERROR and "parameter A is fixed" in plant.log[-1][1]
    plant.step(0.0, 0.1, u=[0.0, 0.0, 0.0])  # the run goes on with the value in use
    assert last_status(plant, "fmi2DoStep") == "OK"
    plant.close()
    allocator = Instance(fmus["Allocator_n1m3"])
    allocator.start(method="qp")
    ref = [allocator.vars["method"].valueReference]
    with pytest.raises(FMICallException, match="status 3"):
        allocator.fmu.setString(ref, ["pinv"])
    assert allocator.fmu.getString(ref) == [b"qp"]
    assert "parameter method is fixed" in allocator.log[-1][1]
    allocator.close()


@pytest.mark.parametrize(("u", "h", "steps"), [(100.0, 0.2785, 400), (0.5, 1e300, 1)])
def test_a_plant_whose_state_stops_being_finite_is_fmi2error_naming_it(fmus, u, h, steps):
    """Thrust commands far outside the bounds, or one enormous step: NaN is never an output."""
    fmu = Instance(fmus["SupplyVessel"])
    fmu.start()
    with pytest.raises(FMICallException, match="status 3"):
        for k in range(steps):
            fmu.step(k * h, h, u=[u] * 6)
    failed_at = k * h
    errors = [m for status, m in fmu.log if status == FMI_ERROR]
    assert len(errors) == 1 and "state of the block is no longer finite (eta[1]" in errors[0]
    assert all(np.isfinite(value) for value in fmu.outputs().values())
    with pytest.raises(FMICallException, match="status 3"):  # and it stays stopped
        fmu.step(failed_at + h, h, u=[0.0] * 6)
    assert f"stopped at t = {failed_at:g} s" in fmu.log[-1][1]
    fmu.close()


def test_non_finite_allocator_inputs_give_safe_outputs_a_status_and_a_log(fmus):
    fmu = Instance(fmus["Allocator_n3m6"])
    fmu.start()
    fmu.step(0.0, 0.2785, v=[0.01, 0.0, 0.0], y=[0.0, 0.0, 0.0])
    for k, (v, y) in enumerate([([np.nan, 0.0, 0.0], [0.0] * 3), ([np.inf, -np.inf, 0.0],
                                [np.nan] * 3), ([0.01, 0.0, 0.0], [np.inf, 0.0, 0.0])], start=1):
        logged = len(fmu.log)
        fmu.step(k * 0.2785, 0.2785, v=v, y=y)
        u = fmu.get("u")
        assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= 1.0)
        assert np.all(np.isfinite(fmu.get("w_hat")))
        assert last_status(fmu, "fmi2DoStep") == "WARNING"
        assert (FMI_WARNING, "non-finite input") in [
            (status, "non-finite input" if "non-finite input" in text else text)
            for status, text in fmu.log[logged:]]
    assert fmu.get("status")[0] == 0  # v finite again: exact
    fmu.close()
    fmu = Instance(fmus["Allocator_n1m3"])
    fmu.start()
    fmu.step(0.0, 0.1, v=[np.nan], y=[0.0])
    assert fmu.get("status")[0] == 3
    fmu.close()


@pytest.mark.parametrize("name,make_block,inputs", [
    ("ScalarPlant", SCALAR.make_plant, {"u": [np.nan, np.inf, 1.0]}),
    ("SupplyVessel", VESSEL.make_plant, {"u": [np.nan, -np.inf, 0.5, 0.5, 0.5, 0.5]}),
    ("ScalarController", SCALAR.make_controller, {"x": np.nan}),
    ("DPController", VESSEL.make_controller, {"eta": [np.nan, 0.0, 0.0], "nu": [0.0, np.inf, 0.0]}),
    ("VesselObserver", VESSEL.make_observer,
     {"eta": [0.0] * 3, "nu": [np.nan] * 3, "u": [0.0] * 6}),
])
def test_non_finite_inputs_are_held_with_a_warning(fmus, name, make_block, inputs):
    """Each non-finite element is replaced by the last finite value of that element."""
    fmu = Instance(fmus[name])
    fmu.start()
    rng = np.random.default_rng(8)
    first = {k: rng.uniform(0.2, 0.6, np.size(v)) for k, v in inputs.items()}
    held = {k: np.where(np.isfinite(v), v, first[k]) for k, v in inputs.items()}
    fmu.step(0.0, 0.1, **first)
    fmu.step(0.1, 0.1, **inputs)
    block = make_block()
    block.step(0.0, 0.1, **first)
    expected = variables(block.step(0.1, 0.1, **held))
    assert fmu.outputs() == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert last_status(fmu, "fmi2DoStep") == "WARNING"
    assert any(status == FMI_WARNING and "non-finite input" in m for status, m in fmu.log)
    fmu.close()


#: packages of the project's environment that no FMU may need in its host
NOT_IN_HOST = ("daqp", "numba", "llvmlite", "dask", "distributed", "libcosimpy", "tqdm",
               "control", "matplotlib")

HOST_SCRIPT = """
import importlib.abc, json, os, sys
import numpy as np
BLOCKED = set(sys.argv[1].split(","))
class Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{name} is not available in this host")
sys.meta_path[:] = [Blocker()] + [
    f for f in sys.meta_path if "editable" not in type(f).__module__.lower()]
sys.path[:] = [p for p in sys.path if "/lib/python" in p]
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
spec = json.loads(open(sys.argv[2]).read())
finite = {}
for path in spec["fmus"]:
    result = simulate_fmu(path, stop_time=1.0)
    finite[path] = bool(all(abs(result[f][-1]) < 1e300 for f in result.dtype.names))
runs = []
for run in spec["allocator_runs"]:
    md = read_model_description(run["path"])
    refs = {v.name: v.valueReference for v in md.modelVariables}
    out = [v for v in md.modelVariables if v.causality == "output"]
    real = [v.name for v in out if v.type == "Real"]
    integer = [v.name for v in out if v.type == "Integer"]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(run["path"]), instanceName="lean",
                    modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setString([refs["method"]], [run["method"]])
    fmu.exitInitializationMode()
    plant = np.array(run["plant"])  # the true B diag(w): y = plant @ u of the step before
    h, u, trace = run["h"], np.zeros(plant.shape[1]), []
    for k, v in enumerate(run["v"]):
        y = plant @ u
        fmu.setReal([refs[f"v[{i + 1}]"] for i in range(len(v))], v)
        fmu.setReal([refs[f"y[{i + 1}]"] for i in range(len(v))], list(y))
        fmu.doStep(k * h, h)
        trace.append(dict(zip(real, fmu.getReal([refs[n] for n in real]))))
        trace[-1].update(zip(integer, fmu.getInteger([refs[n] for n in integer])))
        u = np.array([trace[-1][f"u[{i + 1}]"] for i in range(plant.shape[1])])
    fmu.terminate()
    fmu.freeInstance()
    runs.append(trace)
import pan_fmu
print(json.dumps({"pan_fmu": pan_fmu.__file__, "finite": finite, "runs": runs}), flush=True)
os._exit(0)  # before PythonFMU's native teardown (see pan_fmu.fmi.teardown)
"""

#: allocator FMU -> (scenario, step, scale of the demands, actuator effectiveness of the plant)
LEAN_ALLOCATORS = {
    "Allocator_n1m3": (SCALAR, 0.1, 6.0, [1.0, 0.4, 0.0]),
    "Allocator_n3m6": (VESSEL, 0.2785, 0.02, [1.0, 1.0, 0.3, 1.0, 1.0, 1.0]),
}


def library_trace(scenario, method, h, plant, demands):
    """The library's adaptive allocator in the loop the lean host runs: ``y = plant @ u``."""
    block = scenario.make_allocator(method, **({"backend": "bvls"} if method == "qp" else {}))
    u, trace = np.zeros(plant.shape[1]), []
    for k, v in enumerate(demands):
        out = block.step(k * h, h, v=v, y=plant @ u)
        trace.append(variables(out))
        u = np.asarray(out.u, dtype=float)
    return trace


@pytest.mark.slow
def test_fmus_run_from_their_own_resources_in_a_lean_host(fmus, tmp_path):
    """pan_fmu comes from the FMU's resources (the installed package is hidden), and neither
    DAQP, numba, python-control nor the campaign and co-simulation packages are needed: every
    allocation method of both allocator FMUs runs there, against a faulty plant, with the
    library's numbers (``qp`` on SciPy's BVLS, as without DAQP)."""
    rng = np.random.default_rng(4)
    runs, expected = [], []
    for name, (scenario, h, scale, w) in LEAN_ALLOCATORS.items():
        plant = scenario.B_matrix * np.array(w)
        demands = rng.normal(0.0, scale, (25, plant.shape[0]))
        for method in ALLOCATORS:
            runs.append({"path": str(fmus[name]), "method": method, "h": h,
                         "plant": plant.tolist(), "v": demands.tolist()})
            expected.append(library_trace(scenario, method, h, plant, demands))
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps({"fmus": [str(p) for p in fmus.values()],
                                "allocator_runs": runs}))
    script = tmp_path / "host.py"
    script.write_text(HOST_SCRIPT)
    done = subprocess.run([sys.executable, str(script), ",".join(NOT_IN_HOST), str(spec)],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert "/resources/pan_fmu/" in report["pan_fmu"], report
    assert report["finite"] == dict.fromkeys(map(str, fmus.values()), True)
    for run, got, want in zip(runs, report["runs"], expected, strict=True):
        label = (Path(run["path"]).stem, run["method"])
        assert any(abs(row["u[1]"]) > 1e-3 for row in got), label  # it did allocate
        for row, ref in zip(got, want, strict=True):
            assert set(row) == set(ref), label
            assert [row[n] for n in ref] == pytest.approx([ref[n] for n in ref],
                                                          rel=1e-7, abs=1e-9), label
