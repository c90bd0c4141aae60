"""The master algorithm on small PythonFMU test FMUs (built once per session, run by FMPy).

The FMUs (``tests/cosim_fmus``): ``Integrator`` x(t+h) = x(t) + k h u(t); ``Gain`` sampled,
y(t+h) = g u(t); ``Feedthrough`` y = g u at every instant (declared in its ModelStructure);
``Counter``, an Integer and a Boolean output.

The tests of the stepping (results, failures, interrupts) run each with both of the master's
step loops (the ``steps`` fixture): the compiled stepper and the Python loop.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave
from fmpy.util import read_csv, write_csv
from pythonfmu import FmuBuilder

from pan_fmu.cosim import (
    AlgebraicLoopError,
    Component,
    Connection,
    CosimError,
    System,
    pack_ssp,
    read_ssp,
    simulate,
    slaves,
    stepper,
)
from pan_fmu.cosim.archive import check_members, unpacked

SOURCES = Path(__file__).parent / "cosim_fmus"
H = 0.1


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """The test FMUs, built with PythonFMU into a session folder."""
    folder = tmp_path_factory.mktemp("cosim_fmus")
    return {
        name: FmuBuilder.build_FMU(SOURCES / f"{name}.py", dest=folder,
                                   project_files=[SOURCES / "_structure.py"])
        for name in ("Integrator", "Gain", "Feedthrough", "Counter")
    }


def loop(fmus, x0=2.0, g=-0.5, fail_time=1e30, stop=1.0, interrupt_time=1e30) -> System:
    """Integrator and sampled gain in a feedback loop."""
    return System(
        "loop",
        (Component("integ", fmus["Integrator"], {"x0": x0, "k": 1.0, "fail_time": fail_time,
                                                 "interrupt_time": interrupt_time}),
         Component("gain", fmus["Gain"], {"g": g})),
        (Connection("integ", "x", "gain", "u"), Connection("gain", "y", "integ", "u")),
        stop_time=stop, step_size=H,
    )


def chain(fmus, kind="Gain", reverse=False) -> System:
    """A ramp (integrator with u = 1, unconnected) feeding two gains in series."""
    components = [Component("ramp", fmus["Integrator"], {"u": 1.0, "x0": 0.5}),
                  Component("g1", fmus[kind], {"g": 2.0}),
                  Component("g2", fmus[kind], {"g": -3.0})]
    return System(
        "chain", tuple(reversed(components)) if reverse else tuple(components),
        (Connection("ramp", "x", "g1", "u"), Connection("g1", "y", "g2", "u")),
        stop_time=1.0, step_size=H,
    )


def reference_loop(x0, g, steps, gauss_seidel):
    """The two recurrences of the loop, computed directly."""
    x, y = [x0], [0.0]
    for _ in range(steps):
        x.append(x[-1] + H * y[-1])
        y.append(g * (x[-1] if gauss_seidel else x[-2]))
    return np.array(x), np.array(y)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_loop_follows_the_recurrence_of_its_algorithm(fmus, steps, algorithm):
    result = simulate(loop(fmus), algorithm=algorithm)
    x, y = reference_loop(2.0, -0.5, 10, algorithm == "gauss-seidel")
    assert result.dtype.names == ("time", "integ.x", "gain.y")
    np.testing.assert_array_equal(result["time"], np.arange(11) * H)
    np.testing.assert_allclose(result["integ.x"], x, rtol=0, atol=1e-15)
    np.testing.assert_allclose(result["gain.y"], y, rtol=0, atol=1e-15)


def test_jacobi_delays_each_link_by_one_step(fmus, steps):
    jacobi = simulate(chain(fmus), algorithm="jacobi")
    seidel = simulate(chain(fmus), algorithm="gauss-seidel")
    np.testing.assert_array_equal(jacobi["ramp.x"], seidel["ramp.x"])
    # from the first step on, Jacobi's row k + d equals Gauss-Seidel's row k, d links downstream
    np.testing.assert_array_equal(jacobi["g1.y"][2:], seidel["g1.y"][1:-1])
    np.testing.assert_array_equal(jacobi["g2.y"][3:], seidel["g2.y"][1:-2])
    np.testing.assert_allclose(seidel["g2.y"][1:], -6.0 * seidel["ramp.x"][1:], atol=1e-14)
    np.testing.assert_array_equal(jacobi["g2.y"][:2], [0.0, 0.0])


def test_gauss_seidel_orders_feedthrough_from_the_graph(fmus, steps):
    result = simulate(chain(fmus, "Feedthrough", reverse=True), algorithm="gauss-seidel")
    np.testing.assert_allclose(result["g2.y"], -6.0 * result["ramp.x"], atol=1e-14)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_discrete_outputs_are_recorded_with_their_types(fmus, steps, algorithm):
    system = System(
        "count",
        (Component("ramp", fmus["Integrator"], {"u": 1.0, "x0": -0.25}),
         Component("counter", fmus["Counter"])),
        (Connection("ramp", "x", "counter", "u"),), stop_time=1.0, step_size=H,
    )
    result = simulate(system, algorithm=algorithm)
    assert result.dtype["counter.steps"] == np.int32 and result.dtype["counter.odd"] == np.bool_
    np.testing.assert_array_equal(result["counter.steps"], np.arange(11))
    np.testing.assert_array_equal(result["counter.odd"], np.arange(11) % 2 == 1)
    # the ramp crosses 0 in its third step: Gauss-Seidel's counter sees x of the step's end
    seen = result["ramp.x"][1:] if algorithm == "gauss-seidel" else result["ramp.x"][:-1]
    np.testing.assert_array_equal(result["counter.sign"][1:], np.sign(seen))


def test_without_a_c_compiler_the_master_steps_in_python(fmus, monkeypatch, tmp_path):
    """No ``cc`` on the PATH and no stepper compiled before: the Python loop, same results."""
    compiled = simulate(loop(fmus), algorithm="gauss-seidel")
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setattr(stepper, "_folders", lambda: (tmp_path / "cache",))
    stepper.library.cache_clear()
    try:
        assert stepper.library() is None
        python = simulate(loop(fmus), algorithm="gauss-seidel")
    finally:
        stepper.library.cache_clear()
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").glob("*.so"))
    for name in compiled.dtype.names:
        np.testing.assert_array_equal(python[name], compiled[name])


def test_direct_feedthrough_loop_is_named(fmus):
    system = System(
        "algebraic",
        (Component("a", fmus["Feedthrough"]), Component("b", fmus["Feedthrough"])),
        (Connection("a", "y", "b", "u"), Connection("b", "y", "a", "u")),
        stop_time=1.0, step_size=H,
    )
    with pytest.raises(AlgebraicLoopError, match=r"a\.y -> b\.u.*b\.y -> a\.u|b\.y -> a\.u.*a"):
        simulate(system, algorithm="gauss-seidel")
    assert len(simulate(system, algorithm="jacobi")) == 11


def test_failing_fmu_names_itself_the_call_and_the_time_and_keeps_the_rows(fmus, steps):
    with pytest.raises(CosimError) as caught:
        simulate(loop(fmus, fail_time=0.45))
    error = caught.value
    assert (error.component, error.call) == ("integ", "fmi2DoStep")
    assert error.time == pytest.approx(0.5)
    assert str(error).startswith(
        "FMU 'integ': fmi2DoStep failed at t = 0.5 s: fmi2DoStep failed with status 4 (fatal).; "
        "FMU log: refusing to step at t = 0.5 | ")
    assert error.result.messages[0] == ("integ", 0, "logAll", "refusing to step at t = 0.5")
    x, _ = reference_loop(2.0, -0.5, 5, False)
    np.testing.assert_allclose(error.result["integ.x"], x, atol=1e-15)


def test_fmu_failing_its_initialisation_is_named(fmus):
    system = loop(fmus)
    bad = System("init", (Component("integ", fmus["Integrator"], {"k": float("nan")}),
                          system.components[1]), system.connections, stop_time=1.0, step_size=H)
    with pytest.raises(CosimError, match=r"FMU 'integ': fmi2ExitInitializationMode failed at t = 0"
                       ) as caught:
        simulate(bad)
    assert len(caught.value.result) == 0 and caught.value.result.dtype.names[0] == "time"


def test_no_fmi_call_after_fmi2fatal(fmus, monkeypatch):
    """FMI 2.0: after fmi2Fatal the instance is left alone (no fmi2Terminate, no
    fmi2FreeInstance); the healthy instance is terminated and freed. The calls are FMPy's own
    call log of the master's instances."""
    calls: dict[str, list[str]] = {}

    def logged(*args, instanceName, **kwargs):
        log = calls.setdefault(instanceName, [])
        return FMU2Slave(*args, instanceName=instanceName, fmiCallLogger=log.append, **kwargs)

    monkeypatch.setattr(slaves, "FMU2Slave", logged)
    system = loop(fmus)
    bad = System("init", (system.components[1],
                          Component("integ", fmus["Integrator"], {"k": float("nan")})),
                 system.connections, stop_time=1.0, step_size=H)
    with pytest.raises(CosimError, match="fmi2ExitInitializationMode"):
        simulate(bad)
    functions = {name: [line.split("(")[0] for line in log] for name, log in calls.items()}
    assert calls["integ"][-1].startswith("fmi2ExitInitializationMode")
    assert calls["integ"][-1].endswith("-> FATAL"), calls
    assert "fmi2FreeInstance" not in functions["integ"]
    assert functions["gain"][-1] == "fmi2FreeInstance"


def test_failing_run_writes_its_rows_and_ctrl_c_inside_an_fmu_is_an_interrupt(fmus, steps,
                                                                            tmp_path,
                                                                            capsys):
    """The guard of the commands: a failing FMU is status 1 with the rows recorded until then
    in the CSV; SIGINT that lands inside an FMU's Python code (a failing fmi2DoStep) is
    Ctrl-C, not an FMU failure."""
    from pan_fmu.experiment.commands import guarded

    csv = tmp_path / "out" / "result.csv"
    assert guarded("run", lambda: simulate(loop(fmus, fail_time=0.45)), csv) == 1
    x, _ = reference_loop(2.0, -0.5, 5, False)
    rows = read_csv(csv)
    assert rows.dtype.names[0] == "time" and len(rows) == 6  # t = 0 to 0.5
    np.testing.assert_allclose(rows["integ.x"], x, atol=1e-12)
    assert "rows recorded until the failure" in capsys.readouterr().err
    csv.unlink()
    with pytest.raises(KeyboardInterrupt):
        guarded("run", lambda: simulate(loop(fmus, interrupt_time=0.25)), csv)
    assert len(read_csv(csv)) == 4  # t = 0 to 0.3: the step from 0.3 was interrupted


def test_an_fmu_logging_through_fmpy_after_a_cosimulation_is_printed_not_a_crash(fmus):
    """FMPy's native log proxy keeps one logger per process, the last one given to it: the
    master's must outlive the run, or the next FMU that logs through FMPy's default callbacks
    calls freed memory. In a process of its own: that is a segmentation fault."""
    script = f"""
import gc, sys
from pathlib import Path
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from pan_fmu.cosim import Component, Connection, System, simulate
from pan_fmu.fmi import teardown

teardown.guard()
teardown.set_exit_status(0)
integrator, gain = Path({str(fmus["Integrator"])!r}), Path({str(fmus["Gain"])!r})
simulate(System("loop", (Component("integ", integrator), Component("gain", gain)),
                (Connection("integ", "x", "gain", "u"), Connection("gain", "y", "integ", "u")),
                stop_time=0.2, step_size=0.1))
gc.collect()
md = read_model_description(str(integrator))
fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(integrator)), instanceName="other",
                modelIdentifier=md.coSimulation.modelIdentifier)
fmu.instantiate()  # FMPy's default callbacks: its logger prints
fmu.setDebugLogging(True, [])
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.exitInitializationMode()
fmu.setReal([v.valueReference for v in md.modelVariables if v.name == "discard_time"], [0.0])
try:
    fmu.doStep(0.0, 0.1)  # logs its refusal, then answers fmi2Discard
except Exception as error:
    print(error)
print("still running")
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "discarding the step from t = 0.0" in done.stdout and "still running" in done.stdout


def test_ssp_round_trip_keeps_structure_parameters_and_experiment(fmus, tmp_path):
    system = loop(fmus, x0=0.123456789012345678, g=-1.0 / 3.0)
    ssp = pack_ssp(system, tmp_path / "loop.ssp")
    with unpacked(ssp) as folder:
        read = read_ssp(ssp, folder)
    assert [c.name for c in read.components] == ["integ", "gain"]
    assert read.connections == system.connections
    assert (read.start_time, read.stop_time, read.step_size) == (0.0, 1.0, H)
    for original, copy in zip(system.components, read.components, strict=True):
        assert copy.parameters == original.parameters
    np.testing.assert_array_equal(simulate(ssp).tolist(), simulate(system).tolist())


def test_result_is_fmpy_format_for_write_csv(fmus, tmp_path):
    result = simulate(loop(fmus), record=["gain.y", "integ.x", "integ.k"])
    write_csv(tmp_path / "out.csv", result)
    back = read_csv(tmp_path / "out.csv")
    assert back.dtype.names == ("time", "gain.y", "integ.x", "integ.k")
    for name in back.dtype.names:
        np.testing.assert_allclose(back[name], result[name], rtol=1e-15)


def test_fmus_are_unpacked_apart_and_removed(fmus, monkeypatch, tmp_path):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    ssp = pack_ssp(loop(fmus), tmp_path / "keep" / "loop.ssp")
    simulate(ssp)
    with pytest.raises(CosimError):
        simulate(loop(fmus, fail_time=0.0))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep"]


def _rewrite(ssp: Path, out: Path, drop: str | None = None, replace=(b"", b"")) -> Path:
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(out, "w") as dst:
        for name in src.namelist():
            if name != drop:
                dst.writestr(name, src.read(name).replace(*replace))
    return out


def test_missing_fmu_is_named(fmus, tmp_path):
    ssp = pack_ssp(loop(fmus), tmp_path / "loop.ssp")
    broken = _rewrite(ssp, tmp_path / "missing.ssp", drop="resources/gain.fmu")
    with pytest.raises(ValueError, match=r"'gain'.*missing source 'resources/gain.fmu'"):
        simulate(broken)


def test_broken_connection_is_named(fmus, tmp_path):
    ssp = pack_ssp(loop(fmus), tmp_path / "loop.ssp")
    broken = _rewrite(ssp, tmp_path / "broken.ssp",
                      replace=(b'startConnector="y"', b'startConnector="z"'))
    with pytest.raises(ValueError, match=r"gain\.z -> integ\.u"):
        simulate(broken)
    system = loop(fmus)
    wrong = System("wrong", system.components, (Connection("gain", "z", "integ", "u"),),
                   stop_time=1.0, step_size=H)
    with pytest.raises(ValueError, match=r"'gain' has no variable 'z'"):
        simulate(wrong)
    with pytest.raises(ValueError, match="unknown component 'nobody'"):
        System("x", system.components, (Connection("nobody", "y", "integ", "u"),))
    backwards = System("b", system.components, (Connection("integ", "u", "gain", "u"),),
                       stop_time=1.0, step_size=H)
    with pytest.raises(ValueError, match="from an output to an input"):
        simulate(backwards)


@pytest.mark.parametrize("member", ["../evil.txt", "resources/../../evil.txt", "/abs/evil.txt"])
def test_malicious_archive_is_refused_before_anything_is_written(fmus, tmp_path, member):
    ssp = pack_ssp(loop(fmus), tmp_path / "loop.ssp")
    evil = tmp_path / "sub" / "evil.ssp"
    evil.parent.mkdir()
    _rewrite(ssp, evil)
    with zipfile.ZipFile(evil, "a") as zf:
        zf.writestr(member, "payload")
    with pytest.raises(ValueError, match="would land outside its folder"):
        simulate(evil)
    assert not list(tmp_path.rglob("evil.txt"))


def test_malicious_fmu_inside_a_clean_ssp_is_refused(fmus, tmp_path):
    bad_fmu = tmp_path / "bad.fmu"
    _rewrite(fmus["Gain"], bad_fmu)
    with zipfile.ZipFile(bad_fmu, "a") as zf:
        zf.writestr("../../evil.txt", "payload")
    system = loop(fmus)
    bad = System("bad", (system.components[0], Component("gain", bad_fmu, {"g": -0.5})),
                 system.connections, stop_time=1.0, step_size=H)
    with pytest.raises(ValueError, match="would land outside its folder"):
        simulate(bad)
    with pytest.raises(ValueError, match="not a readable ZIP"):
        check_members(tmp_path / "nothing.ssp")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"algorithm": "newton"}, "algorithm must be one of"),
     ({"step_size": 0.0}, "step_size must be a positive"),
     ({"step_size": float("nan")}, "step_size must be a positive"),
     ({"stop_time": 0.95}, "not a whole number of steps"),
     ({"stop_time": -1.0}, "stop_time must be finite and after"),
     ({"record": ["integ.nothing"]}, "'integ' has no variable 'nothing'"),
     ({"record": ["nobody.x"]}, "names no component"),
     ({"record": ["integ.x", "integ.x"]}, "names a variable twice")],
)
def test_bad_arguments_are_named(fmus, kwargs, message):
    with pytest.raises(ValueError, match=message):
        simulate(loop(fmus), **kwargs)


def test_missing_fmu_of_a_python_system_is_named(fmus, tmp_path):
    system = loop(fmus)
    gone = System("gone", (system.components[0], Component("gain", tmp_path / "none.fmu")),
                  system.connections, stop_time=1.0, step_size=H)
    with pytest.raises(ValueError, match=r"component 'gain': the FMU .*none.fmu is missing"):
        simulate(gone)


def test_a_folder_of_an_unpacked_fmu_is_used_in_place(fmus, tmp_path):
    from dataclasses import replace

    from pan_fmu.cosim.archive import extract

    system = loop(fmus)
    unpacked = replace(system, components=tuple(
        replace(c, source=extract(c.source, tmp_path / c.name)) for c in system.components))
    before = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")}
    for _ in range(2):  # and again from the same folders
        result = simulate(unpacked, algorithm="gauss-seidel")
        np.testing.assert_array_equal(result, simulate(system, algorithm="gauss-seidel"))
    assert {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")} == before  # left as it was
    (tmp_path / "gain" / "modelDescription.xml").unlink()  # a folder that is no FMU
    with pytest.raises(ValueError, match=r"component 'gain': the FMU .*gain is missing"):
        simulate(unpacked)


def test_unknown_parameter_is_named(fmus):
    system = loop(fmus)
    bad = System("p", (Component("integ", fmus["Integrator"], {"gain": 1.0}),
                       system.components[1]), system.connections, stop_time=1.0, step_size=H)
    with pytest.raises(ValueError, match="parameters: component 'integ' has no variable 'gain'"):
        simulate(bad)


def test_libcosim_runs_the_same_ssp_as_jacobi(fmus, tmp_path):
    from pan_fmu.cosim.libcosim import simulate_libcosim

    ssp = pack_ssp(chain(fmus), tmp_path / "chain.ssp")
    ours = simulate(ssp, algorithm="jacobi")
    theirs = simulate_libcosim(ssp)
    assert theirs.dtype.names == ours.dtype.names
    for name in ours.dtype.names:
        np.testing.assert_allclose(theirs[name], ours[name], rtol=0, atol=1e-12)
    assert np.abs(ours["g2.y"]).max() > 1.0
    with pytest.raises(ValueError, match="record: name at least one variable"):
        simulate_libcosim(ssp, record=[])


def test_fmpy_simulate_ssp_runs_the_archive_with_its_known_differences(fmus, tmp_path):
    """FMPy's simulate_ssp (it fails on unconnected inputs, so: the loop) reads our archive.

    It ignores the SSD's parameter values (given here as its ``parameter_set``), starts every
    connector at 0 instead of exchanging start values, and stamps each row with the time at the
    start of the step. In this loop its first step (u = 0, so x stays x0) leaves the state our
    initial exchange starts from, so its row k equals our row k. (It adds up ``time += h``,
    so 0.1 s steps reach 1.0 s after eleven rows, not ten.)
    """
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet

    system = loop(fmus)
    ssp = pack_ssp(system, tmp_path / "loop.ssp")
    parameters = ParameterSet(parameters=[
        Parameter(name=f"{c.name}.{n}", type="Real", value=repr(v))
        for c in system.components for n, v in c.parameters.items()])
    theirs = simulate_ssp(str(ssp), stop_time=1.0, step_size=H, parameter_set=parameters)
    ours = simulate(ssp, algorithm="jacobi")
    assert len(theirs) == len(ours) == 11
    for name in ("integ.x", "gain.y"):
        np.testing.assert_allclose(theirs[name][:10], ours[name][:10], rtol=0, atol=1e-14)
