"""The plain-Python path of one camera pair equals camera_pairs, and steps aside for what it
does not handle."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from app.geometry import two_views
from app.geometry._arrays import as_array
from app.geometry.errors import (
    DegenerateConfigurationError,
    InvalidInputError,
    RankDeficientCameraError,
)
from app.geometry.two_view import camera_pair_scalar, camera_pairs
from tests.geometry.helpers import assert_lists_fail_as_arrays


def _pairs(seed: int, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = [rng.normal(size=(2, 3, 4)) for _ in range(n)]
    out += [rng.normal(size=(2, 3, 4)) * 10.0 ** rng.integers(-120, 120) for _ in range(n)]
    affine = rng.normal(size=(2, 3, 4))
    affine[:, 2, :3] = 0.0
    out.append(affine)
    return out


def _close(a: Any, b: Any, rel: float = 1e-12) -> None:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    assert np.max(np.abs(a - b)) <= rel * max(1.0, float(np.max(np.abs(b))))


@pytest.mark.parametrize("seed", range(4))
def test_equals_camera_pairs(seed: int) -> None:
    for P in _pairs(seed, 25):
        got = camera_pair_scalar(P.tolist())
        want = camera_pairs(as_array(P, (2, 3, 4), "cameras"))
        assert got is not None
        _close(got.F, want.F)
        _close(got.epipoles, want.epipoles)
        _close(got.singular, want.singular)
        assert bool(got.coincident) == bool(want.coincident)
        assert got.affine.tolist() == want.affine.tolist()


def test_the_route_result_is_the_array_paths() -> None:
    for P in _pairs(7, 10):
        a, b = two_views(P.tolist()), two_views(P)          # lists: scalar path; array: not
        _close(a.F, b.F)
        _close(a.e12, b.e12)
        _close(a.e21, b.e21)
        assert a.diagnostics.warnings == b.diagnostics.warnings
        for key in ("camera_1", "camera_2"):
            assert a.diagnostics.condition[key] == pytest.approx(b.diagnostics.condition[key],
                                                                 rel=1e-12)
    affine = _pairs(7, 0)[-1]
    assert two_views(affine.tolist()).diagnostics.warnings == two_views(affine).diagnostics.warnings
    assert two_views(affine.tolist()).diagnostics.warnings           # the affine case is seen


def test_an_identity_holds_on_the_scalar_path() -> None:
    rng = np.random.default_rng(3)
    P = rng.normal(size=(2, 3, 4))
    r = two_views(P.tolist())
    X = rng.normal(size=4)
    m1, m2 = P[0] @ X, P[1] @ X
    assert abs(m2 @ r.F @ m1) <= 1e-12 * np.linalg.norm(m1) * np.linalg.norm(m2)
    assert np.linalg.norm(r.F @ r.e12) <= 1e-12 and np.linalg.norm(r.F.T @ r.e21) <= 1e-12


@pytest.mark.parametrize("bad", [
    "not a list", [[[1.0] * 4] * 3], [[[1.0] * 4] * 3] * 3, [[[1.0] * 3] * 3] * 2,
    [[[1] * 4] * 3] * 2, [[[float("nan")] + [1.0] * 3] * 3] * 2, [[[True] * 4] * 3] * 2,
])
def test_anything_else_is_left_to_the_array_path(bad: Any) -> None:
    assert camera_pair_scalar(bad) is None


def test_errors_are_those_of_the_array_path() -> None:
    rng = np.random.default_rng(5)
    P = rng.normal(size=(2, 3, 4))
    coincident = P.copy()
    coincident[1] = rng.normal(size=(3, 3)) @ P[0]          # same centre
    for cams in (coincident.tolist(), coincident):
        with pytest.raises(DegenerateConfigurationError) as err:
            two_views(cams)
        assert err.value.code == "coincident_centres"
    flat = P.copy()
    flat[1, 2] = flat[1, 0] + flat[1, 1]                      # rank 2
    assert camera_pair_scalar(flat.tolist()) is None
    assert isinstance(assert_lists_fail_as_arrays(two_views, flat), RankDeficientCameraError)
    zero = P.copy()
    zero[0] = 0.0
    assert_lists_fail_as_arrays(two_views, zero)
    with pytest.raises(InvalidInputError):
        two_views([[[float("inf")] * 4] * 3] * 2)
