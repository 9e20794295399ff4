"""The plain-Python path of one camera triple equals the array path (_three_views_small),
and steps aside for what it does not handle."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from app.geometry import three_views
from app.geometry.errors import DegenerateConfigurationError, RankDeficientCameraError
from app.geometry.trifocal import _three_views_scalar, trifocal_from_cameras
from tests.geometry.helpers import assert_lists_fail_as_arrays


def _close(a: Any, b: Any, rel: float = 1e-12) -> None:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    assert np.max(np.abs(a - b)) <= rel * max(1.0, float(np.max(np.abs(b))))


def _same(P: np.ndarray, view: int) -> None:
    got = _three_views_scalar(P.tolist(), view)
    assert got is not None
    want = trifocal_from_cameras(P, view)                     # an array: not the scalar path
    _close(got.tensor, want.tensor)
    assert got.views == want.views
    assert list(got.epipoles) == list(want.epipoles)
    assert list(got.fundamentals) == list(want.fundamentals)
    for key in want.epipoles:
        _close(got.epipoles[key], want.epipoles[key])
    for key in want.fundamentals:
        _close(got.fundamentals[key], want.fundamentals[key])
    _close(got.condition, want.condition)
    assert got.coincident.tolist() == np.asarray(want.coincident).tolist()
    assert bool(got.collinear) == bool(want.collinear)
    assert got.tensor.shape == (3, 3, 3) and got.condition.shape == (3,)


@pytest.mark.parametrize("view", [1, 2, 3])
def test_equals_the_array_path(view: int) -> None:
    rng = np.random.default_rng(view)
    for n in range(40):
        P = rng.normal(size=(3, 3, 4))
        if n % 4 == 1:
            P = P * 10.0 ** rng.integers(-120, 120, size=(3, 1, 1))
        if n % 4 == 2:
            P[:, 2, :3] = 0.0                                   # affine cameras
        _same(P, view)


def test_collinear_centres_are_seen() -> None:
    rng = np.random.default_rng(11)
    C = [np.r_[rng.normal(size=3), 1.0] for _ in range(2)]
    centres = [C[0], C[1], np.r_[0.3 * C[0][:3] + 0.7 * C[1][:3], 1.0]]
    P = []
    for c in centres:
        A = rng.normal(size=(3, 3))
        P.append(np.c_[A, -A @ c[:3]])
    P = np.array(P)
    _same(P, 1)
    r = three_views(P.tolist())
    assert [d["code"] for d in r.diagnostics.degeneracies] == ["collinear_centres"]


def test_errors_are_those_of_the_array_path() -> None:
    rng = np.random.default_rng(5)
    P = rng.normal(size=(3, 3, 4))
    same_centre = P.copy()
    same_centre[2] = rng.normal(size=(3, 3)) @ P[1]
    for cams in (same_centre.tolist(), same_centre):
        with pytest.raises(DegenerateConfigurationError) as err:
            three_views(cams)
        assert err.value.code == "coincident_centres" and "(2, 3)" in str(err.value)
    flat = P.copy()
    flat[1, 2] = flat[1, 0] - 2 * flat[1, 1]
    assert _three_views_scalar(flat.tolist(), 1) is None
    assert isinstance(assert_lists_fail_as_arrays(three_views, flat), RankDeficientCameraError)
    zero = P.copy()
    zero[2] = 0.0
    assert_lists_fail_as_arrays(three_views, zero)


@pytest.mark.parametrize("bad", [
    "x", [[[1.0] * 4] * 3] * 2, [[[1.0] * 4] * 3] * 4, [[[1.0] * 4] * 2] * 3,
    [[[1] * 4] * 3] * 3, [[[float("inf")] * 4] * 3] * 3, [[[1e308] * 4] * 3] * 3,
])
def test_anything_else_is_left_to_the_array_path(bad: Any) -> None:
    assert _three_views_scalar(bad, 1) is None


def test_the_tensor_of_the_scalar_path_transfers_lines() -> None:
    # eq. 21 on the scalar path's own tensor: l_i ~ (l_j^T T[n] l_k)_n for a line of space
    rng = np.random.default_rng(2)
    P = rng.normal(size=(3, 3, 4))
    T = three_views(P.tolist()).views.tensor
    X, Y = rng.normal(size=4), rng.normal(size=4)
    lines = [np.cross(Q @ X, Q @ Y) for Q in P]
    li = np.einsum("nuv,u,v->n", T, lines[1], lines[2])
    size = np.linalg.norm(li) * np.linalg.norm(lines[0])
    assert np.linalg.norm(np.cross(li, lines[0])) <= 1e-10 * size
