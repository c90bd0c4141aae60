"""FMUs in a folder the host process cannot write, for an account with no writable home.

An FMU unpacked by root and run as ``nobody`` (whose home, ``/nonexistent``, does not exist) can
write neither beside its modules nor in a home or cache folder. It must still start, use the
compiled kernels it carries (no compile at start-up) and give FMPy's numbers:

* in the C host, ``fmi2Instantiate`` to the last step, exit 0, outputs equal to FMPy's;
* in Python, the FMU's copy of the package loads every kernel PAN, the QP allocator and the
  estimator call from the FMU's cache (cache hits, no miss: nothing is compiled).

The first-instance time (``host --first``: dlopen to the end of the first fmi2DoStep) is printed
for the record (``pytest -s``), not asserted.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from other_user import open_folder, other_user_skip, run_as_other_user, unpacked
from test_native_hosts import Run, compile_host, parse

STEPS = 5
#: the environment of the other user's processes: no writable home, no cache folder
NO_HOME = {"PATH": "/usr/bin:/bin", "HOME": "/nonexistent"}

KERNELS = """
import json, sys
sys.path.insert(0, sys.argv[1])
import numpy as np
from pan_fmu import compiled
from pan_fmu.allocation import make_allocator
from pan_fmu.scenarios import SCENARIOS
from pan_fmu.loop import simulate_loop

for name in ("scalar", "vessel"):
    scenario = SCENARIOS[name]()
    for method in ("pan", "qp"):
        simulate_loop(scenario, method, stop_time=5 * scenario.step)
    B = scenario.B_matrix
    make_allocator("pan", B, scenario.umin, scenario.umax).allocate(np.ones(B.shape[0]))
print(json.dumps({
    "package": compiled.__file__, "compiled": compiled.COMPILED,
    "read_only": compiled._SHIPPED is not None,
    "hits": sum(sum(d.stats.cache_hits.values()) for d in compiled.JITTED),
    "misses": sum(sum(d.stats.cache_misses.values()) for d in compiled.JITTED),
}))
"""


@pytest.fixture
def place(tmp_path) -> Path:
    reason = other_user_skip()
    if reason is not None:
        pytest.skip(reason)
    return open_folder(tmp_path / "shared")


def _reachable(place: Path) -> list[Path | str]:
    return [place, sys.prefix, sys.base_prefix]


@pytest.mark.parametrize("name", ["Allocator_n3m6", "SupplyVessel"])
def test_a_read_only_fmu_runs_in_the_c_host_without_a_home(fmus, place, name):
    host = compile_host(open_folder(place / "bin") / "host")
    out = open_folder(place / "out", owner=True)
    unzip = unpacked(fmus[name], place / name)
    run = Run(fmus[name], unzip, steps=STEPS)
    first = out / "first.txt"
    done = run_as_other_user([str(host), "--first", str(first), str(run.spec(place / "s.txt"))],
                             _reachable(place), NO_HOME)
    assert done.returncode == 0, done.stderr[-3000:]
    assert np.array_equal(parse(done.stdout)[0, 0], run.fmpy())
    print(f"{name}: first instance {int(first.read_text().split()[1]) * 1e-9:.2f} s")


def test_a_read_only_fmu_loads_the_kernels_it_carries(fmus, place):
    """No kernel is compiled: every one the loops call comes from the FMU's cache."""
    import json

    unzip = unpacked(fmus["Allocator_n3m6"], place / "fmu")
    done = run_as_other_user([sys.executable, "-c", KERNELS, str(unzip / "resources")],
                             _reachable(place), NO_HOME)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.splitlines()[-1])
    assert report["package"].startswith(str(unzip / "resources")), report
    assert report["compiled"] and report["read_only"], report
    assert report["hits"] > 0 and report["misses"] == 0, report
