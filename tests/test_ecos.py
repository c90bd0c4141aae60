"""The scenarios' SSP archives in Ecos, a native co-simulation host, against our master.

Ecos (``ecospy``'s programs, not its Python wrapper: see ``tests/native_hosts.py``) runs the
archives packed for the Jacobi algorithm, which is its fixed-step algorithm, in processes of
its own: its command line tool ``ecos`` and a C host over its library ``libecosc.so``. Both
must exit with status 0 and give the trajectories of :func:`pan_fmu.cosim.simulate` (Jacobi)
on the same archive: to 1e-9 from the C host (every bit printed), to the CSV's six decimals
from ``ecos``.
"""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree
from native_hosts import (
    EcosTools,
    compile_ecos_host,
    deviation,
    install_ecos,
    read_ecos_csv,
    run_ecos_cli,
    run_ecos_library,
    write_csv_config,
)

from pan_fmu.build import build_all
from pan_fmu.cosim import simulate
from pan_fmu.cosim.scenario_systems import pack_scenarios, scenario_system
from pan_fmu.cosim.ssp import PARAMETER_SET, pack_ssp
from pan_fmu.scenarios import SCENARIOS

#: Extra environment of the hosts' processes: none, the FMUs start their Python themselves
HOST_ENV: dict[str, str] = {}
#: agreement of the C host with our master (every value printed with 17 digits)
TOLERANCE = 1e-9
#: ``ecos`` writes reals with six decimals: half the last digit, plus TOLERANCE
CSV_TOLERANCE = 0.5e-6 + TOLERANCE
#: ``ecos`` writes its time with six significant digits
CSV_TIME_RTOL = 5e-6
#: horizon of the shorter scalar runs (s): before the reference step at 105 s, which Ecos's
#: clock (t += h, 1.7e-12 s behind k h by then) reaches one step late
SCALAR_SHORT = 100.0
#: how many consecutive ``ecos`` runs must all exit with status 0
REPEATS = 5


def _stop(scenario: str, full: bool) -> float:
    return float(SCENARIOS[scenario]().stop_time) if full else SCALAR_SHORT


@pytest.fixture(scope="module")
def archives(tmp_path_factory) -> dict[str, Path]:
    """``<scenario>.ssp`` packed for the Jacobi algorithm over freshly built FMUs."""
    root = tmp_path_factory.mktemp("ecos_ssp")
    build_all(root / "fmus")
    return {p.stem: p for p in pack_scenarios(root / "fmus", root / "jacobi", "jacobi")}


@pytest.fixture(scope="module")
def tools(tmp_path_factory) -> EcosTools:
    return install_ecos(tmp_path_factory.mktemp("ecos"))


@pytest.fixture(scope="module")
def c_host(tools) -> Path:
    return compile_ecos_host(tools)


class Runs:
    """Runs of the archives, each computed once: ``runs[host, scenario, full]``.

    ``host`` is "ours" (our master, Jacobi), "library" (the C host) or "cli" (``ecos``); the
    Ecos runs record the fields of ours and are :class:`native_hosts.HostRun`.
    """

    def __init__(self, archives, tools, c_host):
        self.archives, self.tools, self.c_host, self.results = archives, tools, c_host, {}

    def __getitem__(self, key: tuple[str, str, bool]):
        if key not in self.results:
            host, scenario, full = key
            ssp, stop = self.archives[scenario], _stop(scenario, full)
            if host == "ours":
                self.results[key] = simulate(ssp, stop, algorithm="jacobi")
            else:
                record = [n for n in self["ours", scenario, full].dtype.names if n != "time"]
                step = float(SCENARIOS[scenario]().step)
                run = (run_ecos_cli if host == "cli" else self._library)
                self.results[key] = run(self.tools, ssp, stop, step, record=record,
                                        env=HOST_ENV)
        return self.results[key]

    def _library(self, tools, ssp, stop, step, record, env):
        return run_ecos_library(tools, self.c_host, ssp, stop, step, record, env=env)


@pytest.fixture(scope="module")
def runs(archives, tools, c_host) -> Runs:
    return Runs(archives, tools, c_host)


def assert_host_agrees(run, ours: np.ndarray, tolerance: float, time_rtol: float = 0.0) -> None:
    """Exit status 0, one row per communication point, every recorded field to ``tolerance``,
    Ecos's clock to ``k h`` within ``time_rtol`` (relative) plus :data:`TOLERANCE`."""
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.result is not None, run.stderr[-2000:]
    assert run.result.shape == ours.shape
    np.testing.assert_array_equal(run.result["step"], np.arange(len(ours)))
    np.testing.assert_allclose(run.result["time"], ours["time"], rtol=time_rtol, atol=TOLERANCE)
    worst = deviation(ours, run.result, tolerance)
    assert worst.first_row is None, (f"{worst.first_field} differs by more than {tolerance:g} "
                                     f"from t = {ours['time'][worst.first_row]} s on; at most "
                                     f"{worst.value:.3g} ({worst.field})")


# --- what Ecos needs from the archives ------------------------------------------------------

@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_every_component_carries_the_one_parameter_set_ecos_applies(archives, scenario):
    with zipfile.ZipFile(archives[scenario]) as zf:
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
    components = root.findall(".//ssd:Component", ns)
    names = [[s.get("name") for s in c.findall(".//ssv:ParameterSet", ns)] for c in components]
    assert len(components) == 4
    assert names == [[PARAMETER_SET]] * 4


def test_ecos_without_the_parameter_set_runs_on_other_values(tools, archives):
    """Ecos applies no SSP parameter unless the set is named: the FMUs' start values then
    hold. An archive whose reference amplitude (1.5) is not the controller FMU's (2) shows it."""
    fmus = archives["scalar"].parent.parent / "fmus"
    system = scenario_system("scalar", fmus, "jacobi").with_parameters(
        {"controller": {"ref_amplitude": 1.5}})
    variant = pack_ssp(system, tools.folder / "amplitude" / "scalar.ssp")
    ours = simulate(variant, SCALAR_SHORT, algorithm="jacobi")
    record = ["plant.x", "allocator.u[1]"]
    run = run_ecos_cli(tools, variant, SCALAR_SHORT, SCENARIOS["scalar"]().step,
                       parameter_set=None, record=record, env=HOST_ENV,
                       folder=tools.folder / "no_set")
    assert run.returncode == 0, run.stderr[-2000:]
    assert np.max(np.abs(run.result["plant.x"] - ours["plant.x"])) > 0.4


# --- the C host over libecosc.so: every bit -------------------------------------------------

def test_c_host_runs_the_scalar_archive_as_our_master(runs):
    assert_host_agrees(runs["library", "scalar", False], runs["ours", "scalar", False],
                       TOLERANCE)


@pytest.mark.slow
def test_c_host_runs_the_full_vessel_archive_as_our_master(runs):
    assert_host_agrees(runs["library", "vessel", True], runs["ours", "vessel", True],
                       TOLERANCE)


@pytest.mark.slow
def test_c_host_runs_the_full_scalar_archive_as_our_master(runs):
    """Ecos's clock t += h is 1.7e-12 s behind k h at 105 s; the FMUs read it on the grid, so the
    reference step lands on the same step as under our master."""
    assert_host_agrees(runs["library", "scalar", True], runs["ours", "scalar", True],
                       TOLERANCE)


# --- the ecos command line: its CSV's six decimals ------------------------------------------

def test_ecos_cli_runs_the_scalar_archive_as_our_master(runs):
    assert_host_agrees(runs["cli", "scalar", False], runs["ours", "scalar", False],
                       CSV_TOLERANCE, CSV_TIME_RTOL)


@pytest.mark.slow
def test_ecos_cli_runs_the_full_vessel_archive_as_our_master(runs):
    assert_host_agrees(runs["cli", "vessel", True], runs["ours", "vessel", True],
                       CSV_TOLERANCE, CSV_TIME_RTOL)


@pytest.mark.slow
def test_ecos_cli_exits_cleanly_run_after_run(runs, tools, archives):
    """Consecutive runs, serial and parallel stepping: status 0 and the same CSV each time."""
    record = ["plant.x", "controller.v[1]", "allocator.u[1]", "allocator.w_hat[2]"]
    step = SCENARIOS["scalar"]().step
    results = []
    for k in range(REPEATS):
        run = run_ecos_cli(tools, archives["scalar"], 20.0, step, record=record,
                           parallel=k % 2 == 0, env=HOST_ENV, folder=tools.folder / f"run{k}")
        assert run.returncode == 0, f"run {k}: {run.stderr[-2000:]}"
        results.append(run.result)
    for result in results[1:]:
        for name in record:
            np.testing.assert_array_equal(result[name], results[0][name], err_msg=name)


# --- reading Ecos's CSV ---------------------------------------------------------------------

def test_ecos_csv_with_commas_in_names_is_read_by_column(tmp_path):
    path = tmp_path / "system.csv"
    path.write_text("iterations, time, plant::fault_w[1,2][REAL], plant::count[INT], "
                    "a::on[BOOL], a::method[STR]\n"
                    "0, 0, 1.000000, 3, 1, pan\n"
                    "1, 0.1, -0.250000, 4, 0, pan\n")
    result = read_ecos_csv(path)
    assert result.dtype.names == ("step", "time", "plant.fault_w[1,2]", "plant.count", "a.on",
                                  "a.method")
    np.testing.assert_array_equal(result["plant.fault_w[1,2]"], [1.0, -0.25])
    np.testing.assert_array_equal(result["plant.count"], [3, 4])
    np.testing.assert_array_equal(result["a.on"], [True, False])
    assert list(result["a.method"]) == ["pan", "pan"]


@pytest.mark.parametrize(("text", "message"), [
    ("", "empty"),
    ("time, x\n", "header starts"),
    ("iterations, time, plant::x\n", "column 'plant::x'"),
    ("iterations, time, a::s[STR]\n0, 0, one, two\n", "line 2 has 4 fields"),
    ("iterations, time, a::x[REAL]\n0, 0, nan-ish\n", "column 'a.x'"),
])
def test_malformed_ecos_csv_is_refused_by_name(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        read_ecos_csv(path)


def test_csv_config_names_components_and_variables(tmp_path):
    path = write_csv_config(["plant.x", "plant.fault_w[1,2]", "allocator.u[1]"],
                            tmp_path / "CsvConfig.xml")
    root = etree.parse(str(path)).getroot()
    ns = {"ecos": root.nsmap["ecos"]}
    found = {c.get("name"): [v.get("name") for v in c.findall("ecos:variable", ns)]
             for c in root.findall("ecos:components/ecos:component", ns)}
    assert found == {"plant": ["x", "fault_w[1,2]"], "allocator": ["u[1]"]}
    with pytest.raises(ValueError, match="record: 'x'"):
        write_csv_config(["x"], tmp_path / "bad.xml")


# --- proxyfmu: every FMU in a process of its own ------------------------------------------------

def _proxied(ssp: Path, folder: Path) -> Path:
    """A copy of ``ssp`` whose components Ecos runs through ``proxyfmu``, each FMU in its own
    process (``proxyfmu://localhost?file=...`` as their source)."""
    proxied = folder / f"{ssp.stem}_proxyfmu.ssp"
    with zipfile.ZipFile(ssp) as source, zipfile.ZipFile(proxied, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "SystemStructure.ssd":
                text, count = re.subn(r'source="(resources/[^"]+\.fmu)"',
                                      r'source="proxyfmu://localhost?file=\1"', data.decode())
                assert count == 4
                data = text.encode()
            target.writestr(item, data)
    return proxied


def test_proxyfmu_runs_each_fmu_in_a_process_of_its_own_as_our_master(runs, tools, archives,
                                                                       tmp_path):
    ours = runs["ours", "scalar", False]
    record = [n for n in ours.dtype.names if n != "time"]
    run = run_ecos_cli(tools, _proxied(archives["scalar"], tmp_path), SCALAR_SHORT,
                       float(SCENARIOS["scalar"]().step), record=record, env=HOST_ENV,
                       folder=tools.folder / "proxied_run")
    assert_host_agrees(run, ours, CSV_TOLERANCE, CSV_TIME_RTOL)


def test_an_fmu_that_cannot_start_leaves_ecos_at_status_0_with_zeros(tools, archives, tmp_path):
    """What an Ecos user must know: when the FMUs cannot start (here: no Python where
    ``PAN_FMU_PYTHON`` points), ``ecos`` still exits 0 and writes zeros; the FMUs' reason is in
    its log at level debug (or trace) only."""
    env = {"PAN_FMU_PYTHON": "/no/such/python3"}
    quiet = run_ecos_cli(tools, archives["scalar"], 1.0, 0.1, record=["plant.x"], env=env,
                         folder=tmp_path / "warn")
    assert quiet.returncode == 0 and "/no/such/python3" not in quiet.stdout + quiet.stderr
    assert quiet.result is not None and not np.any(quiet.result["plant.x"])
    told = run_ecos_cli(tools, archives["scalar"], 1.0, 0.1, record=["plant.x"], env=env,
                        folder=tmp_path / "debug", log_level="debug")
    assert told.returncode == 0
    assert "Python /no/such/python3 (from PAN_FMU_PYTHON) does not exist" in told.stdout
