"""Every archive pan-fmu writes is readable by every user, and its FMUs run as another user.

* the FMUs carry the binaries of the platform the tests run (linux64) and no other;
* every member of every FMU (the models' and the exported allocators') and of every SSP archive
  has a Unix mode: 0755 for an FMU's binaries, 0644 for the rest; ``unzip`` restores those modes;
* an FMU unpacked by root runs in the C host as ``nobody``, with FMPy's numbers;
* a front that cannot read its resource file says why (the system's reason), not just that it
  cannot.
"""

from __future__ import annotations

import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from other_user import open_folder, other_user_skip, run_as_other_user, unpacked
from test_native_hosts import Run, compile_host, parse

from pan_fmu.cosim.scenario_systems import pack_scenarios
from pan_fmu.fmi.build import PLATFORMS
from pan_fmu.fmi.members import EXECUTABLE, READABLE

STEPS = 5


def _expected(name: str) -> int:
    return EXECUTABLE if name.startswith("binaries/") else READABLE


@pytest.fixture(scope="module")
def archives(fmus, tmp_path_factory) -> list[Path]:
    """Every FMU of the build and both scenario archives."""
    folder = next(iter(fmus.values())).parent
    ssps = pack_scenarios(folder, tmp_path_factory.mktemp("ssp"), "jacobi")
    return [*fmus.values(), *ssps]


def test_the_fmus_carry_only_the_platforms_tested(fmus):
    from fmpy import supported_platforms

    assert PLATFORMS == ("linux64",)
    for name, fmu in fmus.items():
        assert supported_platforms(str(fmu)) == ["linux64"], name
        with zipfile.ZipFile(fmu) as zf:
            folders = {n.split("/")[1] for n in zf.namelist() if n.startswith("binaries/")}
        assert folders == {"linux64"}, (name, folders)


def test_every_member_has_a_mode_readable_by_all(archives):
    wrong = {}
    for archive in archives:
        with zipfile.ZipFile(archive) as zf:
            for item in zf.infolist():
                mode = item.external_attr >> 16
                if (item.create_system != 3 or not stat.S_ISREG(mode)
                        or stat.S_IMODE(mode) != _expected(item.filename)):
                    wrong[archive.name, item.filename] = (item.create_system, oct(mode))
    assert not wrong, wrong


def test_unzip_restores_the_modes(archives, tmp_path):
    """``unzip`` (Info-ZIP) gives every file its archive mode, whatever the umask."""
    for archive in archives:
        target = tmp_path / archive.stem
        subprocess.run(["sh", "-c", 'umask 077 && unzip -q "$0" -d "$1"', archive, target],
                       check=True)
        modes = {path.relative_to(target).as_posix(): stat.S_IMODE(path.stat().st_mode)
                 for path in target.rglob("*") if path.is_file()}
        assert modes, archive
        wrong = {name: oct(mode) for name, mode in modes.items() if mode != _expected(name)}
        assert not wrong, (archive.name, wrong)


def _as_nobody(host: Path, spec: Path, home: Path) -> subprocess.CompletedProcess:
    env = {"PATH": "/usr/bin:/bin", "HOME": str(home)}
    return run_as_other_user([str(host), str(spec)], [host.parent, spec.parent, sys.prefix,
                                                      sys.base_prefix], env)


@pytest.fixture
def other_user(tmp_path) -> dict[str, Path]:
    """A host, a home and a spec folder that ``nobody`` can use."""
    reason = other_user_skip()
    if reason is not None:
        pytest.skip(reason)
    place = open_folder(tmp_path / "shared")
    home = open_folder(place / "home", owner=True)
    host = compile_host(open_folder(place / "bin") / "host")
    return {"place": place, "home": home, "host": host}


@pytest.mark.parametrize("name", ["Allocator_n3m6", "ScalarPlant"])
def test_an_fmu_unpacked_by_root_runs_as_another_user(fmus, other_user, name):
    place = other_user["place"]
    unzip = unpacked(fmus[name], place / name)
    run = Run(fmus[name], unzip, steps=STEPS)
    done = _as_nobody(other_user["host"], run.spec(place / f"{name}.txt"), other_user["home"])
    assert done.returncode == 0, done.stderr[-3000:]
    assert np.array_equal(parse(done.stdout)[0, 0], run.fmpy())


def test_an_unreadable_resource_file_is_named_with_the_reason(fmus, other_user):
    place = other_user["place"]
    unzip = unpacked(fmus["ScalarPlant"], place / "closed")
    record = unzip / "resources" / "pan_fmu_python.txt"
    record.chmod(0o600)  # as Python's zipfile used to write it
    run = Run(fmus["ScalarPlant"], unzip, steps=STEPS)
    done = _as_nobody(other_user["host"], run.spec(place / "closed.txt"), other_user["home"])
    assert done.returncode == 4, done.stderr
    assert f"{record}: Permission denied" in done.stderr
