"""Constructions shared by the geometry tests: random cameras, points, and comparison up to
scale (homogeneous objects are equal when proportional, sign included)."""

from __future__ import annotations

import functools

import numpy as np

from app.geometry.decompose import null_lines
from app.geometry.trifocal import EPIPOLE_KEYS, FUNDAMENTAL_KEYS


@functools.cache
def first_batched_size() -> int:
    """The least batch of tensors that null_lines leaves to the block path (its lines
    pending, computed on first use, fused with the caller's pass): the size from which the
    large-batch paths run, found through the public function rather than read off the
    private threshold."""
    for n in range(1, 10_000):
        T = np.zeros((n, 3, 3, 3))
        if null_lines(T).pending_for(T):
            return n
    raise AssertionError("null_lines never leaves a batch to the block path")


def proportional_error(a: np.ndarray, b: np.ndarray, ncore: int = 1) -> np.ndarray:
    """min over s of |a/|a| - s b/|b||, per item: 0 when a and b are proportional."""
    axes = tuple(range(-ncore, 0))
    a = a / np.sqrt(np.sum(a * a, axis=axes, keepdims=True))
    b = b / np.sqrt(np.sum(b * b, axis=axes, keepdims=True))
    c = np.sum(a * b, axis=axes, keepdims=True)
    return np.sqrt(np.sum((a - c * b) ** 2, axis=axes))


def assert_proportional(a, b, ncore: int = 1, tol: float = 1e-10) -> None:
    err = proportional_error(np.asarray(a, float), np.asarray(b, float), ncore)
    assert np.all(err <= tol), f"not proportional: max error {np.max(err):.3g}"


def random_cameras(rng: np.random.Generator, n: int | tuple[int, ...] = (), views: int = 3):
    shape = (n,) if isinstance(n, int) else n
    return rng.normal(size=shape + (views, 3, 4))


def det4_tensor(Pi, Pj, Pk):
    """eq. 22 by brute force with np.linalg.det, 0-based PAIRS."""
    pairs = [(1, 2), (2, 0), (0, 1)]
    T = np.empty((3, 3, 3))
    for n, (a, b) in enumerate(pairs):
        for u in range(3):
            for v in range(3):
                T[n, u, v] = np.linalg.det(np.stack([Pi[a], Pi[b], Pj[u], Pk[v]]))
    return T




def assert_lists_fail_as_arrays(fn, cameras: np.ndarray) -> BaseException:
    """fn(cameras as nested lists), a plain-Python path, fails exactly as fn(cameras as an
    array), the array path: the same exception type and message. Returns that exception."""
    import pytest

    with pytest.raises(Exception) as from_lists:
        fn(cameras.tolist())
    with pytest.raises(Exception) as from_array:
        fn(cameras)
    assert type(from_lists.value) is type(from_array.value)
    assert str(from_lists.value) == str(from_array.value)
    return from_lists.value


def assert_close(a, b, rtol=1e-12):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    scale = max(float(np.max(np.abs(b))) if b.size else 0.0, 1e-300)
    assert float(np.max(np.abs(a - b))) <= rtol * scale if a.size else True


def compare_three(got, ref, skip_pairs=()):
    assert_close(got.tensor, ref["tensor"])
    assert_close(got.condition, ref["condition"])
    np.testing.assert_array_equal(got.coincident, ref["coincident"])
    np.testing.assert_array_equal(got.collinear, ref["collinear"])
    for key in EPIPOLE_KEYS:
        if not any(set(key) == set(p) for p in skip_pairs):
            assert_close(got.epipoles[key], ref["epipoles"][key])
    for key in FUNDAMENTAL_KEYS:
        if key not in skip_pairs:
            assert_close(got.fundamentals[key], ref["fundamentals"][key])


def lapack_singular_values(P: np.ndarray) -> np.ndarray:
    """np.linalg.svd of the cameras P (..., 3, 4) conditioned by their powers of two."""
    _, e = np.frexp(np.max(np.abs(P), axis=(-2, -1), keepdims=True))
    return np.linalg.svd(np.ldexp(P, -e), compute_uv=False)


def straddling_rank_tol(rng: np.random.Generator, views: int, count: int):
    """``count`` camera sets (views, 3, 4) in which one camera, ``at``, has s3 / s1 within a
    factor 10 of camera.RANK_TOL: (P, at, LAPACK's singular values of that camera, whether
    LAPACK finds it of rank < 3). Both sides come up (the caller's test holds it)."""
    from app.geometry.camera import RANK_TOL
    from tests.geometry.scenes import with_values

    for n in range(count):
        P = rng.normal(size=(views, 3, 4))
        P[n % views] = with_values(rng, [1.0, rng.uniform(0.1, 1.0),
                                         RANK_TOL * 10.0 ** rng.uniform(-1, 1)])
        s = lapack_singular_values(P[n % views])
        yield P, n % views, s, bool(s[2] <= RANK_TOL * s[0])


def assert_lists_read_as_arrays(fn, bad, same) -> None:
    """fn(bad) (nested lists, maybe malformed) does what fn(np.asarray(bad, float)) does:
    raises the same exception type, or gives the same result (``same(a, b)`` asserts it)."""
    import pytest

    try:
        want = fn(np.asarray(bad, dtype=float))
    except Exception as exc:                                       # noqa: BLE001
        with pytest.raises(type(exc)):
            fn(bad)
        return
    same(fn(bad), want)
