"""The native front answers fmi2Get/SetReal and Integer from the slave's memory table.

An FMU with the front and the same FMU with PythonFMU's binary alone (every call through the
Python slave) must give the same values, bit for bit, through a run, a reset and the calls
the table does not serve (a fixed parameter after initialisation, an unknown reference).
"""

from __future__ import annotations

import ctypes
import importlib.util
import shutil
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from test_fmus import Instance

from pan_fmu.fmi import slave as slave_module
from pan_fmu.fmi.slave import MEMORY_ENTRY, MEMORY_INTEGER, MEMORY_REAL, MEMORY_SETTABLE

STEPS = 40


def _without_front(fmu: Path, folder: Path) -> Path:
    """A copy of ``fmu`` whose binary is PythonFMU's own (the one the front loads)."""
    identifier = read_model_description(str(fmu)).coSimulation.modelIdentifier
    target = folder / f"{fmu.stem}_pythonfmu.fmu"
    front = f"binaries/linux64/{identifier}.so"
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(target, "w") as copy:
        inner = source.read("binaries/linux64/pythonfmu-export.so")
        for item in source.infolist():
            copy.writestr(item, inner if item.filename == front else source.read(item))
    return target


class _Driven(Instance):
    """An :class:`Instance`, initialised, that runs rows of inputs and reads every variable."""

    def __init__(self, fmu: Path, name: str):
        super().__init__(fmu, name)
        self.variables = self.md.modelVariables
        self.inputs = [v.valueReference for v in self.variables if v.causality == "input"]
        self.reals = [v.valueReference for v in self.variables if v.type == "Real"]
        self.integers = [v.valueReference for v in self.variables if v.type == "Integer"]
        self.start()

    def run(self, inputs: np.ndarray, h: float) -> list[tuple[list[float], list[int]]]:
        seen = []
        for k, row in enumerate(inputs):
            self.fmu.setReal(self.inputs, row.tolist())
            self.fmu.doStep(k * h, h)
            seen.append((self.fmu.getReal(self.reals), self.fmu.getInteger(self.integers)))
        return seen

    def close(self) -> None:
        super().close()
        shutil.rmtree(self.unzip, ignore_errors=True)


def _inputs(count: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-0.3, 0.3, size=(STEPS, count))


@pytest.mark.parametrize("name", ["Allocator_n3m6", "SupplyVessel", "ScalarObserver"])
def test_front_and_pythonfmu_alone_agree_bit_for_bit(fmus, tmp_path, name):
    plain = _without_front(fmus[name], tmp_path)
    fronted, alone = _Driven(fmus[name], "fronted"), _Driven(plain, "alone")
    try:
        assert fronted.reals and fronted.inputs
        inputs = _inputs(len(fronted.inputs), seed=3)
        first = fronted.run(inputs, 0.1)
        assert first == alone.run(inputs, 0.1)
        assert np.ptp([reals for reals, _ in first], axis=0).any()  # the outputs moved
        for driven in (fronted, alone):  # a reset builds a new Python slave: a new table
            driven.fmu.reset()
            driven.start()
        again = fronted.run(inputs[:10], 0.1)
        assert again == first[:10] == alone.run(inputs[:10], 0.1)
        fixed = next(v for v in fronted.variables if v.variability == "fixed"
                     and v.type == "Real")
        # not in the table's settable part: Python refuses it (and the front makes that log
        # the call's fmi2Error; PythonFMU alone answers fmi2OK, so only the values are compared)
        before = fronted.fmu.getReal([fixed.valueReference])
        with pytest.raises(FMICallException):
            fronted.fmu.setReal([fixed.valueReference], [before[0] + 1.0])
        alone.fmu.setReal([fixed.valueReference], [before[0] + 1.0])
        with pytest.raises(FMICallException):  # an unknown reference: fmi2Error, still usable
            fronted.fmu.getReal([fronted.reals[0], 10_000])
        for driven in (fronted, alone):
            assert driven.fmu.getReal([fixed.valueReference]) == before
            assert driven.fmu.getReal(driven.reals) == first[9][0]
    finally:
        fronted.close()
        alone.close()


def test_the_front_claims_the_table_of_the_slave_it_instantiated(fmus, tmp_path):
    constructed = slave_module._CONSTRUCTED
    me = threading.get_ident()
    constructed.pop(me, None)
    driven = _Driven(_without_front(fmus["ScalarPlant"], tmp_path), "alone")
    try:
        assert me in constructed  # PythonFMU alone: nobody asked for the table
    finally:
        driven.close()
    constructed.pop(me, None)
    driven = _Driven(fmus["ScalarPlant"], "fronted")
    try:
        assert me not in constructed  # the front took it right after fmi2Instantiate
    finally:
        driven.close()


def _vessel_slave(name: str):
    """A SupplyVessel slave constructed here, in Python, not by an FMU."""
    script = Path(__file__).resolve().parents[1] / "models" / "panfmu_supply_vessel.py"
    # a module name of its own: PythonFMU imports the slave script by its name
    spec = importlib.util.spec_from_file_location("memory_table_vessel", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.SupplyVessel(instance_name=name, resources=".")


def test_a_slave_left_on_the_thread_is_not_the_one_the_front_binds(fmus):
    """A slave constructed on this thread before (alive, in the registry) must not lend its
    table to the next FMU: the FMU's sets reach the FMU, not it."""
    earlier = _vessel_slave("earlier")
    before = {name: array.copy() for name, array in earlier.values.items()}
    driven = _Driven(fmus["SupplyVessel"], "fronted")
    try:
        assert threading.get_ident() not in slave_module._CONSTRUCTED
        inputs = _inputs(len(driven.inputs), seed=5)
        driven.run(inputs, 0.1)
        assert driven.fmu.getReal(driven.inputs) == inputs[-1].tolist()
    finally:
        driven.close()
    for name, array in earlier.values.items():
        np.testing.assert_array_equal(array, before[name])


def test_memory_table_addresses_are_the_variables():
    vessel = _vessel_slave("table")
    table = np.frombuffer(vessel.memory_table(), dtype=MEMORY_ENTRY)
    assert len(table) == max(vessel.vars) + 1
    kinds = {vr: int(table["kind"][vr]) for vr in vessel.vars}
    assert {k & (MEMORY_REAL | MEMORY_INTEGER) for k in kinds.values()} >= {MEMORY_REAL}
    unsettable = {vr for vr, k in kinds.items() if k and not k & MEMORY_SETTABLE}
    settable_causality = {"input", "parameter"}
    expected = {vr for vr, k in kinds.items() if k and (
        vr in vessel._fixed or vessel.vars[vr].causality.name not in settable_causality)}
    assert unsettable == expected and unsettable & vessel._fixed  # fixed ones and outputs
    for vr, kind in kinds.items():
        if kind & MEMORY_REAL:
            cell = ctypes.c_double.from_address(int(table["address"][vr]))
            cell.value = 0.25 + vr
            assert vessel.get_real([vr]) == [0.25 + vr]
        elif kind & MEMORY_INTEGER:
            cell = ctypes.c_int64.from_address(int(table["address"][vr]))
            cell.value = 7 + vr
            assert vessel.get_integer([vr]) == [7 + vr]
