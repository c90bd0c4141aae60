"""PAN against LP oracles (HiGHS): exact on every attainable demand, else scaled like direct."""

import numpy as np
import pytest

from pan_fmu.allocation import EXACT_RTOL, make_allocator
from pan_fmu.allocation.direct import bodson_lp, min_linf_lp

VESSEL_B = 1e-3 * np.array(
    [[13, 13, 0, 0, 0, 0], [0, 0, 11.6, 11.6, 6, 6.7], [0, 0, -4.6, -4.6, 2.7, 2.2]]
)


def random_cases(seed, count, demands=8):
    """Random B (n x m up to 6 x 16, equal columns, zero effectiveness), boxes, w and v."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        n = int(rng.integers(1, 7))
        m = int(rng.integers(n + 1, 17))
        B = rng.normal(size=(n, m))
        if rng.random() < 0.4:
            B[:, 1] = B[:, 0]
        lo, hi = -rng.uniform(0.2, 2.0, m), rng.uniform(0.2, 2.0, m)
        w = np.where(rng.random(m) < 0.15, 0.0, rng.uniform(0.3, 1.0, m))
        yield B, lo, hi, w, rng.normal(size=(demands, n))


def vessel_cases(seed, count, demands=8):
    """The paper's vessel B with random faults (some actuators lost, others weakened)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        w = np.where(rng.random(6) < 0.2, 0.0, rng.uniform(0.2, 1.0, 6))
        yield VESSEL_B, -np.ones(6), np.ones(6), w, rng.normal(size=(demands, 3)) * 0.02


def attainable_demands(cases):
    """Yield ``(Bf, lo, hi, w, v)`` with ``v`` attainable (the oracle's ``t <= 1``)."""
    rng = np.random.default_rng(7)
    for B, lo, hi, w, V in cases:
        for v in V:
            _, t, _ = min_linf_lp(B * w, v, lo, hi)
            if np.isfinite(t) and t > 0:
                yield B, lo, hi, w, v / t * rng.uniform(0.2, 1.0)


def exact_misses(literal, demands):
    """Count the attainable ``demands`` that PAN does not solve exactly."""
    misses = total = 0
    allocators = {}
    for B, lo, hi, w, v in demands:
        key = (B.tobytes(), lo.tobytes())
        alloc = allocators.setdefault(key, make_allocator("pan", B, lo, hi, literal=literal))
        r = alloc.allocate(v, w)
        total += 1
        err = np.max(np.abs(r.achieved - v))
        misses += r.status != "exact" or err > EXACT_RTOL * np.max(np.abs(v))
    return misses, total


@pytest.mark.parametrize(
    "cases", [(random_cases, 11, 120), (vessel_cases, 12, 60)], ids=["random", "vessel"]
)
def test_pan_is_exact_on_every_attainable_demand(cases):
    make, seed, count = cases
    misses, total = exact_misses(False, attainable_demands(make(seed, count)))
    assert total > 400
    assert misses == 0


@pytest.mark.slow
def test_pan_exact_on_many_random_demands_and_literal_variant_stalls():
    """The literal search misses some attainable demands (the stall); the shipped PAN none."""
    demands = list(attainable_demands(random_cases(5, 200, demands=10)))
    shipped, total = exact_misses(False, demands)
    literal, _ = exact_misses(True, demands)
    assert total > 1900
    assert shipped == 0
    assert literal > 0


@pytest.mark.parametrize("seed", [21, 22])
def test_unattainable_demands_are_scaled_like_direct_allocation(seed):
    checked = 0
    for B, lo, hi, w, V in random_cases(seed, 60):
        pan = make_allocator("pan", B, lo, hi)
        Bf = B * w
        for v in V * 3.0:
            _, t, _ = min_linf_lp(Bf, v, lo, hi)
            r = pan.allocate(v, w)
            if not np.isfinite(t):
                assert r.status == "fallback"  # v outside the range of B diag(w): QP (44)
                continue
            if t <= 1.0 + 1e-9:
                continue
            _, a, _ = bodson_lp(Bf, v, lo, hi)
            assert r.status == "scaled"
            # direction kept, and the same fraction of v as direct allocation achieves
            fraction = r.achieved @ v / (v @ v)
            np.testing.assert_allclose(r.achieved, fraction * v, atol=1e-9 * np.abs(v).max())
            assert fraction == pytest.approx(a, rel=1e-7)
            assert fraction == pytest.approx(1.0 / t, rel=1e-7)
            checked += 1
    assert checked > 50
