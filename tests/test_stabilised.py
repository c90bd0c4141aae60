"""The stabilised estimator: its update, its projection, and what holds by construction.

The oracles are written here: the update from its equations with NumPy's inverse, the
projection by enumerating every active set of the box (KKT conditions), the Lyapunov function
e^T R e of the error with exact data.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pan_fmu.adaptation.estimation import RLSSettings, channel_scale
from pan_fmu.adaptation.stabilised import NOISE_FLOOR, StabilisedRLS, project_box
from pan_fmu.allocation import make_allocator


def kkt_projection(a: np.ndarray, R: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """argmin ||x - a||_R over the box by trying every pattern of lower / free / upper."""
    m = a.size
    best, best_cost = None, np.inf
    for pattern in itertools.product((-1, 0, 1), repeat=m):
        pattern = np.array(pattern)
        x = np.where(pattern < 0, lo, np.where(pattern > 0, hi, 0.0))
        free = pattern == 0
        if free.any():
            fixed = ~free
            rhs = R[np.ix_(free, fixed)] @ (x[fixed] - a[fixed])
            x[free] = a[free] - np.linalg.solve(R[np.ix_(free, free)], rhs)
        if np.any(x < lo - 1e-12) or np.any(x > hi + 1e-12):
            continue
        cost = (x - a) @ R @ (x - a)
        if cost < best_cost:
            best, best_cost = x, cost
    return best


@given(st.integers(1, 5), st.integers(0, 2**31))
@settings(max_examples=60, deadline=None)
def test_the_projection_is_the_box_minimum_in_the_metric(m, seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(m, m))
    R = A @ A.T + 1e-3 * np.eye(m)
    a = rng.uniform(-1.5, 2.5, m)
    lo, hi = np.zeros(m), np.ones(m)
    x = project_box(a, R, lo, hi)
    oracle = kkt_projection(a, R, lo, hi)
    assert np.all(x >= lo) and np.all(x <= hi)
    cost = (x - a) @ R @ (x - a)
    assert cost <= (oracle - a) @ R @ (oracle - a) * (1 + 1e-9) + 1e-12
    assert x == pytest.approx(oracle, abs=1e-7)


def test_the_projection_leaves_a_point_inside_and_unbounded_elements_alone():
    R = np.array([[2.0, 1.0, 0.5], [1.0, 2.0, 0.0], [0.5, 0.0, 1.0]])
    inside = np.array([0.2, 0.7, 5.0])
    lo, hi = np.array([0.0, 0.0, -np.inf]), np.array([1.0, 1.0, np.inf])
    assert np.array_equal(project_box(inside, R, lo, hi), inside)
    x = project_box(np.array([1.4, 0.5, 3.0]), R, lo, hi)
    assert x[0] == 1.0 and np.isfinite(x).all()


def test_the_update_is_the_one_its_docstring_writes():
    """R <- lambda R + (1 - lambda) R0 + Phi^T Phi, theta <- the projection in the metric R of
    theta + R^-1 Phi^T e, with the channels scaled by their reach and lambda = exp(-h /
    memory)."""
    rng = np.random.default_rng(1)
    B = rng.normal(size=(3, 5)) * np.array([[10.0], [0.1], [1.0]])
    lo, hi = -np.ones(5), np.ones(5)
    rls = StabilisedRLS(B, RLSSettings(memory=2.0, p_limit=100.0, jump_steps=0), bounds=(lo, hi))
    c = channel_scale(B, lo, hi)
    theta, R = np.ones(5), np.eye(5) / 100.0
    w = np.array([0.9, 0.8, 0.7, 0.6, 0.75])
    for k in range(40):
        u = rng.uniform(-1.0, 1.0, 5)
        h = 0.01 * (1 + k % 3)
        y = B @ (w * u)
        rls.update(u, y, h=h)
        phi = (B / c[:, None]) * u
        lam = np.exp(-h / 2.0)
        R = lam * R + (1 - lam) * np.eye(5) / 100.0 + phi.T @ phi
        free = theta + np.linalg.inv(R) @ phi.T @ (y / c - phi @ theta)
        theta = kkt_projection(free, R, np.zeros(5), np.ones(5))
        assert rls.theta == pytest.approx(theta, abs=1e-9)
        assert rls.R == pytest.approx(R, rel=1e-12)


@given(st.integers(1, 6), st.integers(0, 6), st.sampled_from([0.001, 0.01, 0.1]),
       st.sampled_from(["one-sided", "asymmetric", "symmetric"]), st.integers(0, 2**31))
@settings(max_examples=40, deadline=None)
def test_with_exact_data_the_error_never_grows_in_the_metric_r(n, extra, h, box, seed):
    """Whatever B, box, step and commands (here from an allocator fed by the estimate itself,
    the closed loop that amplified rounding with the paper's projection), e^T R e of the error
    e = theta - w never grows, and w_hat stays within 1e-9 of a w in the box."""
    m = n + extra
    rng = np.random.default_rng(seed)
    B = rng.normal(size=(n, m)) * 10.0 ** rng.uniform(-1.5, 1.5, (n, 1))
    lo, hi = {"one-sided": (np.zeros(m), np.ones(m)),
              "asymmetric": (-rng.uniform(0.2, 2.0, m), rng.uniform(0.2, 2.0, m)),
              "symmetric": (-np.ones(m), np.ones(m))}[box]
    w = np.where(rng.random(m) < 0.5, 1.0, rng.uniform(0.0, 1.0, m))  # at the bound and inside
    rls = StabilisedRLS(B, RLSSettings(jump_steps=0), w0=w, bounds=(lo, hi))
    allocator = make_allocator("pan", B, lo, hi)
    centre, reach = B @ (0.5 * (lo + hi)), channel_scale(B, lo, hi)
    u = np.zeros(m)
    lyapunov = 0.0
    for k in range(300):
        v = centre + 0.3 * reach * np.sin(0.7 * k * np.arange(1, n + 1) + 0.1 * k)
        w_hat = rls.update(u, B @ (w * u), h=h)
        e = rls.theta - w
        now = e @ rls.R @ e
        assert now <= lyapunov * (1 + 1e-9) + 1e-26
        lyapunov = now
        u = allocator.allocate(v, w_hat).u
    assert np.max(np.abs(rls.w - w)) <= 1e-9


def test_the_covariance_stays_within_p_limit_and_never_freezes():
    """Constant commands excite one direction: P tends to p_limit along the others and no
    further; along the excited one it stays above its floor of the data's information."""
    B = np.array([[1.0, 1.0, 1.0]])
    rls = StabilisedRLS(B, RLSSettings(memory=1.0, p_limit=50.0), bounds=(-1.0, 1.0))
    for _ in range(5000):
        rls.update(np.full(3, 0.5), [1.5], h=0.01)
    values = np.linalg.eigvalsh(rls.P)
    assert values.max() <= 50.0 * (1 + 1e-12)
    assert values.max() > 49.0  # the two directions the command does not excite
    assert values.min() > 1e-3  # the excited one: bounded by the memory's information


def test_the_memory_is_in_seconds_whatever_the_step():
    """After a fault, with the reset off, the estimate moves at the same pace in time at 10 Hz,
    100 Hz and 1 kHz: forgetting over seconds, not per call."""
    B = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])
    errors = []
    for h in (0.1, 0.01, 0.001):
        rls = StabilisedRLS(B, RLSSettings(memory=2.0, jump_steps=0), bounds=(-1.0, 1.0))
        rng = np.random.default_rng(0)
        w = np.ones(3)
        for k in range(int(round(12.0 / h))):
            if k * h >= 10.0:
                w = np.array([1.0, 0.2, 1.0])
            u = rng.uniform(-1.0, 1.0, 3)
            rls.update(u, B @ (w * u), h=h)
        errors.append(abs(rls.w[1] - 0.2))
    assert max(errors) < 2.0 * min(errors)  # 2 s after the fault, about one memory
    assert 0.05 < min(errors) < 0.5


def test_a_jump_resets_the_covariance_and_noise_alone_does_not():
    B = np.array([[1.0, 1.0, 0.0, 0.5], [0.0, 1.0, 1.0, -0.5]])
    rng = np.random.default_rng(4)
    rls = StabilisedRLS(B, bounds=(-1.0, 1.0))
    w = np.ones(4)
    for k in range(6000):
        if k == 3000:
            w = np.array([1.0, 1.0, 0.3, 1.0])
            assert rls.resets == 0  # 30 s of noise of 1 %: no false reset
        u = rng.uniform(-1.0, 1.0, 4)
        y = B @ (w * u) + 0.01 * rng.standard_normal(2)
        rls.update(u, y, h=0.01)
    assert rls.resets == 1
    assert rls.w == pytest.approx(w, abs=0.03)


def test_exact_data_are_floored_at_the_level_of_rounding():
    """With exact y the noise level is the floor, so a fault as small as 1e-4 is seen."""
    B = np.array([[1.0, 2.0, 3.0]])
    rls = StabilisedRLS(B, bounds=(-1.0, 1.0))
    rng = np.random.default_rng(2)
    w = np.ones(3)
    for k in range(400):
        if k == 200:
            w = np.array([1.0, 1.0, 0.9999])
        u = rng.uniform(-1.0, 1.0, 3)
        rls.update(u, B @ (w * u), h=0.01)
    assert rls.stats[0] < NOISE_FLOOR ** 2
    assert rls.resets == 1


def test_the_bias_is_estimated_with_w_in_either_frame():
    B = np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [0.5, -0.5, 0.3, -0.3]])
    d = np.array([0.3, -0.2, 0.05])
    for frame in ("body", "earth"):
        rls = StabilisedRLS(B, RLSSettings(estimate_bias=True, bias_frame=frame),
                            bounds=(-1.0, 1.0))
        rng = np.random.default_rng(3)
        w = np.array([1.0, 0.5, 1.0, 0.8])
        for k in range(800):
            psi = 0.002 * k
            u = rng.uniform(-1.0, 1.0, 4)
            force = d if frame == "body" else rls_rotation(psi).T @ d
            rls.update(u, B @ (w * u) + force, psi=psi, h=0.05)
        assert rls.w == pytest.approx(w, abs=1e-4)
        assert rls.bias_state == pytest.approx(d, abs=1e-3)  # the mean over the last memory


def rls_rotation(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_non_finite_or_absurd_measurements_are_skipped():
    B = np.array([[1.0, 1.0]])
    rls = StabilisedRLS(B, bounds=(-1.0, 1.0))
    for y in ([np.nan], [np.inf], [1e308]):
        before = rls.theta.copy()
        rls.update([0.5, 0.5], y, h=0.01)
        assert np.array_equal(rls.theta, before)
    rls.update([np.nan, 0.5], [1.0], h=0.01)
    assert np.isfinite(rls.theta).all()


@pytest.mark.parametrize("kwargs,named", [
    ({"memory": 0.0}, "memory"), ({"memory": np.inf}, "memory"), ({"p_limit": -1.0}, "p_limit"),
    ({"jump_sigma": 1.0}, "jump_sigma"), ({"forgetting": 0.9}, "forgetting is a setting of the "
                                                               "paper"),
    ({"estimator": "paper", "memory": 3.0}, "memory is a setting of the stabilised"),
])
def test_settings_are_checked_and_foreign_ones_refused(kwargs, named):
    with pytest.raises(ValueError, match=named):
        RLSSettings(**kwargs)


def test_settings_move_between_estimators_keeping_the_shared_ones():
    paper = RLSSettings("paper", forgetting=0.9, estimate_bias=True, jump_steps=4)
    stabilised = paper.for_estimator("stabilised", memory=3.0)
    assert (stabilised.estimator, stabilised.memory, stabilised.forgetting) == (
        "stabilised", 3.0, 0.98)
    assert (stabilised.estimate_bias, stabilised.jump_steps) == (True, 4)
    back = stabilised.for_estimator("paper")
    assert back.memory == 5.0 and back.estimate_bias


def test_the_octocopter_loop_that_amplified_rounding_holds_its_estimate():
    """The X-octocopter of examples/vehicles with exact y and centre + sine demands at 100 Hz:
    with the projection element by element (the paper's RLS) the estimate left 1 within 4 s;
    in the metric R the error stays at the level of rounding, e^T R e never growing."""
    from pan_fmu.build import VEHICLES_DIR
    from pan_fmu.vehicle import load_vehicle

    vehicle = load_vehicle(VEHICLES_DIR / "octocopter.toml")
    allocator = vehicle.make_allocator()
    rls, B = allocator.estimator, vehicle.B
    centre, reach = B @ np.full(8, 0.5), channel_scale(B, vehicle.umin, vehicle.umax)
    u, lyapunov = np.zeros(8), 0.0
    for k in range(600):
        v = centre + 0.2 * reach * np.sin(2 * np.pi * np.array([0.3, 0.5, 0.7, 0.9]) * k * 0.01)
        u = allocator.step(k * 0.01, 0.01, v, B @ u).u
        e = rls.theta - 1.0
        assert e @ rls.R @ e <= lyapunov * (1 + 1e-9) + 1e-26
        lyapunov = e @ rls.R @ e
    assert np.max(np.abs(allocator.w_hat - 1.0)) < 1e-12


def test_a_slow_force_that_follows_the_commands_is_not_taken_for_w():
    """A positioning loop against a current: the thrust follows the current, d ~ -B u slowly.
    From the changes of y the estimate keeps w; the force itself is found as the mean."""
    B = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]])
    rng = np.random.default_rng(6)
    rls = StabilisedRLS(B, RLSSettings(estimate_bias=True), bounds=(-1.0, 1.0))
    w = np.array([1.0, 0.6, 1.0])
    for k in range(3000):
        t = 0.05 * k
        slow = 0.5 * np.array([np.sin(0.02 * t), np.cos(0.015 * t), 0.3])
        u = slow + 0.05 * rng.standard_normal(3)  # the excitation around a slow command
        d = -B @ slow  # the current the slow command holds against
        rls.update(u, B @ (w * u) + d, h=0.05)
    assert rls.w == pytest.approx(w, abs=1e-3)  # what d changes over one step, 2e-4 here
    assert rls.bias == pytest.approx(d, abs=0.1)  # a mean over 5 s lags a moving d: 0.08
