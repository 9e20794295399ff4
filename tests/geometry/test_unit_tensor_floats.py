"""One tensor given as nested floats is validated and normalised in plain Python, equal to the
array path to the last bit or so, and anything else is left to that path and its errors."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from app.geometry._arrays import unit_tensor_of_floats, validated_unit
from app.geometry.errors import InvalidInputError, ZeroVectorError
from app.geometry.trifocal import validate_tensor


def test_equals_the_array_path() -> None:
    rng = np.random.default_rng(4)
    for n in range(300):
        T = rng.normal(size=(3, 3, 3)) * 10.0 ** rng.integers(-120, 120)
        if n % 5 == 0:
            T[rng.integers(0, 3)] = 0.0                     # a zero slice is still a tensor
        got = unit_tensor_of_floats(T.tolist())
        want = validated_unit(T, (3, 3, 3), "tensor")       # an array: the numpy path
        assert got is not None and got.shape == (3, 3, 3) and got.dtype == np.float64
        np.testing.assert_allclose(got, want, rtol=0, atol=4e-16)
        assert abs(np.linalg.norm(got) - 1.0) <= 4e-16


@pytest.mark.parametrize("bad", [
    "x", [[[1.0] * 3] * 3] * 2, [[[1.0] * 3] * 2] * 3, [[[1.0] * 2] * 3] * 3,
    [[[1] * 3] * 3] * 3, [[[True] * 3] * 3] * 3, [[[float("nan")] * 3] * 3] * 3,
    [[[float("inf")] + [1.0] * 2] * 3] * 3, [[[1e200] * 3] * 3] * 3,
    [[[1e-150] * 3] * 3] * 3, [[[0.0] * 3] * 3] * 3, [[[[1.0] * 3] * 3] * 3],
])
def test_anything_else_is_left_to_the_array_path(bad: Any) -> None:
    assert unit_tensor_of_floats(bad) is None


def test_the_errors_are_the_array_paths() -> None:
    with pytest.raises(ZeroVectorError):
        validate_tensor([[[0.0] * 3] * 3] * 3)
    with pytest.raises(InvalidInputError) as err:
        validate_tensor([[[float("nan")] * 3] * 3] * 3)
    assert "non-finite" in str(err.value)
    tiny = np.full((3, 3, 3), 1e-200)
    np.testing.assert_allclose(validate_tensor(tiny.tolist()), np.full((3, 3, 3), 27 ** -0.5),
                               rtol=1e-15)
