"""The scenarios' SSP archives under our master, against the in-process loop and libcosim.

The FMUs are built from ``models/`` (``pan_fmu.build``) and packed as ``pan-fmu build`` does
(``pan_fmu.cosim.scenario_systems``); every co-simulation is run once per session and shared by
the tests that need it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pan_fmu.build import build_all
from pan_fmu.control.scalar import ScalarController
from pan_fmu.cosim import read_ssp, simulate, stepper
from pan_fmu.cosim.archive import unpacked
from pan_fmu.cosim.libcosim import simulate_libcosim
from pan_fmu.cosim.scenario_systems import pack_scenarios
from pan_fmu.loop import simulate_loop
from pan_fmu.scenarios import ScalarScenario, VesselScenario

#: short runs that still cross the first fault of each scenario (180 s, 61.3 s)
STOP = {"scalar": 185.0, "vessel": 83.55}
TOLERANCE = 1e-9


@pytest.fixture(scope="session")
def archives(tmp_path_factory) -> dict[str, Path]:
    """``<algorithm>/<scenario>.ssp`` over freshly built FMUs, the measurement delay fixed for
    the algorithm, and ``auto/<scenario>.ssp`` as `pan-fmu build` packs them (the delay found by
    the allocator)."""
    root = tmp_path_factory.mktemp("scenario_ssp")
    build_all(root / "fmus")
    out = {}
    for algorithm in ("gauss-seidel", "jacobi", None):
        folder = algorithm or "auto"
        for path in pack_scenarios(root / "fmus", root / folder, algorithm):
            out[f"{folder}/{path.stem}"] = path
    return out


class Runs:
    """Co-simulations of the archives, each computed once.

    ``runs[engine, algorithm, scenario, full]`` with ``engine`` "ours" (our master) or
    "libcosim" (on the same archive, Jacobi only), over :data:`STOP` or the full length.
    """

    def __init__(self, archives: dict[str, Path]):
        self.archives, self.results = archives, {}

    def __getitem__(self, key: tuple[str, str, str, bool]) -> np.ndarray:
        if key not in self.results:
            engine, algorithm, scenario, full = key
            ssp = self.archives[f"{algorithm}/{scenario}"]
            stop = None if full else STOP[scenario]
            self.results[key] = (simulate(ssp, stop, algorithm=algorithm) if engine == "ours"
                                 else simulate_libcosim(ssp, stop))
        return self.results[key]


@pytest.fixture(scope="session")
def runs(archives) -> Runs:
    return Runs(archives)


def assert_same(ours: np.ndarray, reference: np.ndarray, tolerance: float = TOLERANCE) -> None:
    """Same fields, same rows, every column equal to ``tolerance``."""
    assert set(ours.dtype.names) == set(reference.dtype.names)
    assert ours.shape == reference.shape
    for name in reference.dtype.names:
        np.testing.assert_allclose(ours[name].astype(float), reference[name].astype(float),
                                   rtol=0, atol=tolerance, err_msg=name)


# --- the archives carry the scenario defaults ---------------------------------------------------

def _parameters(ssp: Path) -> dict[str, dict]:
    with unpacked(ssp) as folder:
        system = read_ssp(ssp, folder)
    return system, {c.name: dict(c.parameters) for c in system.components}


def _table(parameters: dict, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """The array parameter ``name`` of the given shape, from its structured elements."""
    out = np.empty(shape)
    for index in np.ndindex(*shape):
        out[index] = parameters[f"{name}[{','.join(str(i + 1) for i in index)}]"]
    return out


def _check_faults(plant: dict, faults) -> None:
    k, m = faults.w_table.shape
    assert plant["fault_count"] == k
    np.testing.assert_array_equal(_table(plant, "fault_time", (k,)), faults.times)
    np.testing.assert_array_equal(_table(plant, "fault_w", (k, m)), faults.w_table)


def _check_allocator(allocator: dict, scenario, measurement_delay: int) -> None:
    n, m = scenario.B_matrix.shape
    np.testing.assert_array_equal(_table(allocator, "B", (n, m)), scenario.B_matrix)
    np.testing.assert_array_equal(_table(allocator, "umin", (m,)), np.full(m, scenario.umin))
    np.testing.assert_array_equal(_table(allocator, "umax", (m,)), np.full(m, scenario.umax))
    assert (allocator["method"], allocator["adaptive"]) == ("pan", scenario.adaptive)
    for field in ("forgetting", "p0", "p_min", "p_max", "jump_threshold", "jump_steps",
                  "min_regressor"):
        assert allocator[f"rls_{field}"] == getattr(scenario.rls, field), field
    assert allocator["excitation"] == scenario.excitation
    assert allocator["excitation_period"] == scenario.excitation_period
    assert allocator["measurement_delay"] == measurement_delay


@pytest.mark.parametrize(("algorithm", "delay"), [("gauss-seidel", 1), ("jacobi", 3)])
def test_scalar_archive_carries_the_scenario_defaults(archives, algorithm, delay):
    scenario = ScalarScenario()
    system, p = _parameters(archives[f"{algorithm}/scalar"])
    assert [c.name for c in system.components] == ["plant", "observer", "controller",
                                                   "allocator"]
    assert (system.start_time, system.stop_time, system.step_size) == (
        0.0, scenario.stop_time, scenario.step)
    assert (p["plant"]["A"], p["plant"]["x0"]) == (scenario.A, scenario.x0)
    np.testing.assert_array_equal(_table(p["plant"], "B", (3,)), scenario.B)
    _check_faults(p["plant"], scenario.faults)
    assert (p["observer"]["A"], p["observer"]["x0"]) == (scenario.A, scenario.x0)
    assert (p["controller"]["gain"], p["controller"]["A"]) == (scenario.gain, scenario.A)
    assert p["controller"]["ref_amplitude"] == scenario.reference_amplitude
    assert p["controller"]["ref_period"] == scenario.reference_period
    _check_allocator(p["allocator"], scenario, delay)


def test_vessel_archive_carries_the_scenario_defaults(archives):
    scenario = VesselScenario()
    system, p = _parameters(archives["gauss-seidel/vessel"])
    assert (system.stop_time, system.step_size) == (scenario.stop_time, scenario.step)
    plant = p["plant"]
    for name in ("M", "D"):
        np.testing.assert_array_equal(_table(plant, name, (3, 3)), getattr(scenario, name))
        np.testing.assert_array_equal(_table(p["observer"], name, (3, 3)),
                                      getattr(scenario, name))
    np.testing.assert_array_equal(_table(plant, "B", (3, 6)), scenario.B)
    assert (plant["k_b"], plant["bias_rate"], plant["bias_gain"]) == (
        scenario.k_b, scenario.bias_rate, scenario.bias_gain)
    assert (plant["seed"], plant["substeps"]) == (scenario.seed, scenario.substeps)
    _check_faults(plant, scenario.faults)
    controller = p["controller"]
    np.testing.assert_array_equal(_table(controller, "K_v", (3,)), np.full(3, scenario.K_v))
    np.testing.assert_array_equal(_table(controller, "K_eta", (3,)), np.full(3, scenario.K_eta))
    k = scenario.reference.times.size
    assert controller["ref_count"] == k
    np.testing.assert_array_equal(_table(controller, "ref_time", (k,)), scenario.reference.times)
    np.testing.assert_array_equal(_table(controller, "ref_eta", (k, 3)),
                                  scenario.reference.points)
    _check_allocator(p["allocator"], scenario, 1)


# --- the default archives: the delay found, under either algorithm ------------------------------

#: the largest deviation of a run with the delay found from the run with the delay given:
#: scalar, every column; vessel, w_hat and eta (the first calls, before the delay is
#: confirmed, are not learnt from)
FOUND_TOLERANCE = {"scalar": {"": 1e-12}, "vessel": {"w_hat": 0.01, "eta": 1e-3}}


@pytest.mark.parametrize("scenario", ["scalar", "vessel"])
@pytest.mark.parametrize(("algorithm", "delay"), [("gauss-seidel", 1), ("jacobi", 3)])
def test_the_default_archives_find_the_delay_under_either_algorithm(runs, archives, scenario,
                                                                     algorithm, delay):
    _, p = _parameters(archives[f"auto/{scenario}"])
    assert p["allocator"]["measurement_delay"] == 0
    found = simulate(archives[f"auto/{scenario}"], STOP[scenario], algorithm=algorithm)
    assert found["allocator.delay"][-1] == delay
    assert np.count_nonzero(np.diff(found["allocator.delay"])) <= 1  # found once, then kept
    given = runs["ours", algorithm, scenario, False]
    for part, tolerance in FOUND_TOLERANCE[scenario].items():
        for name in given.dtype.names:
            if part in name and name != "allocator.delay":
                np.testing.assert_allclose(found[name].astype(float), given[name].astype(float),
                                           rtol=0, atol=tolerance, err_msg=name)


def test_the_default_scalar_archive_runs_with_the_masters_default_algorithm(archives):
    """Packed for no algorithm, the scalar loop holds its reference under simulate's default
    (with the delay of Gauss-Seidel fixed, it diverged to 6e144 under Jacobi)."""
    result = simulate(archives["auto/scalar"], STOP["scalar"])
    assert np.max(np.abs(result["plant.x"])) < 3.0


# --- the co-simulation reproduces the in-process loop and libcosim ------------------------------

@pytest.mark.parametrize("scenario", ["scalar", "vessel"])
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_cosimulation_reproduces_the_in_process_loop(runs, scenario, algorithm):
    assert_same(runs["ours", algorithm, scenario, False],
                simulate_loop(scenario, "pan", algorithm=algorithm, stop_time=STOP[scenario]))


@pytest.mark.parametrize("scenario", ["scalar", "vessel"])
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_python_step_loop_gives_the_bits_of_the_compiled_stepper(runs, archives, scenario,
                                                                      algorithm, monkeypatch):
    assert stepper.library() is not None  # the shared runs were made by the compiled stepper
    compiled = runs["ours", algorithm, scenario, False]
    with monkeypatch.context() as patch:
        patch.setenv(stepper.ENVIRONMENT, "0")
        stepper.library.cache_clear()
        python = simulate(archives[f"{algorithm}/{scenario}"], STOP[scenario],
                          algorithm=algorithm)
    stepper.library.cache_clear()
    assert python.dtype == compiled.dtype
    for name in compiled.dtype.names:
        np.testing.assert_array_equal(python[name], compiled[name], err_msg=name)


@pytest.mark.parametrize("scenario", ["scalar", "vessel"])
def test_libcosim_reproduces_our_jacobi_run_of_the_same_archive(runs, scenario):
    """Every value to the bit; the times in the last bits (libcosim counts nanoseconds)."""
    ours = runs["ours", "jacobi", scenario, False]
    theirs = runs["libcosim", "jacobi", scenario, False]
    assert ours.dtype.names == theirs.dtype.names
    assert_same(ours, theirs)
    for name in ours.dtype.names[1:]:
        np.testing.assert_array_equal(ours[name], theirs[name], err_msg=name)


def test_jacobi_and_gauss_seidel_differ_by_one_step_per_link(runs):
    """The controller (plant -> controller, one link) sees x of this point or of the last one."""
    h = ScalarScenario().step
    for algorithm, lag in (("gauss-seidel", 0), ("jacobi", 1)):
        result = runs["ours", algorithm, "scalar", False]
        controller = ScalarController(reference=ScalarScenario().reference)
        x, v = result["plant.x"], result["controller.v[1]"]
        expected = [controller.step(k * h, h, x[k + 1 - lag]).v[0] for k in range(len(x) - 1)]
        np.testing.assert_allclose(v[1:], expected, rtol=0, atol=1e-12, err_msg=algorithm)
        assert np.ptp(x) > 1.0


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["scalar", "vessel"])
def test_full_length_scenarios_reproduce_the_loop_and_libcosim(runs, scenario):
    ours = runs["ours", "jacobi", scenario, True]
    assert_same(ours, simulate_loop(scenario, "pan", algorithm="jacobi"))
    assert_same(ours, runs["libcosim", "jacobi", scenario, True])
