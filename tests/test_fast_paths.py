"""The closed loop's cheap computations against the NumPy forms they replace, bit for bit.

Each fast path is checked against the plain NumPy expression of the same quantity, written out
here as the oracle: the LAPACK calls, the finiteness test, the excitation's box search and the
metrics' single evaluation of the references, and the adaptive step of PAN in one compiled
call. Every one does the same arithmetic as before, so
the closed loop's results are unchanged to the last bit.
"""

from __future__ import annotations

import numpy as np
import pytest

from pan_fmu import lapack
from pan_fmu.adaptation.adaptive import AdaptiveAllocator
from pan_fmu.adaptation.estimation import RLSSettings, max_step_in_box
from pan_fmu.blocks import all_finite, as_scalar, as_vector
from pan_fmu.loop import simulate_loop
from pan_fmu.scenarios import VesselScenario

RNG = np.random.default_rng(13)


def test_lapack_calls_are_numpys_bit_for_bit():
    for _ in range(200):
        A = RNG.normal(size=(9, 9))
        P = 0.5 * (A + A.T)
        for mine, theirs in zip(lapack.eigh(P), np.linalg.eigh(P), strict=True):
            assert np.array_equal(mine, theirs)
        B = RNG.normal(size=(3, 6)) * RNG.uniform(0.0, 1.0, 6)
        for mine, theirs in zip(lapack.svd(B), np.linalg.svd(B), strict=True):
            assert np.array_equal(mine, theirs)
        S, R = A @ A.T + np.eye(9), RNG.normal(size=(9, 3))
        assert np.array_equal(lapack.solve(S, R), np.linalg.solve(S, R))


@pytest.mark.filterwarnings("ignore:invalid value encountered")
def test_lapack_failures_are_numpys_errors():
    with pytest.raises(np.linalg.LinAlgError):
        lapack.solve(np.zeros((2, 2)), np.ones((2, 1)))
    with pytest.raises(np.linalg.LinAlgError):
        lapack.eigh(np.full((3, 3), np.nan))


@pytest.mark.parametrize("value", [[1.0, 2.0], [1e308, -1e308], [np.nan], [1.0, np.inf],
                                   [-np.inf], []])
def test_all_finite_is_numpys_isfinite_all(value):
    arr = np.array(value, dtype=float)
    assert all_finite(arr) == bool(np.isfinite(arr).all())


def test_validation_fast_paths_keep_the_checks():
    x = np.array([1.0, 2.0])
    out = as_vector("u", x, 2)
    assert out is not x and np.array_equal(out, x)
    with pytest.raises(ValueError, match="u must be finite"):
        as_vector("u", np.array([1.0, np.nan]), 2)
    with pytest.raises(ValueError, match="u must have length 3"):
        as_vector("u", x, 3)
    assert as_scalar("x", 2.5) == 2.5
    with pytest.raises(ValueError, match="x must be finite"):
        as_scalar("x", float("inf"))


def _box_step_numpy(u, d, lo, hi) -> float:
    """The largest alpha in [0, 1] with lo <= u + alpha d <= hi, vectorised."""
    room = np.where(d > 0.0, hi - u, np.where(d < 0.0, lo - u, np.inf))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(d != 0.0, room / d, np.inf)
    return float(np.clip(np.min(ratios, initial=1.0), 0.0, 1.0))


def test_box_search_is_the_vectorised_formula_bit_for_bit():
    for _ in range(2000):
        lo, hi = -RNG.uniform(0.1, 2.0, 6), RNG.uniform(0.1, 2.0, 6)
        u = RNG.uniform(lo, hi)
        d = RNG.normal(size=6) * RNG.choice([0.0, 0.1, 3.0], 6)
        assert max_step_in_box(u, d, lo, hi) == _box_step_numpy(u, d, lo, hi)


def test_summarize_evaluates_each_reference_once_with_the_same_metrics():
    from pan_fmu import metrics

    scenario = VesselScenario(stop_time=0.2785 * 400)
    result = simulate_loop(scenario, "pan")
    calls = []

    class Counted(VesselScenario):
        def tracked(self):
            def counted(reference):
                return lambda t: calls.append(t) or reference(t)
            return {name: counted(ref) for name, ref in super().tracked().items()}

    fast = metrics.summarize(result, Counted(stop_time=scenario.stop_time))
    assert len(calls) == 3 * result.size  # three axes, each once per row
    tracked = scenario.tracked()
    events, time = scenario.events(), result["time"]
    faults = metrics.faults_within(scenario.faults.times, time, scenario.step)
    assert fast["iae plant.eta[1]"] == metrics.tracking_iae(result, tracked)["plant.eta[1]"]
    recovery = metrics.recovery_times(result, tracked, faults, events, scenario.recovery_tol)
    peaks = metrics.fault_peaks(result, tracked, faults, events)
    assert [fast["tracking back 1 (s)"], fast["tracking peak 1"]] == [recovery[0], peaks[0]]


def _twins(B, umin, umax, **settings):
    """An adaptive allocator whose steps are one compiled call, and its twin that calls the
    parts one by one."""
    fused = AdaptiveAllocator(B, umin, umax, **settings)
    parts = AdaptiveAllocator(B, umin, umax, **settings)
    parts.fused = False
    assert fused.fused
    return fused, parts


def _state(alloc: AdaptiveAllocator) -> list:
    est, allocator = alloc.estimator, alloc.allocator
    fac = allocator.last_factorisation
    return [*alloc.outputs, est.theta, est.P, est.jump_count, est.resets, allocator.u_prev,
            fac.Bf, fac.pinv, fac.null, fac.rank, list(allocator._cache), list(alloc.history)]


def _assert_same(a: list, b: list) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        if isinstance(x, list):
            _assert_same(x, y)
        else:
            assert np.asarray(x).tobytes() == np.asarray(y).tobytes(), (x, y)


def _demands(reach: np.ndarray, steps: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(v, y) pairs that take every way through a step: ordinary, infeasible (scaled) and
    out-of-range demands, NaN and Inf in v and y, a y of 1e308 that makes the estimate NaN,
    and a silent y that drives the estimate to 0 (then PAN's fallback (44)). The estimate
    overflows where 1e308 / max|B| does. ``reach``: the largest force along each axis."""
    n, pairs = reach.size, []
    for k in range(steps):
        v = RNG.normal(size=n) * reach * (0.1 if k % 7 else 2.0)
        y = RNG.normal(size=n) * reach * 0.1
        if k % 23 == 5:
            v[0] = np.nan
        if k % 29 == 11:
            y[-1] = np.inf
        if 40 <= k < 80:
            y = np.zeros(n)  # silent: every estimate falls towards 0
        pairs.append((v, y))
    pairs.append((np.ones(n), np.full(n, 1e308)))  # the estimate overflows to NaN
    pairs += [(np.ones(n), np.ones(n))] * 3
    return pairs


@pytest.mark.parametrize("case", ["scalar", "vessel", "vessel-stalls"])
def test_the_fused_adaptive_step_is_the_parts_step_bit_for_bit(case):
    """The adaptive step of PAN in one compiled call against its parts called one by one: every
    output, the estimator's state, the allocator's command memory, factorisation and cache."""
    scenario = VesselScenario()
    if case == "scalar":
        B, umin, umax = np.full((1, 3), 0.5), -5.0, 5.0
        settings = {"excitation": 0.2,
                    "rls": RLSSettings("paper", p0=100.0, p_max=100.0, estimate_bias=True)}
    else:
        B, umin, umax = scenario.B_matrix, scenario.umin, scenario.umax
        settings = {"excitation": 0.1, "excitation_period": 5.57,
                    "rls": RLSSettings("paper", forgetting=0.99, p0=10.0, p_min=1e-3,
                                       p_max=10.0, jump_threshold=0.3, estimate_bias=True,
                                       bias_drift=0.5)}
    if case == "vessel-stalls":
        settings["max_steps"] = 1  # PAN stops after one step: the exact LP finishes
    # y is random here: with the delay to be found, no delay would be confirmed, nothing learnt
    settings["measurement_delay"] = 1
    fused, parts = _twins(B, umin, umax, **settings)
    statuses = set()
    reach = np.abs(B) @ (np.maximum(np.abs(umin), np.abs(umax)) * np.ones(B.shape[1]))
    for k, (v, y) in enumerate(_demands(reach, 160)):
        with np.errstate(all="ignore"):
            statuses.add(fused.step(0.1 * k, 0.1, v, y).status)
            parts.step(0.1 * k, 0.1, v, y)
        _assert_same(_state(fused), _state(parts))
    assert statuses == {0, 1, 2, 3}
    assert np.isnan(fused.estimator.theta).any()  # the last steps ran on a NaN estimate


def test_the_fused_step_covers_pan_with_the_papers_estimator_only():
    B, lo, hi, paper = np.ones((1, 3)), -1.0, 1.0, RLSSettings("paper")
    assert AdaptiveAllocator(B, lo, hi, rls=paper).fused
    assert not AdaptiveAllocator(B, lo, hi).fused  # the stabilised estimator
    assert not AdaptiveAllocator(B, lo, hi, rls=paper, adaptive=False).fused
    assert not AdaptiveAllocator(B, lo, hi, rls=paper, method="qp").fused
    assert not AdaptiveAllocator(B, lo, hi, rls=paper, rate_max=1.0, dt=0.1).fused
    assert not AdaptiveAllocator(B, lo, hi, rls=RLSSettings(estimator="stuck")).fused
    vessel = VesselScenario()
    earth = RLSSettings("paper", estimate_bias=True, bias_frame="earth")
    assert not AdaptiveAllocator(vessel.B_matrix, vessel.umin, vessel.umax, rls=earth).fused
