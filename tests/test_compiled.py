"""The compiled kernels against the same source uncompiled, and against NumPy oracles.

The kernels do NumPy's arithmetic in NumPy's order, and compiled they call the same LAPACK
drivers and BLAS routines NumPy calls (:func:`pan_fmu.compiled.matvec`), so the closed loops give
the same numbers compiled and uncompiled, bit for bit, as they did before the kernels existed.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pan_fmu import compiled
from pan_fmu.adaptation.estimation import EffectivenessRLS, RLSSettings
from pan_fmu.loop import simulate_loop
from pan_fmu.plants.vessel import SupplyVessel, coriolis, rotation
from pan_fmu.scenarios import SCENARIOS

ROOT = Path(__file__).resolve().parents[1]

#: (scenario, allocator, algorithm) compared between the two modes
LOOPS = [("scalar", "pan", "gauss-seidel"), ("vessel", "pan", "gauss-seidel"),
         ("vessel", "qp", "jacobi")]

UNCOMPILED_LOOPS = """
import json, sys
import numpy as np
from pan_fmu import compiled
from pan_fmu.loop import simulate_loop
from pan_fmu.scenarios import SCENARIOS
assert not compiled.COMPILED
out = {}
for scenario, allocator, algorithm in json.loads(sys.argv[1]):
    rows = simulate_loop(SCENARIOS[scenario](), allocator, algorithm=algorithm)
    for name in rows.dtype.names:
        out[f"{scenario}/{allocator}/{algorithm}/{name}"] = rows[name]
np.savez(sys.argv[2], **out)
"""


def _uncompiled_env() -> dict[str, str]:
    return {**os.environ, "PAN_FMU_JIT": "0"}


@pytest.mark.skipif(not compiled.COMPILED, reason="the kernels run uncompiled here")
def test_the_closed_loops_agree_compiled_and_uncompiled(tmp_path):
    saved = tmp_path / "uncompiled.npz"
    subprocess.run([sys.executable, "-c", UNCOMPILED_LOOPS, json.dumps(LOOPS), str(saved)],
                   env=_uncompiled_env(), check=True, capture_output=True, text=True)
    uncompiled = np.load(saved)
    for scenario, allocator, algorithm in LOOPS:
        rows = simulate_loop(SCENARIOS[scenario](), allocator, algorithm=algorithm)
        for name in rows.dtype.names:
            theirs = uncompiled[f"{scenario}/{allocator}/{algorithm}/{name}"]
            assert np.array_equal(rows[name], theirs), (scenario, allocator, algorithm, name)


def _rls_oracle(rls: EffectivenessRLS, u: np.ndarray, y: np.ndarray) -> None:
    """The update of :class:`EffectivenessRLS` written out with NumPy (its docstring's formulas)."""
    s = rls.settings
    phi = np.hstack([rls.B * u, np.eye(rls.n)[:, : rls.size - rls.m] * rls.scale]) / rls.scale
    if np.linalg.norm(rls.B * u) <= s.min_regressor:
        return
    error = y / rls.scale - phi @ rls.theta
    jump = np.linalg.norm(rls.scale * error) > s.jump_threshold * np.linalg.norm(y) + s.jump_floor
    rls.jump_count = rls.jump_count + 1 if jump else 0
    if s.jump_steps and rls.jump_count >= s.jump_steps:
        rls.reset_covariance()
    P = rls.P
    gain = P @ phi.T @ np.linalg.inv(s.forgetting * np.eye(rls.n) + phi @ P @ phi.T)
    theta = rls.theta + gain @ error
    theta[: rls.m] = np.clip(theta[: rls.m], 0.0, 1.0)
    P = (P - gain @ phi @ P) / s.forgetting
    P[rls.m :, rls.m :] += s.bias_drift * np.eye(rls.size - rls.m)
    values, vectors = np.linalg.eigh(0.5 * (P + P.T))
    rls.theta, rls.P = theta, vectors @ np.diag(np.clip(values, s.p_min, s.p_max)) @ vectors.T


@pytest.mark.parametrize("bias", [False, True])
def test_the_rls_kernel_is_the_update_its_docstring_writes(bias):
    """On a sequence with a fault (a jump, resets) and a silent regressor, to rounding (the
    oracle inverts S where the kernel solves, and multiplies in another order)."""
    rng = np.random.default_rng(5)
    B = rng.normal(size=(3, 6))
    settings = RLSSettings("paper", estimate_bias=bias, bias_drift=0.5 if bias else 0.0, p_max=50.0)
    fast, oracle = EffectivenessRLS(B, settings), EffectivenessRLS(B, settings)
    w, d = np.ones(6), np.array([0.3, -0.2, 0.1]) if bias else np.zeros(3)
    for k in range(300):
        if k == 150:
            w = np.array([1.0, 0.5, 1.0, 0.0, 1.0, 1.0])
        u = np.zeros(6) if k % 37 == 0 else rng.uniform(-1.0, 1.0, 6)
        y = B @ (w * u) + d + 1e-4 * rng.standard_normal(3)
        fast.update(u, y)
        _rls_oracle(oracle, u, y)
        np.testing.assert_allclose(fast.theta, oracle.theta, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fast.P, oracle.P, rtol=1e-9, atol=1e-9)
        assert fast.jump_count == oracle.jump_count
    assert fast.resets == oracle.resets >= 1
    np.testing.assert_allclose(fast.w, w, atol=0.02)


def _rk4_oracle(vessel: SupplyVessel, state, dt, force, q):
    def f(x):
        J = rotation(x[2])
        nu, b = x[3:6], x[6:9]
        rhs = force + vessel.k_b * J.T @ b - coriolis(vessel.M, nu) @ nu - vessel.D @ nu
        return np.concatenate([J @ nu, np.linalg.solve(vessel.M, rhs),
                               -vessel.bias_rate * b + vessel.bias_gain * q])
    k1 = f(state)
    k2 = f(state + dt / 2 * k1)
    k3 = f(state + dt / 2 * k2)
    k4 = f(state + dt * k3)
    return state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_the_vessel_kernel_is_rk4_of_the_model():
    """One communication step of the vessel's kernel is one RK4 step of (48)-(49)."""
    rng = np.random.default_rng(2)
    vessel = SupplyVessel(seed=3, bias_gain=0.5)  # a current that matters within a few steps
    for k in range(50):
        state, u = vessel.state.copy(), rng.uniform(-1.0, 1.0, 6)
        q_rng = np.random.default_rng(0)
        q_rng.bit_generator.state = vessel.rng.bit_generator.state  # the plant's next draw
        h_bis = 0.2785 / vessel.scaling.time
        q = q_rng.standard_normal(3) / np.sqrt(h_bis)
        vessel.step(k * 0.2785, 0.2785, u)
        expected = _rk4_oracle(vessel, state, h_bis, vessel.B @ u, q)
        np.testing.assert_allclose(vessel.state, expected, rtol=1e-12, atol=1e-15)


NUMERICS = ["tests/test_allocation.py", "tests/test_allocation_oracle.py",
            "tests/test_allocation_pan.py", "tests/test_allocation_statuses.py",
            "tests/test_estimation.py", "tests/test_plants.py", "tests/test_loop.py",
            "tests/test_fast_paths.py", "tests/test_compiled.py"]


@pytest.mark.slow
@pytest.mark.skipif(not compiled.COMPILED, reason="the whole suite runs uncompiled here")
def test_the_numerics_tests_pass_uncompiled():
    """The tests of the allocators, the estimator, the plants and the loop, run again with the
    kernels uncompiled (as without numba, or in an FMU that carries no kernel cache)."""
    process = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                              "-p", "no:xdist", "-m", "not slow", *NUMERICS],
                             cwd=ROOT, env=_uncompiled_env(), capture_output=True, text=True,
                             timeout=1200)
    assert process.returncode == 0, process.stdout[-3000:]
    assert " passed" in process.stdout.splitlines()[-1]


@pytest.mark.skipif(not compiled.COMPILED, reason="the kernels run uncompiled here")
def test_the_products_are_numpys_bit_for_bit_compiled_and_not():
    """One-row and one-column products are where numba's BLAS routine differs from NumPy's."""
    rng = np.random.default_rng(8)
    for p, q, r in [(1, 3, 1), (1, 9, 1), (3, 9, 1), (9, 9, 1), (9, 1, 9), (1, 9, 9),
                    (9, 9, 3), (3, 9, 3), (6, 3, 3), (2, 1, 1)]:
        for _ in range(30):
            A, B, x = rng.normal(size=(p, q)), rng.normal(size=(q, r)), rng.normal(size=q)
            for a in (A, np.asfortranarray(A)):
                for f in (compiled.matvec, compiled.matvec.py_func):
                    assert np.array_equal(f(a, x), a @ x), (p, q)
                for b in (B, np.asfortranarray(B)):
                    for f in (compiled.matmul, compiled.matmul.py_func):
                        assert np.array_equal(f(a, b), a @ b), (p, q, r)
