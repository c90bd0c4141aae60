"""The FMUs in a host without Python: a plain C host of our own (tests/native/host.c), as C and C++
tools load FMUs (dlopen, fmi2Instantiate, ...), compiled here with ``cc`` against FMPy's FMI 2.0
headers, and run with an empty environment.

* every FMU gives in the C host what it gives under FMPy with the same inputs (1e-12), whether the
  host counts time as t0 + k h or as t += h; several FMUs, several instances of each, and
  instantiate, free, dlclose and again in one process; exit status 0, run after run;
* unpack folders whose path holds non-ASCII characters, '%' or spaces;
* the Python an FMU needs: found with no setting on the machine that built it, named by
  PAN_FMU_PYTHON elsewhere; a missing one, another minor version or one without NumPy is a NULL
  from fmi2Instantiate with a message naming what was looked for, never a crash;
* host mistakes (unknown value reference, setter of another type, a state of another FMU, bytes
  that are no state, a crafted state) give fmi2Error and leave the instance usable.
"""

from __future__ import annotations

import glob
import json
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from test_fmus import FMI_ERROR, Instance

HOST_SOURCE = Path(__file__).parent / "native" / "host.c"
STEPS = 40
#: the C host runs with nothing of this process's environment: no Python on any path
EMPTY_ENV = {"PATH": "/usr/bin:/bin"}


def compile_host(binary: Path) -> Path:
    """Compile the C host against FMPy's FMI 2.0 headers."""
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["cc", "-O2", "-Wall", "-pthread", f"-I{headers}", str(HOST_SOURCE), "-o",
                    str(binary), "-ldl"], check=True)
    return binary


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    return compile_host(tmp_path_factory.mktemp("host") / "host")


class Run:
    """One FMU, its unpack folder and the inputs of every step (deterministic)."""

    def __init__(self, fmu: Path, unzip: Path, steps: int = STEPS, seed: int = 0):
        self.md = read_model_description(str(fmu))
        self.unzip = unzip
        if not unzip.exists():
            extract(str(fmu), str(unzip))
        self.steps = steps
        self.h = float(self.md.defaultExperiment.stepSize)
        real = [v for v in self.md.modelVariables if v.type == "Real"]
        self.inputs = [v.valueReference for v in real if v.causality == "input"]
        self.outputs = [v.valueReference for v in real if v.causality == "output"]
        rng = np.random.default_rng(seed)
        self.rows = rng.uniform(-0.5, 0.5, (steps, len(self.inputs)))

    def spec(self, path: Path, accumulate: bool = False, steps: int | None = None,
             unzip: Path | None = None) -> Path:
        """The C host's spec file of this run (the first ``steps`` steps, from ``unzip``)."""
        steps = self.steps if steps is None else steps
        lines = [f"dir {unzip or self.unzip}", f"id {self.md.coSimulation.modelIdentifier}",
                 f"guid {self.md.guid}", f"time {'acc' if accumulate else 'kh'}",
                 f"step {self.h!r}", f"steps {steps}",
                 f"inputs {len(self.inputs)} " + " ".join(map(str, self.inputs)),
                 f"outputs {len(self.outputs)} " + " ".join(map(str, self.outputs))]
        lines += ["row " + " ".join(repr(float(x)) for x in row) for row in self.rows[:steps]]
        path.write_text("\n".join(lines) + "\n")
        return path

    def fmpy(self, accumulate: bool = False) -> np.ndarray:
        """The same steps under FMPy, in this (Python) process."""
        fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(self.unzip),
                        modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="ref")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        out, t = [], 0.0
        for k, row in enumerate(self.rows):
            if self.inputs:
                fmu.setReal(self.inputs, list(row))
            fmu.doStep(t if accumulate else k * self.h, self.h)
            out.append(fmu.getReal(self.outputs))
            t += self.h
        fmu.terminate()
        fmu.freeInstance()
        return np.array(out)


def run_host(host: Path, specs: list[Path], *options: str, env: dict | None = None):
    return subprocess.run([str(host), *options, *map(str, specs)], capture_output=True,
                          text=True, env=env or EMPTY_ENV, timeout=600)


def parse(stdout: str) -> dict[tuple[int, int], np.ndarray]:
    """(spec, instance) -> outputs of each step, the last cycle's."""
    rows: dict[tuple[int, int], dict[int, list[float]]] = {}
    for line in stdout.splitlines():
        spec, instance, k, *values = line.split()
        rows.setdefault((int(spec), int(instance)), {})[int(k)] = [float(v) for v in values]
    return {key: np.array([steps[k] for k in sorted(steps)]) for key, steps in rows.items()}


@pytest.fixture(scope="module")
def runs(fmus, tmp_path_factory) -> dict[str, Run]:
    folder = tmp_path_factory.mktemp("unpacked")
    return {name: Run(path, folder / name) for name, path in sorted(fmus.items())}


def test_every_fmu_in_the_c_host_equals_fmpy_both_time_counts(host, runs, tmp_path):
    """All FMUs in one process, two instances each, twice (free, dlclose, load again), time as
    t0 + k h and as t += h: each instance equals FMPy's run of the same inputs to 1e-12."""
    names = list(runs)
    specs = [runs[n].spec(tmp_path / f"{n}_{mode}.txt", accumulate=(mode == "acc"))
             for n in names for mode in ("kh", "acc")]
    done = run_host(host, specs, "--instances", "2", "--cycles", "2")
    assert done.returncode == 0, done.stderr
    results = parse(done.stdout)
    deviations = {}
    for index, spec in enumerate(specs):
        name, mode = spec.stem.rsplit("_", 1)
        reference = runs[name].fmpy()  # FMPy with t0 + k h: both counts must equal it
        for instance in (0, 1):
            assert results[index, instance].shape == reference.shape
            deviations[spec.stem, instance] = float(np.max(np.abs(results[index, instance]
                                                                  - reference), initial=0.0))
    assert max(deviations.values()) <= 1e-12, deviations


@pytest.mark.slow
def test_the_c_host_exits_0_run_after_run(host, runs, tmp_path):
    """Exit status 0 in 20 consecutive runs of every FMU in one process (no crash at exit)."""
    specs = [run.spec(tmp_path / f"{name}.txt", steps=5) for name, run in runs.items()]
    statuses = [run_host(host, specs).returncode for _ in range(20)]
    assert statuses == [0] * 20


#: runs of the C host per number of FMUs started at once
CONCURRENT_RUNS = 50


@pytest.mark.slow
@pytest.mark.parametrize("count", [2, 4, 8])
def test_different_fmus_started_at_once_from_threads(host, runs, tmp_path, count):
    """``count`` different FMUs, each in a thread of its own, their first fmi2Instantiate at the
    same instant (a barrier in the host), as a parallel master starts its slaves: one of them
    starts Python for the process, the others wait for it; 50 runs of 50 exit 0 with FMPy's
    numbers. (Each FMU's binary has statics of its own, so the start-up and the first imports
    of the package must be serialised by something no binary owns.) The kernels run uncompiled
    (``PAN_FMU_JIT=0``: the same numbers), which halves each run's start-up."""
    steps = 3
    names = list(runs)[:count]
    specs = [runs[name].spec(tmp_path / f"{name}.txt", steps=steps) for name in names]
    references = {name: runs[name].fmpy()[:steps] for name in names}
    failed = []
    for attempt in range(CONCURRENT_RUNS):
        done = run_host(host, specs, "--threads", env={**EMPTY_ENV, "PAN_FMU_JIT": "0"})
        if done.returncode != 0:
            failed.append((attempt, done.returncode, done.stderr[-500:]))
            continue
        results = parse(done.stdout)
        for index, name in enumerate(names):
            assert np.array_equal(results[index, 0], references[name]), (attempt, name)
    assert not failed, f"{len(failed)} of {CONCURRENT_RUNS} runs failed, the first: {failed[0]}"


@pytest.mark.parametrize("folder", ["x_\u00e9t\u00e9", "100%", "a%20b c", "%41%zz"])
def test_unpack_folders_with_odd_names(host, runs, fmus, tmp_path, folder):
    """Non-ASCII characters, '%' (encoded or not) and spaces in the unpack folder's path."""
    run = runs["Allocator_n3m6"]
    unzip = tmp_path / folder / "fmu"
    extract(str(fmus["Allocator_n3m6"]), str(unzip))
    done = run_host(host, [run.spec(tmp_path / "spec.txt", steps=10, unzip=unzip)])
    assert done.returncode == 0, done.stderr
    assert np.array_equal(parse(done.stdout)[0, 0], run.fmpy()[:10])
    odd = Run(fmus["Allocator_n3m6"], unzip, steps=10)  # and FMPy itself, which encodes the URI
    assert np.array_equal(odd.fmpy(), run.fmpy()[:10])


def _instantiate_with(host, runs, tmp_path, **env) -> subprocess.CompletedProcess:
    spec = runs["ScalarPlant"].spec(tmp_path / "spec.txt", steps=2)
    return run_host(host, [spec], env={**EMPTY_ENV, **env})


def test_no_setting_is_needed_on_the_building_machine(host, runs, tmp_path):
    record = (runs["ScalarPlant"].unzip / "resources" / "pan_fmu_python.txt").read_text()
    assert f"executable={os.path.abspath(sys.executable)}" in record
    assert _instantiate_with(host, runs, tmp_path).returncode == 0


def test_pan_fmu_python_names_the_python(host, runs, tmp_path):
    """PAN_FMU_PYTHON as an executable or as the environment's folder."""
    prefix = Path(sys.executable).parent.parent
    for value in (sys.executable, str(prefix)):
        done = _instantiate_with(host, runs, tmp_path, PAN_FMU_PYTHON=value)
        assert done.returncode == 0, (value, done.stderr)


def _refused(done: subprocess.CompletedProcess, *words: str) -> None:
    """fmi2Instantiate returned NULL (the host's exit status 4), the log says why."""
    assert done.returncode == 4, done.stderr
    assert "fmi2Instantiate failed" in done.stderr
    for word in words:
        assert word in done.stderr, (word, done.stderr)


def test_a_missing_python_is_named(host, runs, tmp_path):
    done = _instantiate_with(host, runs, tmp_path, PAN_FMU_PYTHON="/no/such/python3")
    _refused(done, "/no/such/python3", "PAN_FMU_PYTHON", "does not exist")


def test_a_missing_libpython_is_named(host, runs, tmp_path):
    done = _instantiate_with(host, runs, tmp_path, PAN_FMU_LIBPYTHON="/no/libpython3.11.so.1.0")
    _refused(done, "/no/libpython3.11.so.1.0", "not found", "PAN_FMU_LIBPYTHON")


def test_a_python_without_numpy_is_named(host, runs, tmp_path):
    """A virtual environment of the right Python without the packages: no silent fallback to the
    base interpreter's site-packages."""
    bare = tmp_path / "bare"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(bare)], check=True)
    done = _instantiate_with(host, runs, tmp_path, PAN_FMU_PYTHON=str(bare))
    _refused(done, "cannot import numpy", str(bare.resolve()))


def _other_libpython() -> str | None:
    """A libpython of another minor version on this machine, if there is one."""
    own = f"libpython{sys.version_info.major}.{sys.version_info.minor}."
    libdir = Path(sysconfig.get_config_var("LIBDIR"))
    patterns = [str(libdir.parent.parent / "*" / "lib" / "libpython3.*.so.1.0"),
                "/usr/lib/x86_64-linux-gnu/libpython3.*.so.1.0"]
    found = [p for pattern in patterns for p in sorted(glob.glob(pattern)) if own not in p]
    return found[0] if found else None


@pytest.mark.skipif(_other_libpython() is None, reason="no Python of another minor version here")
def test_another_minor_version_is_named(host, runs, tmp_path):
    library = _other_libpython()
    done = _instantiate_with(host, runs, tmp_path, PAN_FMU_LIBPYTHON=library)
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    _refused(done, library, "is Python", version)  # its own version and the Python's, or the range


# --- host mistakes, through FMPy's thin wrapper of the C API -----------------------------------

def _error(call, *args) -> None:
    with pytest.raises(FMICallException) as raised:
        call(*args)
    assert raised.value.status == FMI_ERROR


def _still_usable(fmu: Instance) -> None:
    fmu.step(0.0, 0.1, v=[1e-3, 0.0, 0.0], y=[0.0, 0.0, 0.0])
    assert np.all(np.isfinite(fmu.get("u")))


def test_host_mistakes_are_errors_and_the_instance_goes_on(fmus):
    fmu = Instance(fmus["Allocator_n3m6"])
    fmu.start()
    unknown = max(v.valueReference for v in fmu.md.modelVariables) + 100
    u1 = fmu.vars["u[1]"].valueReference
    status = fmu.vars["status"].valueReference
    _error(fmu.fmu.getReal, [unknown])
    _error(fmu.fmu.setReal, [unknown], [1.0])
    _error(fmu.fmu.getReal, [status])        # an Integer read as Real
    _error(fmu.fmu.setInteger, [u1], [1])    # a Real set as Integer
    _error(fmu.fmu.getBoolean, [u1])
    _error(fmu.fmu.setString, [u1], ["x"])
    assert any("no Real variable with value reference" in m for _, m in fmu.log)
    _still_usable(fmu)
    fmu.close()


def test_a_state_of_another_fmu_or_no_state_is_refused(fmus):
    fmu = Instance(fmus["Allocator_n3m6"], name="a")
    fmu.start()
    other = Instance(fmus["Allocator_n1m3"], name="b")
    other.start()
    foreign = other.fmu.getFMUstate()
    _error(fmu.fmu.setFMUstate, foreign)
    serialized = other.fmu.serializeFMUstate(foreign)
    _error(fmu.fmu.setFMUstate, fmu.fmu.deSerializeFMUstate(serialized))
    _error(fmu.fmu.setFMUstate, fmu.fmu.deSerializeFMUstate(b"\x80\x04garbage"))
    # FMPy's logger proxy serves the instance created last: the messages are in other.log
    assert sum("FMU state refused" in m for _, m in fmu.log + other.log) == 3
    _still_usable(fmu)
    fmu.close()
    other.close()


def test_a_crafted_state_runs_no_code(fmus, tmp_path):
    """A state naming a function or a foreign class is refused; nothing it names is called."""
    fmu = Instance(fmus["Allocator_n3m6"])
    fmu.start()
    state = json.loads(bytes(fmu.fmu.serializeFMUstate(fmu.fmu.getFMUstate())))
    marker = tmp_path / "ran"
    for block in ({"$object": "os:system", "attributes": {}},
                  {"$object": "pan_fmu.fmi.state:StateError", "attributes": {}},
                  {"$named": "subprocess:CompletedProcess", "items": [f"touch {marker}"]},
                  {"$generator": "os.system", "state": {}},
                  {"$array": "O", "shape": [1], "data": [f"touch {marker}"]}):
        crafted = json.dumps({**state, "block": block}).encode()
        _error(fmu.fmu.setFMUstate, fmu.fmu.deSerializeFMUstate(crafted))
    assert not marker.exists()
    _still_usable(fmu)
    fmu.close()


def test_no_pickle_in_a_state(fmus):
    fmu = Instance(fmus["Allocator_n3m6"])
    fmu.start()
    serialized = bytes(fmu.fmu.serializeFMUstate(fmu.fmu.getFMUstate()))
    assert json.loads(serialized)["format"] == "pan-fmu-state/1"
    assert b"pickle" not in serialized and b"base64" not in serialized
    fmu.close()
