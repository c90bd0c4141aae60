"""The allocator interface: argument checks, invalid input, rate limits, the factor cache."""

import numpy as np
import pytest

from pan_fmu.allocation import ALLOCATORS, STATUS_CODES, make_allocator

SCALAR_B = np.array([[1.0, 1.0, 1.0]])


@pytest.mark.parametrize("name", sorted(ALLOCATORS))
def test_scalar_case_exact(name):
    alloc = make_allocator(name, SCALAR_B, -5.0, 5.0)
    r = alloc.allocate([3.0], w=[1.0, 0.5, 0.0])
    assert r.status == "exact"
    np.testing.assert_allclose(r.achieved, [3.0], rtol=1e-9)
    assert r.achieved[0] == pytest.approx(r.u[0] + 0.5 * r.u[1])


@pytest.mark.parametrize("name", sorted(ALLOCATORS))
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_invalid_input_is_safe(name, bad):
    alloc = make_allocator(name, SCALAR_B, [-5.0, 1.0, -5.0], 5.0)
    for v, w in (([bad], None), ([1.0], [1.0, bad, 1.0])):
        r = alloc.allocate(v, w)
        assert r.status == "invalid-input"
        assert r.status_code == STATUS_CODES["invalid-input"] == 3
        np.testing.assert_array_equal(r.u, [0.0, 1.0, 0.0])
        assert np.isfinite(r.achieved).all()


@pytest.mark.parametrize(
    ("args", "word"),
    [
        ((np.ones(3), -1.0, 1.0), "B"),
        ((np.array([[1.0, np.nan]]), -1.0, 1.0), "B"),
        ((SCALAR_B, np.zeros(2), 1.0), "umin"),
        ((SCALAR_B, -1.0, [1.0, np.inf, 1.0]), "umax"),
        ((SCALAR_B, [-1.0, 2.0, -1.0], 1.0), "umin"),
    ],
)
def test_bad_arguments_name_the_argument(args, word):
    for name in ALLOCATORS:
        with pytest.raises(ValueError, match=word):
            make_allocator(name, *args)


def test_bad_name_and_bad_rates():
    with pytest.raises(ValueError, match="name"):
        make_allocator("nope", SCALAR_B, -1.0, 1.0)
    with pytest.raises(ValueError, match="dt"):
        make_allocator("pinv", SCALAR_B, -1.0, 1.0, rate_max=1.0)
    with pytest.raises(ValueError, match="rate_min"):
        make_allocator("pinv", SCALAR_B, -1.0, 1.0, rate_max=1.0, rate_min=0.5, dt=0.1)
    alloc = make_allocator("pinv", SCALAR_B, -1.0, 1.0)
    with pytest.raises(ValueError, match="v"):
        alloc.allocate([1.0, 2.0])


@pytest.mark.parametrize("name", sorted(ALLOCATORS))
def test_rate_limits_narrow_the_box(name):
    alloc = make_allocator(name, SCALAR_B, -5.0, 5.0, rate_max=2.0, dt=0.5)
    previous = alloc.u_prev.copy()
    for _ in range(4):
        r = alloc.allocate([12.0])
        assert np.all(np.abs(r.u - previous) <= 1.0 + 1e-12)
        previous = r.u
    np.testing.assert_allclose(r.u, [4.0, 4.0, 4.0])
    assert r.status == "exact"


def test_null_space_from_cache():
    alloc = make_allocator("pinv", SCALAR_B, -5.0, 5.0)
    w = np.array([1.0, 0.5, 0.0])
    N = alloc.null_space(w)
    assert N.shape == (3, 2)
    np.testing.assert_allclose((SCALAR_B * w) @ N, 0.0, atol=1e-14)
    np.testing.assert_allclose(N.T @ N, np.eye(2), atol=1e-14)
    assert alloc.factorisation(w) is alloc.factorisation(w.copy())


@pytest.mark.parametrize("name", sorted(ALLOCATORS))
def test_allocators_pickle_with_their_state(name):
    import pickle

    alloc = make_allocator(name, SCALAR_B, -5.0, 5.0, rate_max=4.0, dt=0.5)
    alloc.allocate([6.0], w=[1.0, 0.5, 0.0])
    clone = pickle.loads(pickle.dumps(alloc))
    a, b = alloc.allocate([6.0], w=[1.0, 0.5, 0.0]), clone.allocate([6.0], w=[1.0, 0.5, 0.0])
    np.testing.assert_array_equal(a.u, b.u)
    assert a.status == b.status


def test_factor_cache_keeps_the_recently_used():
    alloc = make_allocator("pan", SCALAR_B, -5.0, 5.0, cache_size=2)
    w1, w2, w3 = np.array([1.0, 1, 1]), np.array([1.0, 0.5, 0]), np.array([0.2, 1, 1])
    f1 = alloc.factorisation(w1)
    alloc.factorisation(w2)
    assert alloc.factorisation(w1) is f1  # a hit makes w1 the most recent
    alloc.factorisation(w3)  # drops w2, not w1
    assert alloc.factorisation(w1) is f1
    with pytest.raises(ValueError, match="w"):
        alloc.factorisation([1.0, np.nan, 1.0])
