"""PAN on the paper's named cases, the search's special cases, and both kernel paths."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from pan_fmu import compiled
from pan_fmu.allocation import _search, make_allocator
from pan_fmu.allocation.direct import min_linf_lp
from pan_fmu.allocation.qp import solve_qp44
from pan_fmu.compiled import COMPILED

SCALAR_B = np.array([[1.0, 1.0, 1.0]])
VESSEL_B = 1e-3 * np.array(
    [[13, 13, 0, 0, 0, 0], [0, 0, 11.6, 11.6, 6, 6.7], [0, 0, -4.6, -4.6, 2.7, 2.2]]
)
VESSEL_FAULT = np.array([1.0, 0.0, 0.5, 1.0, 1.0, 1.0])  # (56)
SCALAR_FAULT = np.array([1.0, 0.5, 0.0])  # (45), t >= 320 s


@pytest.mark.parametrize(
    ("v", "u", "status", "steps"),
    [
        (3.0, [2.4, 1.2, 0.0], "exact", 0),  # the pseudo-inverse (11) is inside the box
        (7.0, [5.0, 4.0, 0.0], "exact", 1),  # one step, stopped at the bound (41)
        (-7.0, [-5.0, -4.0, 0.0], "exact", 1),
        (7.5, [5.0, 5.0, 0.0], "exact", 1),  # the whole capacity
        (10.0, [5.0, 5.0, 0.0], "scaled", 2),  # infeasible: (42)-(43)
    ],
)
def test_scalar_plant_with_the_papers_last_fault(v, u, status, steps):
    r = make_allocator("pan", SCALAR_B, -5.0, 5.0).allocate([v], SCALAR_FAULT)
    assert r.status == status
    np.testing.assert_allclose(r.u, u, atol=1e-12)
    assert r.iterations == steps
    assert r.achieved[0] == pytest.approx(min(abs(v), 7.5) * np.sign(v), rel=1e-12)


def vessel_demands(count=400, seed=3):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(count, 3)) * np.array([0.012, 0.015, 0.006])


@pytest.mark.parametrize("w", [VESSEL_FAULT, np.ones(6)], ids=["fault-56", "no-fault-twins"])
def test_vessel_exact_whenever_attainable(w):
    """With W = I the twin thrusters make N_fs rank deficient; the search goes on regardless."""
    pan = make_allocator("pan", VESSEL_B, -1.0, 1.0)
    Bf = VESSEL_B * w
    seen = set()
    for v in vessel_demands():
        r = pan.allocate(v, w)
        _, t, _ = min_linf_lp(Bf, v, -np.ones(6), np.ones(6))
        seen.add((r.status, t <= 1.0))
        if t <= 1.0:
            assert r.status == "exact"
            np.testing.assert_allclose(r.achieved, v, rtol=0, atol=1e-9 * np.abs(v).max())
        else:
            assert r.status == "scaled"
        if w[1] == 0.0:
            assert abs(r.u[1]) < 1e-15  # the lost main propeller is never commanded
    assert {("exact", True), ("scaled", False)} <= seen


def test_vessel_search_takes_steps_and_literal_variant_agrees_when_it_succeeds():
    shipped = make_allocator("pan", VESSEL_B, -1.0, 1.0)
    literal = make_allocator("pan", VESSEL_B, -1.0, 1.0, literal=True)
    steps = []
    for v in vessel_demands(200, seed=4):
        a, b = shipped.allocate(v, VESSEL_FAULT), literal.allocate(v, VESSEL_FAULT)
        steps.append(a.iterations)
        if b.status == "exact":
            assert a.status == "exact"
            np.testing.assert_allclose(a.u, b.u, atol=1e-12)
    assert max(steps) >= 2


def test_box_excluding_zero_is_searched_about_its_centre():
    pan = make_allocator("pan", SCALAR_B, 1.0, 5.0)
    r = pan.allocate([6.0])
    assert r.status == "exact"
    np.testing.assert_allclose(r.u, [2.0, 2.0, 2.0])
    r = pan.allocate([2.0])  # below the least attainable 3: scaled about the centre
    assert r.status == "scaled"
    np.testing.assert_allclose(r.u, [1.0, 1.0, 1.0])


def test_demand_outside_the_range_falls_back_to_qp44():
    pan = make_allocator("pan", VESSEL_B, -1.0, 1.0)
    r = pan.allocate([0.01, 0.0, 0.0], w=[0.0, 0.0, 1.0, 1.0, 1.0, 1.0])  # no surge thruster
    assert r.status == "fallback"
    assert np.all(np.abs(r.u) <= 1.0)
    assert r.achieved[0] == 0.0


def test_literal_variant_singularity_goes_to_qp44():
    """An inconsistent N_fs with k <= m - k' is the paper's singularity (section 3.3)."""
    B = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    literal = make_allocator("pan", B, -1.0, 1.0, literal=True)
    r = literal.allocate([1.0, 1.5])  # actuator 3 alone must give 1.5 > 1: its N row is zero
    assert r.status == "fallback"
    shipped = make_allocator("pan", B, -1.0, 1.0).allocate([1.0, 1.5])
    assert shipped.status == "scaled"
    np.testing.assert_allclose(shipped.achieved, np.array([1.0, 1.5]) / 1.5)


def test_stalled_search_finishes_with_the_exact_lp():
    """With max_steps=1 the search is cut short: the LP finish still solves it exactly."""
    pan = make_allocator("pan", VESSEL_B, -1.0, 1.0, max_steps=1)
    for v in vessel_demands(100, seed=5):
        r = pan.allocate(v, VESSEL_FAULT)
        _, t, _ = min_linf_lp(VESSEL_B * VESSEL_FAULT, v, -np.ones(6), np.ones(6))
        assert r.status == ("exact" if t <= 1.0 else "scaled")


KERNEL_SCRIPT = """
import json, sys
import numpy as np
from pan_fmu.allocation import make_allocator
from pan_fmu.compiled import COMPILED
assert not COMPILED
cases = json.loads(sys.stdin.read())
out = []
for B, lo, hi, w, v, literal in cases:
    r = make_allocator("pan", np.array(B), lo, hi, literal=literal).allocate(v, w)
    out.append([r.u.tolist(), r.status, r.iterations])
print(json.dumps(out))
"""


def _kernel_cases():
    rng = np.random.default_rng(9)
    cases = []
    for k in range(30):
        n, m = int(rng.integers(1, 5)), int(rng.integers(5, 10))
        B = rng.normal(size=(n, m))
        B[:, 1] = B[:, 0]
        cases.append([B.tolist(), -1.0, 1.0, rng.uniform(0, 1, m).tolist(),
                      (rng.normal(size=n) * 2).tolist(), bool(k % 2)])
    return cases


def test_uncompiled_kernel_gives_the_compiled_numbers():
    """The same source uncompiled (PAN_FMU_JIT=0, as without numba) gives the same answers."""
    cases = _kernel_cases()
    env = dict(os.environ, PAN_FMU_JIT="0")
    proc = subprocess.run([sys.executable, "-c", KERNEL_SCRIPT], input=json.dumps(cases),
                          capture_output=True, text=True, env=env, check=True)
    uncompiled = json.loads(proc.stdout)
    statuses = set()
    for (B, lo, hi, w, v, literal), (u, status, iterations) in zip(cases, uncompiled, strict=True):
        r = make_allocator("pan", np.array(B), lo, hi, literal=literal).allocate(v, w)
        np.testing.assert_allclose(r.u, u, atol=1e-10)
        assert (r.status, r.iterations) == (status, iterations)
        statuses.add(status)
    assert {"exact", "scaled"} <= statuses
    if COMPILED:
        assert _search.pan_kernel.signatures  # the in-process path really is compiled


def test_qp44_back_ends_agree():
    """DAQP and SciPy's BVLS (used where DAQP is absent) give the same minimiser of (44)."""
    rng = np.random.default_rng(13)
    for _ in range(20):
        n, m = int(rng.integers(1, 5)), int(rng.integers(5, 12))
        B, v = rng.normal(size=(n, m)), rng.normal(size=n) * 3.0
        lo, hi = -rng.uniform(0.5, 1.5, m), rng.uniform(0.5, 1.5, m)
        a, _, ok_a = solve_qp44(B, v, lo, hi, 1e12, 1.0, 1.0, backend="daqp")
        b, _, ok_b = solve_qp44(B, v, lo, hi, 1e12, 1.0, 1.0, backend="bvls")
        assert ok_a and ok_b
        np.testing.assert_allclose(a, b, atol=1e-8)


def test_qp_allocator_on_either_back_end():
    """The ``qp`` strategy on BVLS (its default without DAQP) allocates as it does on DAQP."""
    B = np.array([[1.0, 1.0, 0.5, 0.0], [0.0, 1.0, -1.0, 2.0]])
    on = {backend: make_allocator("qp", B, -1.0, 1.0, backend=backend)
          for backend in ("daqp", "bvls")}
    rng = np.random.default_rng(3)
    statuses = set()
    for _ in range(20):
        v, w = rng.normal(0.0, 1.5, 2), rng.uniform(0.2, 1.0, 4)
        a, b = (on[backend].allocate(v, w) for backend in ("daqp", "bvls"))
        np.testing.assert_allclose(a.achieved, b.achieved, atol=1e-8)
        np.testing.assert_allclose(a.u, b.u, atol=1e-4)  # (44) is ill-conditioned: q/r = 1e12
        # the solver of (44) that PAN's singularity fallback calls: where DAQP gives up on
        # these ill-conditioned problems, BVLS answers
        u, _, ok = solve_qp44(B * w, v, -np.ones(4), np.ones(4), 1e12, 1.0, 0.5, backend="daqp")
        assert ok
        np.testing.assert_allclose((B * w) @ u, b.achieved, atol=1e-8)
        error = np.abs((B * w) @ a.u - v).max()
        assert a.status == b.status == ("exact" if error <= 1e-9 * np.abs(v).max()
                                        else "fallback")
        statuses.add(a.status)
    assert statuses == {"exact", "fallback"}
    with pytest.raises(ValueError, match="backend"):
        make_allocator("qp", B, -1.0, 1.0, backend="simplex")


COPY_SCRIPT = """
import sys
sys.path.insert(0, sys.argv[1])
import pan_fmu
from pan_fmu import compiled
from pan_fmu.fmi.build import kernel_cache
assert pan_fmu.__file__.startswith(sys.argv[1]) and compiled.COMPILED
kernel_cache()
for kernel in compiled.JITTED:
    if kernel.signatures:
        print(kernel.py_func.__name__, sum(kernel.stats.cache_hits.values()),
              sum(kernel.stats.cache_misses.values()))
"""


def _default_jit() -> dict[str, str]:
    """This environment without a ``PAN_FMU_JIT`` choice: the package's default applies."""
    return {k: v for k, v in os.environ.items() if k != "PAN_FMU_JIT"}


def _package_copy(folder):
    """A copy of the package's sources in ``folder/resources/pan_fmu``, as an FMU carries it."""
    from pathlib import Path

    import pan_fmu

    source = Path(pan_fmu.__file__).parent
    copy = Path(folder) / "resources" / "pan_fmu"
    for path in source.rglob("*.py"):
        target = copy / path.relative_to(source)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(path.read_bytes())
    return copy


@pytest.mark.skipif(not COMPILED, reason="the kernels run uncompiled here")
def test_a_cache_made_for_another_numba_or_cpu_is_not_used(tmp_path):
    """Rather than compile on its first call, a copy whose cache is for another target (or
    that carries none) runs the kernels uncompiled: the same numbers, nothing compiled."""
    copy = _package_copy(tmp_path)
    script = ("import sys; sys.path.insert(0, sys.argv[1]); from pan_fmu import compiled; "
              "print(compiled.COMPILED)")
    for record in (None, compiled.cache_target().replace("cpu ", "cpu other-")):
        if record is not None:
            (copy / compiled.CACHE_RECORD).write_text(record)
        proc = subprocess.run([sys.executable, "-c", script, str(copy.parent)], cwd=tmp_path,
                              capture_output=True, text=True, check=True, env=_default_jit())
        assert proc.stdout.split() == ["False"], record


@pytest.mark.skipif(not COMPILED, reason="the kernels run uncompiled here")
def test_a_copy_of_the_package_with_the_cache_files_loads_the_compiled_kernels(tmp_path):
    """What an FMU's resources carry so that the kernels are compiled neither on load nor on
    the first call: a copy of the package with the cache files loads every kernel from them."""
    from pathlib import Path

    import pan_fmu
    from pan_fmu.fmi.build import kernel_cache

    copy = _package_copy(tmp_path)  # new mtimes, as when an FMU is unpacked
    for path in kernel_cache():
        target = copy / path.relative_to(Path(pan_fmu.__file__).parent)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(path.read_bytes())
    (copy / compiled.CACHE_RECORD).write_text(compiled.cache_target())
    proc = subprocess.run([sys.executable, "-c", COPY_SCRIPT, str(copy.parent)], cwd=tmp_path,
                          capture_output=True, text=True, check=True, env=_default_jit())
    counts = {name: (int(hits), int(misses))
              for name, hits, misses in map(str.split, proc.stdout.splitlines())}
    assert {"pan_kernel", "rls_step", "svd_factors", "clipped_answer", "excited", "pan_rls_step",
            "vessel_rk4"} <= set(counts)
    assert all(misses == 0 and hits >= 1 for hits, misses in counts.values()), counts
