"""Vehicle files: the paper's two agree with the scenarios, the examples load, every mistake is
an error naming its key, and ``pan-fmu export allocator`` exits with status 2 writing nothing."""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from pan_fmu import cli
from pan_fmu.build import VEHICLES_DIR, paper_vehicles
from pan_fmu.scenarios import ScalarScenario, VesselScenario
from pan_fmu.vehicle import KEYS, VehicleError, load_vehicle, parse_vehicle

EXAMPLES = sorted(VEHICLES_DIR.glob("*.toml"))
VALID = {
    "name": "Rover", "B": [[1.0, 0.5, 0.0], [0.0, 1.0, -1.0]], "umin": -1.0,
    "umax": [1.0, 2.0, 1.0],
    "actuators": {"units": "N", "rate_limit": 4.0},
    "experiment": {"stop_time": 5.0, "step": 0.05},
}


@pytest.mark.parametrize("file,scenario", [("paper_scalar.toml", ScalarScenario()),
                                           ("paper_vessel.toml", VesselScenario())])
def test_paper_vehicle_files_carry_the_scenario_values(file, scenario):
    vehicle = load_vehicle(VEHICLES_DIR / file)
    assert np.array_equal(vehicle.B, scenario.B_matrix)  # bit for bit
    ones = np.ones(vehicle.m)
    assert np.array_equal(vehicle.umin, scenario.umin * ones)
    assert np.array_equal(vehicle.umax, scenario.umax * ones)
    assert vehicle.rls == scenario.rls
    assert (vehicle.adaptive, vehicle.excitation, vehicle.excitation_period) == (
        scenario.adaptive, scenario.excitation, scenario.excitation_period)
    assert (vehicle.method, vehicle.measurement_delay) == ("pan", "auto")
    assert (vehicle.experiment.start_time, vehicle.experiment.stop_time,
            vehicle.experiment.step) == (0.0, scenario.stop_time, scenario.step)
    assert vehicle.rate_limit is None and np.array_equal(vehicle.w0, ones)


def test_examples_load_cite_their_source_and_round_trip():
    assert {p.name for p in paper_vehicles()} == {"paper_scalar.toml", "paper_vessel.toml"}
    sizes = {}
    for path in EXAMPLES:
        vehicle = load_vehicle(path)
        assert vehicle.source, path.name
        again = parse_vehicle(vehicle.to_dict())
        assert np.array_equal(again.B, vehicle.B) and again.to_dict() == vehicle.to_dict()
        sizes[vehicle.name] = (vehicle.n, vehicle.m)
    assert sizes == {"Allocator_n1m3": (1, 3), "Allocator_n3m6": (3, 6), "Hexacopter": (4, 6),
                     "Drillship": (3, 12), "ADMIRE": (3, 4), "HARV": (3, 10),
                     "Octocopter": (4, 8)}


def test_defaults_and_scaled_b():
    vehicle = parse_vehicle({**VALID, "B_scale": 2.0})
    assert np.array_equal(vehicle.B, 2.0 * np.array(VALID["B"]))
    assert np.array_equal(vehicle.umin, [-1.0, -1.0, -1.0])
    assert [c.unit for c in vehicle.virtual] == ["1", "1"]
    assert [c.unit for c in vehicle.actuators] == ["N"] * 3
    assert vehicle.rate_options() == {"rate_max": pytest.approx([4.0] * 3), "dt": 0.05}
    assert vehicle.method == "pan" and vehicle.adaptive and vehicle.excitation == 0.0


def _with(path: str, value):
    """VALID with the key ``path`` ("table.key" or "key") set to ``value`` (None: removed)."""
    data = copy.deepcopy(VALID)
    *tables, key = path.split(".")
    target = data
    for table in tables:
        target = target.setdefault(table, {})
    if value is None:
        target.pop(key, None)
    else:
        target[key] = value
    return data


MISTAKES = [
    ("name", None, "name: missing"),
    ("name", "2nd_try", "name: '2nd_try' is not an identifier"),
    ("name", "class", "name: 'class' is not an identifier"),
    ("B", None, "B: missing"),
    ("B", [[1.0, 2.0, 3.0], [1.0, 2.0]], "B: row 2 has 2 elements, row 1 has 3"),
    ("B", [[1.0, math.nan, 3.0], [1.0, 2.0, 3.0]], "B[1,2]: must be finite"),
    ("B", [[1.0, math.inf, 3.0], [1.0, 2.0, 3.0]], "B[1,2]: must be finite"),
    ("B", [[1.0, "2", 3.0], [1.0, 2.0, 3.0]], "B[1,2]: must be a number"),
    ("B", [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], "B: B must be a finite, nonzero"),
    ("B", [[]], "B: row 1 is empty"),
    ("B", 1.0, "B: must be a list of n >= 1 rows"),
    ("B_scale", math.nan, "B_scale: must be finite"),
    ("umin", [-1.0, -1.0], "umin: has 2 elements, expected 3"),
    ("umin", 1.0, "umin: must be < umax, violated for actuator(s) [1, 3]"),
    ("umax", [1.0, math.nan, 1.0], "umax[2]: must be finite"),
    ("umax", True, "umax: must be a number"),
    ("colour", "red", "colour: unknown key"),
    ("rls.forgeting", 0.9, "rls.forgeting: unknown key"),
    ("rls.forgetting", 1.5, "rls.forgetting must be in (0, 1]"),
    ("rls.p_min", 10.0, "rls.p_min, rls.p0, rls.p_max must satisfy"),
    ("rls.jump_steps", 2.5, "rls.jump_steps must be an integer"),
    ("rls.estimate_bias", 1, "rls.estimate_bias must be a Boolean"),
    ("rls.jump_floor", math.nan, "rls.jump_floor must be finite"),
    ("virtual.units", ["N", "furlong"], "virtual.units[2]: unit 'furlong' is not known"),
    ("virtual.names", ["x"], "virtual.names: must be a list of 2 strings"),
    ("virtual.names", "x", "virtual.names: must be a list of 2 strings"),
    ("virtual.descriptions", ["a", 3], "virtual.descriptions[2]: must be a string"),
    ("actuators.rate_limit", [1.0, 0.0, 1.0], "actuators.rate_limit: must be > 0"),
    ("experiment", None, "actuators.rate_limit: needs experiment.step"),
    ("experiment.step", -0.1, "experiment.step: must be in (0, stop_time - start_time]"),
    ("experiment.stop_time", None, "experiment.stop_time: missing"),
    ("experiment.start_time", 9.0, "experiment.stop_time: must be > start_time"),
    ("allocator.method", "simplex", "allocator.method: must be one of"),
    ("allocator.adaptive", "yes", "allocator.adaptive: must be true or false"),
    ("allocator.w0", 1.5, "allocator.w0: w0 must lie in [0, 1]"),
    ("allocator.excitation", -0.1, "allocator.excitation: must be >= 0"),
    ("allocator.excitation_period", 0.0, "allocator.excitation_period: must be > 0"),
    ("allocator.measurement_delay", 0, 'allocator.measurement_delay: must be "auto" or an integer '
     "in [1, 100], got 0"),
    ("allocator.measurement_delay", 1.5, "allocator.measurement_delay: must be \"auto\" or an "
     "integer in [1, 100], got 1.5"),
    ("allocator.measurement_delay", 101, "got 101"),
    ("allocator.measurement_delay", "fast", "got 'fast'"),
]


@pytest.mark.parametrize("path,value,message", MISTAKES, ids=[m[0] for m in MISTAKES])
def test_every_mistake_is_an_error_naming_the_key(path, value, message):
    with pytest.raises(VehicleError) as error:
        parse_vehicle(_with(path, value), origin="rover.toml")
    assert str(error.value).startswith("rover.toml: ")
    assert message in str(error.value)


def test_a_table_that_is_not_a_table_is_named():
    with pytest.raises(VehicleError, match=r"^vehicle: rls: must be a table \[rls\]"):
        parse_vehicle({**VALID, "rls": 0.9})


def test_every_documented_key_is_accepted():
    data = {**VALID, "description": "d", "source": "s",
            "virtual": {"names": ["a", "b"], "units": "N", "descriptions": "force"},
            "allocator": {"method": "qp", "adaptive": False, "excitation": 0.1,
                          "excitation_period": 3.0, "measurement_delay": 3, "w0": 0.5},
            "rls": {f.name: getattr(VesselScenario().rls, f.name)
                    for f in dataclasses.fields(VesselScenario().rls)}}
    data["experiment"] = {"start_time": 1.0, "stop_time": 5.0, "step": 0.05}
    assert set(data) <= set(KEYS[""]) | set(KEYS)
    vehicle = parse_vehicle(data)
    assert vehicle.method == "qp" and vehicle.measurement_delay == 3
    assert vehicle.rls == VesselScenario().rls and vehicle.experiment.start_time == 1.0


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "vehicle.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("text,message", [
    ('name = "Rover"\nB = [[1.0, 2.0]]\numin = -1.0\numax = 1.0\n[rls]\nforgeting = 0.9\n',
     "rls.forgeting: unknown key"),
    ('name = "Rover"\nB = [[1.0, nan]]\numin = -1.0\numax = 1.0\n', "B[1,2]: must be finite"),
    ('name = "Rover"\nB = [[1.0, 2.0]]\numin = [1.0, -1.0]\numax = 1.0\n',
     "umin: must be < umax, violated for actuator(s) [1]"),
    ('name = "Rover"\nB = [[1.0, 2.0]\n', "not a TOML file"),
])
def test_cli_export_exits_2_naming_the_key_and_writes_nothing(tmp_path, capsys, text, message):
    out = tmp_path / "out"
    status = cli.main(["export", "allocator", str(_write(tmp_path, text)), "--out", str(out)])
    assert status == 2
    err = capsys.readouterr().err
    assert err.startswith("pan-fmu export allocator: error: ") and message in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_cli_export_of_a_missing_file_exits_2(tmp_path, capsys):
    assert cli.main(["export", "allocator", str(tmp_path / "none.toml")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_cli_export_without_a_kind_is_a_usage_error():
    with pytest.raises(SystemExit) as done:
        cli.main(["export"])
    assert done.value.code == 2


def test_cli_export_writes_a_valid_fmu_and_prints_its_path(tmp_path, capsys):
    from fmpy.validation import validate_fmu

    out = tmp_path / "out"
    status = cli.main(["export", "allocator", str(VEHICLES_DIR / "admire.toml"), "--out", str(out)])
    assert status == 0
    assert capsys.readouterr().out.strip() == str(out / "ADMIRE.fmu")
    assert sorted(p.name for p in out.iterdir()) == ["ADMIRE.fmu"]
    assert validate_fmu(str(out / "ADMIRE.fmu")) == []
