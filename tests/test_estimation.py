"""RLS of the effectiveness, the null-space excitation, and the adaptive allocator block."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pan_fmu.adaptation.adaptive import AdaptiveAllocator
from pan_fmu.adaptation.estimation import (
    EffectivenessRLS,
    NullSpaceExcitation,
    RLSSettings,
    max_step_in_box,
)
from pan_fmu.allocation import STATUS_CODES
from pan_fmu.plants.vessel import B_VESSEL

B_SCALAR = np.ones((1, 3))


def _feed(rls, w_true, steps, rng, bias=None, noise=0.0):
    B = rls.B
    for _ in range(steps):
        u = rng.uniform(-1, 1, rls.m)
        y = B @ (w_true * u) + (0.0 if bias is None else bias)
        rls.update(u, y + noise * rng.standard_normal(rls.n))
    return rls.w


@given(st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6), st.integers(0, 2**31))
@settings(max_examples=25, deadline=None)
def test_rls_identifies_w_from_exciting_inputs(w_true, seed):
    rls = EffectivenessRLS(B_VESSEL, RLSSettings("paper", forgetting=0.98, p0=10.0, p_max=10.0))
    w = _feed(rls, np.array(w_true), 200, np.random.default_rng(seed))
    assert w == pytest.approx(w_true, abs=1e-3)


def test_rls_estimates_a_constant_bias_with_w():
    rls = EffectivenessRLS(B_VESSEL, RLSSettings("paper", p0=10.0, p_max=10.0, estimate_bias=True))
    w_true, bias = np.array([1.0, 0.0, 0.5, 1.0, 0.8, 1.0]), np.array([3e-3, -2e-3, 1e-3])
    w = _feed(rls, w_true, 400, np.random.default_rng(2), bias=bias)
    assert w == pytest.approx(w_true, abs=1e-5)
    assert rls.bias == pytest.approx(bias, abs=1e-7)


def test_rls_projects_onto_the_unit_box():
    rls = EffectivenessRLS(B_SCALAR, RLSSettings("paper", p0=100.0, p_max=100.0))
    rng = np.random.default_rng(3)
    for _ in range(50):
        u = rng.uniform(-5, 5, 3)
        rls.update(u, [rng.uniform(-100, 100)])
        assert np.all((rls.w >= 0.0) & (rls.w <= 1.0))


def test_rls_covariance_stays_bounded_without_excitation():
    """Constant u excites one direction only; with forgetting P would blow up: it is clipped."""
    cfg = RLSSettings("paper", forgetting=0.9, p0=1.0, p_min=1e-3, p_max=50.0)
    rls = EffectivenessRLS(B_SCALAR, cfg)
    for _ in range(500):
        rls.update([1.0, 1.0, 1.0], [3.0])
    eig = np.linalg.eigvalsh(rls.P)
    assert eig.max() <= 50.0 * (1 + 1e-12) and eig.min() >= 1e-3 * (1 - 1e-12)
    assert rls.w == pytest.approx([1.0, 1.0, 1.0])


def test_rls_resets_covariance_on_a_jump_and_tracks_it():
    cfg = RLSSettings("paper", forgetting=1.0, p0=10.0, p_min=0.0, p_max=10.0, jump_steps=3)
    rls = EffectivenessRLS(B_VESSEL, cfg)
    rng = np.random.default_rng(4)
    _feed(rls, np.ones(6), 300, rng)
    assert rls.resets == 0
    converged = np.linalg.eigvalsh(rls.P).max()
    w_fault = np.array([1.0, 0.0, 0.5, 1.0, 1.0, 1.0])
    _feed(rls, w_fault, 3, rng)
    assert rls.resets == 1 and np.linalg.eigvalsh(rls.P).max() > converged
    assert _feed(rls, w_fault, 100, rng) == pytest.approx(w_fault, abs=1e-2)


def test_without_reset_and_forgetting_a_fault_is_learnt_slowly():
    """The reset is what makes RLS with lambda = 1 follow a fault: without it the data of the
    healthy past keep w_hat away from the truth."""

    def error_after_fault(jump_steps):
        cfg = RLSSettings("paper", forgetting=1.0, p0=10.0, p_min=0.0, p_max=10.0,
                          jump_steps=jump_steps)
        rls = EffectivenessRLS(B_VESSEL, cfg)
        rng = np.random.default_rng(5)
        _feed(rls, np.ones(6), 300, rng)
        w_fault = np.array([1.0, 0.0, 0.5, 1.0, 1.0, 1.0])
        return np.abs(_feed(rls, w_fault, 30, rng) - w_fault).max()

    assert error_after_fault(3) < 0.01 < 0.05 < error_after_fault(0)


def test_rls_skips_non_finite_and_empty_measurements():
    rls = EffectivenessRLS(B_SCALAR)
    before = rls.P.copy()
    rls.update([1.0, 1.0, 1.0], [np.nan])
    rls.update([0.0, 0.0, 0.0], [1.0])
    assert np.array_equal(rls.P, before) and rls.w.tolist() == [1.0, 1.0, 1.0]


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"forgetting": 0.0}, "forgetting"),
        ({"p_min": 2.0, "p0": 1.0}, "p_min"),
        ({"jump_steps": -1}, "jump_steps"),
        ({"bias_drift": -1.0}, "bias_drift"),
    ],
)
def test_rls_settings_validation(kwargs, name):
    with pytest.raises(ValueError, match=name):
        RLSSettings(**kwargs)


# ------------------------------------------------------------------------------------ excitation
def test_excitation_lies_in_the_null_space_and_in_the_box():
    w_hat = np.array([1.0, 0.0, 0.5, 1.0, 1.0, 1.0])
    Bf = B_VESSEL * w_hat
    null = np.linalg.svd(Bf)[2][3:].T
    exc = NullSpaceExcitation(-np.ones(6), np.ones(6), amplitude=0.5, period=5.57)
    rng = np.random.default_rng(6)
    for t in np.arange(0.0, 20.0, 0.2785):
        u = rng.uniform(-1, 1, 6)
        d = exc(t, u, null)
        assert Bf @ d == pytest.approx(np.zeros(3), abs=1e-15)
        assert np.all(np.abs(u + d) <= 1.0 + 1e-12)
    # away from the bounds: the documented multi-sine projected on the null space, whatever
    # orthonormal basis of it the caller passes
    small = NullSpaceExcitation(-np.ones(6), np.ones(6), amplitude=0.1, period=5.57)
    j = np.arange(6)
    for t in (0.0, 1.0, 3.3):
        raw = 0.1 * np.sin(2.0 * np.pi * (j + 1) * t / 5.57 + np.pi * j / 6)
        rotation = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        for basis in (null, null @ rotation):
            assert small(t, np.zeros(6), basis) == pytest.approx(null @ (null.T @ raw),
                                                                 abs=1e-15)


def test_excitation_off_is_zero_and_bounds_are_kept_at_saturation():
    null = np.linalg.svd(B_SCALAR)[2][1:].T
    off = NullSpaceExcitation([-5.0] * 3, [5.0] * 3, amplitude=0.0)
    assert off(0.3, np.zeros(3), null).tolist() == [0.0, 0.0, 0.0]
    on = NullSpaceExcitation([-5.0] * 3, [5.0] * 3, amplitude=0.2)
    assert on(0.3, np.full(3, 5.0), null) == pytest.approx(np.zeros(3))
    assert max_step_in_box(np.zeros(2), np.array([2.0, -0.5]), -np.ones(2), np.ones(2)) == 0.5


# ------------------------------------------------------------------------------------ block
def test_adaptive_allocator_outputs_and_status():
    alloc = AdaptiveAllocator(B_SCALAR, -5.0, 5.0, method="pinv", excitation=0.1)
    start = alloc.outputs
    assert start.u.tolist() == [0.0] * 3 and start.w_hat.tolist() == [1.0] * 3
    out = alloc.step(0.0, 0.1, [30.0], [0.0])
    assert np.all(np.abs(out.u) <= 5.0) and out.status != STATUS_CODES["exact"]
    bad = alloc.step(0.1, 0.1, [np.nan], [0.0])
    assert bad.status == STATUS_CODES["invalid-input"] and np.all(np.isfinite(bad.u))


def test_adaptive_allocator_pairs_y_with_the_delayed_command():
    """With delay d, the RLS sees the u output d calls before: a y built from it is exact."""
    w_true = np.array([1.0, 0.5, 0.0])
    for delay in (1, 3):
        alloc = AdaptiveAllocator(
            B_SCALAR, -5.0, 5.0, method="pinv", excitation=0.2, measurement_delay=delay,
            rls=RLSSettings("paper", forgetting=0.95, p0=1.0),
        )
        outputs = [np.zeros(3)] * delay
        for k in range(400):
            y = [float(w_true @ outputs[-delay])]
            outputs.append(alloc.step(0.1 * k, 0.1, [np.sin(0.05 * k) + 2.0], y).u)
        assert alloc.w_hat == pytest.approx(w_true, abs=1e-3)
    with pytest.raises(ValueError, match="measurement_delay"):
        AdaptiveAllocator(B_SCALAR, -5.0, 5.0, method="pinv", measurement_delay=0)


@pytest.mark.parametrize("method", ["pan", "pinv", "rpi", "direct", "qp"])
def test_the_excited_command_is_exactly_inside_the_box(method):
    """The largest excitation on small demands: u + d never passes a bound, not even by the
    rounding of the sum (unclipped, qp gave u = 1 + 2.2e-16 at step 1158)."""
    allocator = AdaptiveAllocator(B_VESSEL, -1.0, 1.0, method=method, excitation=1.0)
    rng = np.random.default_rng(3)
    for k in range(1200):
        u = allocator.step(k * 0.2785, 0.2785, rng.normal(0, 0.02, 3), np.zeros(3)).u
        assert np.all(np.abs(u) <= 1.0), (k, u.tolist())


@pytest.mark.parametrize(("name", "value"), [("excitation", -0.1), ("excitation", 1e307),
                                             ("excitation_period", 0.0)])
def test_excitation_settings_are_named(name, value):
    with pytest.raises(ValueError, match=f"^{name} must be"):
        AdaptiveAllocator(B_VESSEL, -1.0, 1.0, **{name: value})
