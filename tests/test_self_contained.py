"""Self-contained FMUs (``--self-contained``) run on a machine where no Python is installed.

An Allocator FMU exported with ``pan-fmu export allocator --self-contained`` carries its
Python, NumPy, SciPy and DAQP (it is built by ``build_fmu(..., self_contained=True)``, the
function ``pan-fmu build --self-contained`` builds every FMU with). In a mount namespace where
every Python installation of the machine is hidden (``tests/no_python.py``):

* the plain C host runs it with an empty environment, with FMPy's numbers bit for bit;
* Ecos's command line runs it, with FMPy's numbers to its CSV's six decimals.

Its size and first-instance time (``host --first``) are printed (``pytest -s``).
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, simulate_fmu
from native_hosts import install_ecos, read_ecos_csv
from no_python import no_python_skip, python_places, run_without_python
from test_native_hosts import EMPTY_ENV, Run, compile_host, parse

from pan_fmu.build import ROOT
from pan_fmu.fmi.runtime import RUNTIME_DIR

pytestmark = pytest.mark.slow
STEPS = 10


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> dict[str, Path]:
    """The self-contained FMU of the vessel's allocator, exported by the command line."""
    out = tmp_path_factory.mktemp("self_contained")
    vehicle = ROOT / "examples" / "vehicles" / "paper_vessel.toml"
    command = Path(sys.executable).parent / "pan-fmu"
    done = subprocess.run([str(command), "export", "allocator", str(vehicle), "--out", str(out),
                           "--self-contained"],
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    allocator = Path(done.stdout.strip())
    print(f"{allocator.name}: {allocator.stat().st_size / 2**20:.1f} MiB")
    return {"allocator": allocator}


@pytest.fixture(scope="module")
def hidden() -> None:
    reason = no_python_skip()
    if reason is not None:
        pytest.skip(reason)


def test_the_fmu_carries_its_python(built):
    with zipfile.ZipFile(built["allocator"]) as zf:
        names = set(zf.namelist())
        record = zf.read("resources/pan_fmu_python.txt").decode()
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    top = f"resources/{RUNTIME_DIR}"
    assert f"executable={RUNTIME_DIR}/bin/python{version}" in record
    assert f"{top}/lib/libpython{version}.so.1.0" in names
    assert f"{top}/lib/python{version}/os.py" in names
    assert any(n.startswith(f"{top}/lib/python{version}/site-packages/scipy/optimize/")
               for n in names)
    assert not any("/tests/" in n or n.startswith(f"{top}/lib/python{version}/test/")
                   for n in names)


def test_the_namespace_hides_every_python(hidden, tmp_path):
    folders, files = python_places()
    base = Path(sys.base_prefix)
    assert any(f == base or f in base.parents for f in folders), folders
    done = run_without_python(["sh", "-c", '[ -z "$(ls -A "$0")" ] && [ ! -e "$1" ]',
                               str(sys.base_prefix), str(Path(sys.executable).resolve())],
                              EMPTY_ENV)
    assert done.returncode == 0, (done.stdout, done.stderr)
    done = run_without_python(["python3", "-c", "pass"], {"PATH": f"{sys.prefix}/bin:/usr/bin"})
    assert done.returncode in (126, 127), done  # none to run (not the namespace's 97 either)


@pytest.mark.parametrize("name", ["allocator"])
def test_the_c_host_runs_it_without_python(built, hidden, tmp_path, name):
    host = compile_host(tmp_path / "host")
    unzip = Path(extract(str(built[name]), str(tmp_path / "fmu")))
    run = Run(built[name], unzip, steps=STEPS)
    first = tmp_path / "first.txt"
    done = run_without_python([str(host), "--first", str(first), str(run.spec(tmp_path / "s"))],
                              EMPTY_ENV)
    assert done.returncode == 0, done.stderr[-3000:]
    assert np.array_equal(parse(done.stdout)[0, 0], run.fmpy())
    print(f"{built[name].name}: first instance {int(first.read_text().split()[1]) * 1e-9:.2f} s"
          " without Python")


def test_ecos_runs_it_without_python(built, hidden, tmp_path):
    tools = install_ecos(tmp_path / "ecos")
    fmu = built["allocator"]
    done = run_without_python([str(tools.ecos), "simulate", "--path", str(fmu), "--stepSize",
                               "0.1", "--stopTime", repr((STEPS + 0.5) * 0.1), "--logLevel",
                               "warn"], {**EMPTY_ENV, "LD_LIBRARY_PATH": str(tools.folder)},
                              cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    ecos = read_ecos_csv(tmp_path / f"{fmu.stem}.csv")
    reference = simulate_fmu(str(fmu), stop_time=STEPS * 0.1, step_size=0.1,
                             output_interval=0.1, output=["u[1]", "u[2]", "u[6]", "w_hat[1]"])
    assert len(ecos) == STEPS + 1
    for name in ("u[1]", "u[2]", "u[6]", "w_hat[1]"):
        np.testing.assert_allclose(ecos[f"instance.{name}"], reference[name], rtol=0,
                                   atol=0.5e-6 + 1e-9, err_msg=name)
    assert np.any(ecos["instance.u[1]"] != 0.0)


def test_both_commands_offer_it():
    command = Path(sys.executable).parent / "pan-fmu"
    for words in (["build"], ["export", "allocator"]):
        done = subprocess.run([str(command), *words, "--help"], capture_output=True, text=True,
                              check=True)
        assert "--self-contained" in done.stdout, words
