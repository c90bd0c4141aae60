"""The command line of pan-fmu: help, wrong values, and every command on short stop times.

The runs go through the FMUs and SSPs that ``make build`` (``python build_fmu.py``) leaves in
``build/``; without them these tests fail, saying so. Each co-simulated run is checked against
the in-process loop of the library (:func:`pan_fmu.loop.simulate_loop`), so an option that did
not reach its FMU parameter would show.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from pan_fmu.campaign.config import parse_config
from pan_fmu.campaign.report import reproduce_command, write_report
from pan_fmu.campaign.runners import make_runner, scenario_of
from pan_fmu.campaign.sampling import Fault, draw_runs
from pan_fmu.campaign.store import SummaryStore
from pan_fmu.campaign.task import execute
from pan_fmu.cli import COMMANDS, main
from pan_fmu.experiment.figures import estimate_figure, indexed, position_figure
from pan_fmu.experiment.report import markdown_table, metrics_table
from pan_fmu.experiment.settings import RunSettings
from pan_fmu.loop import simulate_loop

ROOT = Path(__file__).resolve().parents[1]
BUILD = Path(os.environ.get("PAN_FMU_BUILD", ROOT / "build"))
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def build_dir() -> Path:
    missing = [p for p in (BUILD / "scalar.ssp", BUILD / "vessel.ssp") if not p.is_file()]
    if missing:
        pytest.fail(f"{missing[0]} is missing: run `make build` (python build_fmu.py) first")
    return BUILD


#: appended to the ScalarPlant's slave script: a plant FMU whose steps from t = 1 s fail
FAILING_PLANT = """

_step = ScalarPlant.do_step


def _failing_step(self, current_time, step_size):
    if current_time >= 1.0 - 1e-9:
        self.log(f"t = {current_time:g} s: this test plant fails from 1 s on")
        return False
    return _step(self, current_time, step_size)


ScalarPlant.do_step = _failing_step
"""


@pytest.fixture(scope="module")
def failing_build(build_dir, tmp_path_factory) -> Path:
    """A build folder whose scalar.ssp has a plant that fails from t = 1 s (vessel.ssp as built)."""
    from pan_fmu.fmi.build import build_fmu, compile_front

    folder = tmp_path_factory.mktemp("failing_build")
    # a module name of its own: PythonFMU imports the slave script by its name, and a process
    # that has loaded the real plant FMU already holds panfmu_scalar_plant
    script = folder / "panfmu_failing_scalar_plant.py"
    script.write_text((ROOT / "models" / "panfmu_scalar_plant.py").read_text() + FAILING_PLANT)
    plant = build_fmu(script, folder / "fmus", compile_front(folder))
    with zipfile.ZipFile(build_dir / "scalar.ssp") as source, \
            zipfile.ZipFile(folder / "scalar.ssp", "w") as target:
        for name in source.namelist():
            data = plant.read_bytes() if name == "resources/plant.fmu" else source.read(name)
            target.writestr(name, data)
    (folder / "vessel.ssp").symlink_to(build_dir / "vessel.ssp")
    return folder


def cli(capsys, *argv: str) -> tuple[int, str, str]:
    """Run ``pan-fmu argv`` in process; return the exit status, stdout and stderr."""
    try:
        status = main([str(a) for a in argv])
    except SystemExit as exit_:
        status = exit_.code
    out, err = capsys.readouterr()
    return status, out, err


def assert_png(path: Path) -> None:
    assert path.is_file(), path
    assert path.read_bytes()[:8] == PNG, path


def loop_of(settings: RunSettings) -> np.ndarray:
    """The library's in-process run of the same settings."""
    return simulate_loop(settings.model, settings.allocator, algorithm=settings.algorithm)


def assert_same_run(result: np.ndarray, reference: np.ndarray, fields: list[str]) -> None:
    assert result.shape == reference.shape
    for name in ["time", *fields]:
        np.testing.assert_allclose(result[name], reference[name], rtol=0, atol=1e-9,
                                   err_msg=name)


@pytest.mark.parametrize("command", list(COMMANDS))
def test_help_of_every_command(capsys, command):
    status, out, _ = cli(capsys, command, "--help")
    assert status == 0
    assert out.startswith(f"usage: pan-fmu {command}")


def test_run_help_lists_every_option(capsys):
    _, out, _ = cli(capsys, "run", "--help")
    for option in ("--allocator", "--no-adapt", "--excitation", "--seed", "--stop-time",
                   "--algorithm", "--fault", "--reference", "--out", "{scalar,vessel}",
                   "pan,pinv,rpi,direct,qp"):
        assert option in out, option


@pytest.mark.parametrize("argv", [
    ["run", "ship"],
    ["run", "vessel", "--allocator", "lp"],
    ["run", "vessel", "--seed", "-1"],
    ["run", "vessel", "--seed", "1.5"],
    ["run", "scalar", "--stop-time", "0"],
    ["run", "scalar", "--excitation", "nan"],
    ["run", "scalar", "--algorithm", "newton"],
    ["run", "scalar", "--fault", "2-loss"],
    ["run", "scalar", "--fault", "4:effectiveness:0@1"],
    ["run", "scalar", "--fault", "1:broken:0@1"],
    ["run", "scalar", "--fault", "1:effectiveness:1.5@1"],
    ["run", "scalar", "--fault", "1:stuck:9@1"],
    ["run", "scalar", "--fault", "1:effectiveness:0@-1"],
    ["run", "scalar", "--no-faults", "--fault", "1:effectiveness:0@1"],
    ["run", "scalar", "--reference", "period"],
    ["run", "scalar", "--reference", "period=0"],
    ["run", "scalar", "--reference", "period=nan"],
    ["run", "vessel", "--reference", "amplitude=1"],
    ["compare", "scalar", "--allocators", "pan,foo"],
    ["compare", "scalar", "--excitation", "0"],
    ["demo", "--phases", "build,paint"],
    ["run"],
    ["paint"],
    [],
])
def test_wrong_value_is_one_line_and_status_2(capsys, argv):
    status, _, err = cli(capsys, *argv)
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], err


def test_wrong_value_from_the_console_script_has_no_traceback():
    process = subprocess.run([sys.executable, "-m", "pan_fmu.cli", "run", "vessel",
                              "--allocator", "lp"], capture_output=True, text=True, timeout=60)
    assert process.returncode == 2
    assert process.stderr.count("\n") == 1 and "Traceback" not in process.stderr
    assert "invalid choice: 'lp'" in process.stderr


def test_console_script_ends_with_the_commands_status(tmp_path, build_dir):
    argv = [sys.executable, "-m", "pan_fmu.cli", "run", "scalar", "--stop-time", "1", "--out",
            tmp_path, "--build-dir", build_dir]
    process = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert process.returncode == 0, process.stderr[-2000:]
    assert process.stdout.startswith("# scalar scenario, pan")  # everything flushed
    missing = subprocess.run(argv[:-1] + [tmp_path / "none"], capture_output=True, text=True,
                             timeout=120)
    assert missing.returncode == 1 and "pan-fmu build" in missing.stderr


#: ``pan-fmu`` that sends itself SIGINT when the plant FMU steps from t = 1 s (its block, the
#: library's, which the FMU runs in this process): a Ctrl-C in the middle of the co-simulation,
#: at the same point on any machine, whether the master steps in C or in Python
INTERRUPTED_CLI = """
import os, signal, sys
from pan_fmu.cli import main
from pan_fmu.plants.scalar import ScalarPlant
step = ScalarPlant.step
def step_then_interrupt(self, t, h, u):
    if t >= 1.0:
        os.kill(os.getpid(), signal.SIGINT)
    return step(self, t, h, u)
ScalarPlant.step = step_then_interrupt
sys.argv[0] = "pan-fmu"
sys.exit(main())
"""


def test_ctrl_c_during_a_run_ends_in_one_line_and_status_130(tmp_path, build_dir):
    process = subprocess.run([sys.executable, "-c", INTERRUPTED_CLI, "run", "scalar", "--out",
                              tmp_path, "--build-dir", build_dir], capture_output=True,
                             timeout=120)
    assert process.returncode == 130, process.stderr[-2000:]
    lines = process.stderr.decode().replace("\r", "\n").splitlines()
    assert lines[-1] == "pan-fmu run: interrupted"
    assert b"Traceback" not in process.stderr
    assert not (tmp_path / "report.md").exists()


def test_missing_build_says_how_to_build(capsys, tmp_path):
    status, _, err = cli(capsys, "run", "scalar", "--build-dir", tmp_path / "none",
                         "--out", tmp_path)
    assert status == 1
    assert "pan-fmu build" in err and "Traceback" not in err


def test_failing_fmu_is_one_line_and_status_1(capsys, tmp_path, build_dir):
    from pan_fmu.cosim import read_ssp, simulate
    from pan_fmu.cosim.archive import unpacked
    from pan_fmu.experiment.commands import guarded

    def work():  # the scalar system with a forgetting factor the allocator FMU refuses
        ssp = build_dir / "scalar.ssp"
        with unpacked(ssp, prefix="pan_fmu_test_") as folder:
            system = read_ssp(ssp, folder).with_parameters({"allocator": {"rls_forgetting": 2.0}})
            return simulate(system, stop_time=1.0)

    assert guarded("run", work, tmp_path / "result.csv") == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pan-fmu run: error: FMU 'allocator'")
    assert "rls_forgetting" in err


def test_run_whose_fmu_fails_writes_the_rows_recorded_until_then(capsys, tmp_path,
                                                                 failing_build):
    status, out, err = cli(capsys, "run", "scalar", "--stop-time", "3", "--out", tmp_path,
                           "--build-dir", failing_build)
    assert status == 1
    assert "FMU 'plant': fmi2DoStep failed at t = 1 s" in err and "Traceback" not in err
    assert f"rows recorded until the failure: {tmp_path / 'result.csv'}" in err
    result = read_csv(tmp_path / "result.csv")
    assert result["time"][-1] == pytest.approx(1.0) and len(result) == 11
    reference = loop_of(RunSettings("scalar", stop_time=3.0))[:11]
    assert_same_run(result, reference, list(result.dtype.names[1:]))
    assert not (tmp_path / "report.md").exists()


def test_run_scalar_writes_csv_report_figures(capsys, tmp_path, build_dir):
    status, out, _ = cli(capsys, "run", "scalar", "--stop-time", "3", "--out", tmp_path,
                         "--build-dir", build_dir)
    assert status == 0
    result = read_csv(tmp_path / "result.csv")
    assert result.dtype.names[0] == "time" and "plant.x" in result.dtype.names
    assert result["time"][-1] == pytest.approx(3.0) and len(result) == 31
    u = np.column_stack([result[n] for n in indexed(result, "allocator.u")])
    assert u.shape[1] == 3 and np.all(np.abs(u) <= 5.0)
    assert_same_run(result, loop_of(RunSettings("scalar", stop_time=3.0)),
                    ["plant.x", "allocator.u[1]", "allocator.u[3]", "allocator.w_hat[2]"])
    report = (tmp_path / "report.md").read_text()
    assert report == out.rstrip("\n") + "\n"
    assert "| pan |" in report and "iae plant.x" in report and "![states](states.png)" in report
    for name in ("states", "estimates"):
        assert_png(tmp_path / f"{name}.png")


def test_run_vessel_options_reach_the_fmus(capsys, tmp_path, build_dir):
    argv = ["run", "vessel", "--allocator", "rpi", "--no-adapt", "--excitation", "0", "--seed",
            "3", "--algorithm", "jacobi", "--stop-time", "3", "--out", tmp_path,
            "--build-dir", build_dir]
    assert cli(capsys, *argv)[0] == 0
    result = read_csv(tmp_path / "result.csv")
    assert len(result) == 12  # 3 s rounded to 11 steps of 0.2785 s
    w_hat = np.column_stack([result[n] for n in indexed(result, "allocator.w_hat")])
    assert np.all(w_hat == 1.0)  # --no-adapt: the estimate stays at its start value
    settings = RunSettings("vessel", "rpi", adaptive=False, excitation=0.0, seed=3,
                           stop_time=3.0, algorithm="jacobi")
    fields = ["plant.eta[1]", "plant.eta[2]", "plant.nu[3]", "allocator.u[1]", "allocator.u[5]"]
    assert_same_run(result, loop_of(settings), fields)
    other_seed = loop_of(RunSettings("vessel", "rpi", adaptive=False, excitation=0.0, seed=4,
                                     stop_time=3.0, algorithm="jacobi"))
    assert not np.array_equal(result["plant.nu[2]"], other_seed["plant.nu[2]"])


def test_run_vessel_fault_and_reference_tokens_reach_the_fmus(capsys, tmp_path, build_dir):
    """A loss and a stuck thruster, and the set-point x of the reference (from 5.57 s on)."""
    argv = ["run", "vessel", "--stop-time", "8", "--fault", "2:effectiveness:0@0.5", "--fault",
            "5:stuck:-0.3@1.2", "--reference", "x=1.5", "--out", tmp_path, "--build-dir",
            build_dir]
    assert cli(capsys, *argv)[0] == 0
    result = read_csv(tmp_path / "result.csv")
    faults = (Fault(2, 0.5, "effectiveness", 0.0), Fault(5, 1.2, "stuck", -0.3))
    settings = RunSettings("vessel", stop_time=8.0, faults=faults, reference=(("x", 1.5),))
    assert_same_run(result, loop_of(settings), list(result.dtype.names[1:]))
    after = result["time"] > 1.2
    assert np.all(result["plant.w[2]"][after] == 0.0) and np.all(result["plant.w[5]"] == 1.0)
    default = loop_of(RunSettings("vessel", stop_time=8.0, faults=faults))
    # the set-point x = 1.5, not 2, from 5.57 s on: a smaller surge demand
    assert result["controller.v[1]"][-1] < default["controller.v[1]"][-1] - 0.01
    report = (tmp_path / "report.md").read_text()
    assert "| faults | 2:effectiveness:0@0.5 5:stuck:-0.3@1.2 |" in report


def test_run_with_no_faults_is_the_fault_free_plant(capsys, tmp_path, build_dir):
    """``--no-faults`` (what a campaign's report writes for a case drawn with no fault)."""
    argv = ["run", "scalar", "--stop-time", "200", "--no-faults", "--out", tmp_path,
            "--build-dir", build_dir]
    assert cli(capsys, *argv)[0] == 0
    result = read_csv(tmp_path / "result.csv")
    assert all(np.all(result[f"plant.w[{j}]"] == 1.0) for j in (1, 2, 3))  # (45) would fail 3
    assert_same_run(result, loop_of(RunSettings("scalar", stop_time=200.0, faults=())),
                    list(result.dtype.names[1:]))
    row = {"run_id": "00000-pan", "scenario": "scalar", "allocator": "pan", "seed": "0",
           "faults": "", "reference": ""}
    assert reproduce_command(row, 200.0, "gauss-seidel", True, None).split()[-3] == "--no-faults"


def test_command_of_a_campaign_report_repeats_the_campaigns_cosimulation(capsys, tmp_path,
                                                                         build_dir):
    """The worst-case command line of a campaign's report, run as written (but --out and
    --build-dir), gives the campaign's own co-simulation of that case."""
    config = parse_config({
        "campaign": {"scenario": "scalar", "runs": 1, "seed": 5, "allocators": ["qp"],
                     "stop_time": 3.0},
        "faults": {"count": [2, 2], "time": [0.5, 2.5], "kinds": {"effectiveness": 1, "stuck": 1}},
        "reference": {"amplitude": [0.5, 1.8]}})
    (spec,) = draw_runs(config)
    assert {f.kind for f in spec.faults} == {"effectiveness", "stuck"}
    loop = make_runner(replace(config, runner="loop"))
    store = SummaryStore(tmp_path / "campaign", config.to_dict(), loop.metric_names)
    store.append(execute(spec, loop))
    rerun = {"stop_time": config.stop_time, "algorithm": config.algorithm,
             "adaptive": config.adaptive, "excitation": config.excitation}
    report = write_report(store.rows(), loop.headlines, tmp_path / "campaign", "campaign", rerun)
    argv = shlex.split(re.findall(r"`(pan-fmu run [^`]*)`", report.read_text())[0])
    assert argv[-2:] == ["--out", f"out/{spec.run_id}"] and argv.count("--fault") == 2
    status, _, err = cli(capsys, *argv[1:-1], tmp_path / "run", "--build-dir", build_dir)
    assert status == 0, err
    result = read_csv(tmp_path / "run" / "result.csv")
    cosim = make_runner(config).simulate(spec, scenario_of(spec))
    assert_same_run(result, cosim, list(cosim.dtype.names[1:]))
    loss = next(f for f in spec.faults if f.kind == "effectiveness")
    assert result[f"plant.w[{loss.actuator}]"][-1] == loss.value


def test_compare_scalar_draws_figures_8_to_11(capsys, tmp_path, build_dir):
    status, _, _ = cli(capsys, "compare", "scalar", "--allocators", "pan,qp", "--stop-time",
                       "2", "--out", tmp_path, "--build-dir", build_dir)
    assert status == 0
    for name in ("fig08_states", "fig09_estimates", "fig10_estimates", "fig11_states"):
        assert_png(tmp_path / f"{name}.png")
    results = {label: read_csv(tmp_path / "results" / f"{label}.csv")
               for label in ("pan", "pan-pe", "qp", "qp-pe")}
    # the excitation moves u along the null space of B: u differs, B u (here the sum) does not
    assert not np.allclose(results["pan"]["allocator.u[1]"], results["pan-pe"]["allocator.u[1]"])
    total = {k: sum(r[f"allocator.u[{j}]"] for j in (1, 2, 3)) for k, r in results.items()}
    np.testing.assert_allclose(total["pan"], total["pan-pe"], atol=1e-9)
    report = (tmp_path / "report.md").read_text()
    for label in results:
        assert f"| {label} |" in report


def test_compare_vessel_draws_figures_13_to_15(capsys, tmp_path, build_dir):
    status, _, _ = cli(capsys, "compare", "vessel", "--allocators", "direct,pan", "--seed", "2",
                       "--stop-time", "2", "--out", tmp_path, "--build-dir", build_dir)
    assert status == 0
    for name in ("fig13_positions", "fig14_thrusts", "fig15_virtual_controls",
                 "vessel_estimates"):
        assert_png(tmp_path / f"{name}.png")
    pan = read_csv(tmp_path / "results" / "pan.csv")
    assert_same_run(pan, loop_of(RunSettings("vessel", "pan", seed=2, stop_time=2.0)),
                    ["plant.eta[2]", "allocator.u[3]", "controller.v[1]"])
    report = (tmp_path / "report.md").read_text()
    assert "| direct |" in report and "| pan |" in report and "iae plant.eta[3]" in report


@pytest.mark.slow
def test_demo_runs_its_phases_into_out(capsys, tmp_path, build_dir):
    status, out, err = cli(capsys, "demo", "--out", tmp_path, "--phases", "vessel,scalar",
                           "--allocators", "pan", "--stop-time", "1", "--build-dir", build_dir)
    assert status == 0
    assert "[demo 1/2] pan-fmu compare vessel" in err and "[demo 2/2]" in err
    for phase in ("vessel", "scalar"):
        assert (tmp_path / phase / "report.md").is_file()
        assert (tmp_path / f"{phase}.log").read_text().startswith(f"# {phase} scenario")
    assert "[report](scalar/report.md)" in (tmp_path / "index.md").read_text()
    # the terminal: progress and what was written, not the reports themselves
    assert "scenario" not in out and "index.md" in out and "[report](vessel/report.md)" in out


@pytest.mark.slow
def test_compare_takes_the_fault_reference_and_adaptation_options_of_run(capsys, tmp_path,
                                                                         build_dir):
    status, _, err = cli(capsys, "compare", "vessel", "--allocators", "pan", "--stop-time", "3",
                         "--fault", "2:effectiveness:0@1", "--reference", "x=1",
                         "--no-adapt", "--out", tmp_path, "--build-dir", build_dir)
    assert status == 0, err
    pan = read_csv(tmp_path / "results" / "pan.csv")
    settings = RunSettings("vessel", "pan", stop_time=3.0, adaptive=False,
                           faults=(Fault(2, 1.0, "effectiveness", 0.0),),
                           reference=(("x", 1.0),))
    assert_same_run(pan, loop_of(settings), ["plant.eta[1]", "plant.w[2]", "allocator.w_hat[1]"])
    assert pan["plant.w[2]"][-1] == 0.0 and np.all(pan["allocator.w_hat[1]"] == 1.0)


def test_demo_stops_at_the_first_failing_phase_with_its_status(capsys, tmp_path, build_dir):
    """Phase vessel fails (its SSP is not in the build folder): scalar, which could run, does
    not, and demo ends with the failing phase's status."""
    partial_build = tmp_path / "build"
    partial_build.mkdir()
    (partial_build / "scalar.ssp").symlink_to(build_dir / "scalar.ssp")
    status, _, err = cli(capsys, "demo", "--out", tmp_path / "out", "--phases", "vessel,scalar",
                         "--allocators", "pan", "--stop-time", "1", "--build-dir", partial_build)
    assert status == 1
    assert "pan-fmu demo: phase 'vessel' failed (exit status 1)" in err
    assert "[demo 2/2]" not in err
    assert not (tmp_path / "out" / "scalar.log").exists()
    assert not (tmp_path / "out" / "index.md").exists()


def test_figures_draw_the_results_given():
    result = simulate_loop("vessel", "pinv", stop_time=5.57)
    figure = position_figure({"pinv": result, "same": result})
    assert len(figure.axes) == 6
    np.testing.assert_array_equal(figure.axes[0].lines[0].get_ydata(), result["plant.eta[1]"])
    assert [ax.get_title() for ax in figure.axes[:2]] == ["pinv", "same"]
    estimates = estimate_figure({"pinv": result})
    assert len(estimates.axes) == 6  # one row per thruster
    with pytest.raises(ValueError, match="results"):
        position_figure({})


def test_report_tables():
    table = metrics_table({"pan": {"a": 1.0, "b": [0.5, float("inf")]}, "qp": {"a": 2}})
    assert table.splitlines() == ["| allocator | a | b |", "|---|---|---|",
                                  "| pan | 1 | 0.5 / inf |", "| qp | 2 | - |"]
    with pytest.raises(ValueError, match="rows"):
        markdown_table(["a", "b"], [[1]])
