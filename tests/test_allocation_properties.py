"""Properties of every allocator over random problems (hypothesis): bounds, finiteness, status."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pan_fmu.allocation import ALLOCATORS, EXACT_RTOL, STATUS_CODES, make_allocator
from pan_fmu.allocation.base import box_origin
from pan_fmu.allocation.direct import min_linf_lp


@st.composite
def problems(draw):
    """B (n x m up to 6 x 16, equal columns), a box (may exclude zero), w (some zeros), v."""
    n = draw(st.integers(1, 6))
    m = draw(st.integers(n, 16))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    B = rng.normal(size=(n, m)) * 10.0 ** rng.uniform(-3, 1)
    for _ in range(draw(st.integers(0, m // 2))):
        i, j = rng.integers(0, m, 2)
        B[:, j] = B[:, i]
    hi = rng.uniform(0.1, 5.0, m)
    lo = -rng.uniform(0.1, 5.0, m)
    shift = draw(st.sampled_from(["none", "some", "all"]))
    if shift != "none":
        moved = rng.random(m) < (0.3 if shift == "some" else 1.0)
        offset = rng.uniform(-6.0, 6.0, m) * moved
        lo, hi = lo + offset, hi + offset
    w = None
    if draw(st.booleans()):
        w = np.where(rng.random(m) < 0.25, 0.0, rng.uniform(0.0, 1.0, m))
    v = rng.normal(size=n) * np.abs(B).sum(axis=1) * rng.uniform(0.0, 2.0)
    return B, lo, hi, w, v


def _check(result, lo, hi, B, w):
    u = result.u
    assert u.shape == lo.shape
    assert np.isfinite(u).all()
    assert np.all(u >= lo) and np.all(u <= hi)
    assert result.status in STATUS_CODES
    Bf = B if w is None else B * w
    np.testing.assert_allclose(result.achieved, Bf @ u, rtol=1e-12, atol=1e-12 * np.abs(B).max())


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_every_method_stays_in_bounds(problem):
    B, lo, hi, w, v = problem
    for name in ALLOCATORS:
        result = make_allocator(name, B, lo, hi).allocate(v, w)
        _check(result, lo, hi, B, w)
        if result.status == "exact":
            Bf = B if w is None else B * w
            err = np.max(np.abs(Bf @ result.u - v))
            assert err <= 10 * EXACT_RTOL * max(np.max(np.abs(v)), 1e-300)


@settings(max_examples=30, deadline=None)
@given(problems(), st.floats(0.01, 2.0))
def test_rate_limits_hold_for_every_method(problem, rate):
    B, lo, hi, w, v = problem
    dt = 0.1
    for name in ALLOCATORS:
        alloc = make_allocator(name, B, lo, hi, rate_max=rate, dt=dt)
        previous = alloc.u_prev
        for scale in (1.0, -1.0, 0.5):
            result = alloc.allocate(scale * v, w)
            _check(result, lo, hi, B, w)
            assert np.all(np.abs(result.u - previous) <= rate * dt * (1 + 1e-12) + 1e-15)
            previous = result.u


@settings(max_examples=30, deadline=None)
@given(problems(), st.sampled_from([np.nan, np.inf, -np.inf]), st.booleans())
def test_invalid_input_gives_safe_u(problem, bad, in_w):
    B, lo, hi, w, v = problem
    w = np.ones(B.shape[1]) if w is None else w.copy()
    (w if in_w else v)[0] = bad
    for name in ALLOCATORS:
        result = make_allocator(name, B, lo, hi).allocate(v, w)
        assert result.status == "invalid-input"
        np.testing.assert_array_equal(result.u, np.clip(0.0, lo, hi))
        assert np.isfinite(result.achieved).all()


def at_multiple_of_the_limit(problem, multiple):
    """Return ``(pan, w, Bf, centre, d, t)``: ``d`` is ``v - centre`` scaled to ``multiple``
    times the attainable limit along it (``t``: the oracle's least normalised norm of ``v``,
    about the box origin whose image is ``centre``); ``d`` is None when ``t`` is 0 or inf."""
    B, lo, hi, w, v = problem
    Bf = B if w is None else B * w
    _, t, _ = min_linf_lp(Bf, v, lo, hi)
    centre = Bf @ box_origin(lo, hi)
    d = (v - centre) / t * multiple if np.isfinite(t) and t >= 1e-6 else None
    return make_allocator("pan", B, lo, hi), w, Bf, centre, d, t


@settings(max_examples=80, deadline=None)
@given(problems(), st.floats(0.05, 1.0))
def test_pan_exact_whenever_the_lp_oracle_says_attainable(problem, fraction):
    """Hypothesis' search for a counter-example to PAN's exactness (with the stall fix)."""
    pan, w, _, centre, d, _ = at_multiple_of_the_limit(problem, fraction)
    if d is None:
        return
    v = centre + d  # attainable by construction
    r = pan.allocate(v, w)
    assert r.status == "exact"
    assert np.max(np.abs(r.achieved - v)) <= EXACT_RTOL * np.max(np.abs(v))


@settings(max_examples=60, deadline=None)
@given(problems(), st.floats(1.01, 5.0))
def test_pan_scales_unattainable_demands_by_the_oracle_fraction(problem, factor):
    """Beyond the attainable set, PAN achieves 1/factor of the demand, along it (43)."""
    pan, w, _, centre, d, t = at_multiple_of_the_limit(problem, factor)
    if not np.isfinite(t):  # outside the range of B diag(w): the QP (44)
        assert pan.allocate(problem[4], w).status == "fallback"
        return
    if d is None:
        return
    r = pan.allocate(centre + d, w)
    assert r.status == "scaled"
    fraction = (r.achieved - centre) @ d / (d @ d)
    assert fraction == pytest.approx(1.0 / factor, abs=1e-6)
    np.testing.assert_allclose(r.achieved - centre, fraction * d, atol=1e-8 * np.abs(d).max())
