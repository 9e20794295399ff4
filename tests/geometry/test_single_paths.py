"""The paths made for one request's item (a camera triple, a camera pair, one tensor and line)
against the code they replaced, on seeded random configurations and the degenerate ones.

The references are in tests/reference.py (the previous trailing-axis implementations:
``trifocal_from_cameras`` and ``two_views`` composed from the public definitions, and the
careful path of ``validated_unit``).
"""

import numpy as np
import pytest

from app.geometry import (
    DegenerateConfigurationError,
    InvalidInputError,
    RankDeficientCameraError,
    ZeroVectorError,
    lines_transfer,
    three_views,
    two_views,
)
from app.geometry._arrays import validated_unit
from app.geometry.camera import (
    centre_index,
    optical_centre,
    project_line,
    validate_cameras,
)
from app.geometry.lines import PLUCKER_PAIRS, join, meet, minor_index, minors_at
from app.geometry.trifocal import (
    bilinear,
    trifocal_from_cameras,
)
from tests.geometry.helpers import assert_close
from tests.geometry.scenes import collinear_cameras
from tests.reference import careful_unit, reference_three_views, reference_two_views

SHAPES = [(), (1,), (5,), (2, 3)]


# --- the previous implementations -------------------------------------------------------------

def scaled_cameras(rng, shape, views=3):
    P = rng.normal(size=shape + (views, 3, 4))
    return P * 10.0 ** rng.uniform(-120, 120, size=shape + (views, 1, 1))


# --- three views ------------------------------------------------------------------------------

def test_three_views_diagnostics_as_before(rng):
    P = collinear_cameras(rng)
    P[1] *= 1e-90
    r = three_views(P)
    ref = reference_three_views(P)
    assert list(r.diagnostics.condition) == ["camera_1", "camera_2", "camera_3"]
    for n in range(3):
        value = r.diagnostics.condition[f"camera_{n + 1}"]
        assert type(value) is float
        assert value == pytest.approx(float(ref["condition"][n]), rel=1e-12)
    assert [d["code"] for d in r.diagnostics.degeneracies] == ["collinear_centres"]
    Q = rng.normal(size=(4, 3, 3, 4))
    worst = reference_three_views(Q)["condition"].max(axis=0)
    assert three_views(Q).diagnostics.condition == pytest.approx(
        {f"camera_{n + 1}": float(worst[n]) for n in range(3)}, rel=1e-12)
    with pytest.raises(ValueError):
        three_views(np.zeros((0, 3, 3, 4)))              # no item: no worst condition number


# --- two views --------------------------------------------------------------------------------

def test_two_views_equal_the_previous_code(rng):
    for n in range(200):
        P = rng.normal(size=(2, 3, 4))
        if n % 4 == 0:
            P[:, 2] = [0.0, 0.0, 0.0, 1.0]                  # affine: Prop. 15
        P = P * 10.0 ** rng.uniform(-120, 120, size=(2, 1, 1))
        got, ref = two_views(P), reference_two_views(P)
        assert_close(got.F, ref["F"])
        assert_close(got.e12, ref["e12"])
        assert_close(got.e21, ref["e21"])
        assert got.diagnostics.condition == pytest.approx(
            {"camera_1": float(ref["condition"][0]), "camera_2": float(ref["condition"][1])},
            rel=1e-12)
        affine = bool(np.all(ref["affine"]))
        assert bool(got.diagnostics.warnings) == affine == (n % 4 == 0)


def test_two_views_refuse_what_they_refused(rng):
    P1 = rng.normal(size=(3, 4))
    P = np.stack([P1, rng.normal(size=(3, 3)) @ P1])
    assert bool(reference_two_views(P)["coincident"])
    with pytest.raises(DegenerateConfigurationError, match="coincide") as info:
        two_views(P)
    assert info.value.code == "coincident_centres"
    bad = rng.normal(size=(2, 3, 4))
    bad[1, 2] = bad[1, 0] + bad[1, 1]
    with pytest.raises(RankDeficientCameraError) as new:
        two_views(bad)
    with pytest.raises(RankDeficientCameraError) as old:
        validate_cameras(bad, "cameras")
    assert str(new.value) == str(old.value) and new.value.index == (1,)
    bad[1, 2, 0] = np.inf
    with pytest.raises(InvalidInputError, match=r"^cameras has a non-finite entry"):
        two_views(bad)


# --- the pieces -------------------------------------------------------------------------------

def test_minor_index_gives_join_and_meet(rng):
    flat = rng.normal(size=(5, 8))
    for kind, op in (("join", join), ("meet", meet)):
        index = np.array(minor_index(0, 4, kind)).T
        np.testing.assert_array_equal(minors_at(flat, index), op(flat[:, :4], flat[:, 4:]))
    assert len(PLUCKER_PAIRS) == 6


def test_centre_index_gives_the_optical_centre(rng):
    P = rng.normal(size=(7, 3, 4)) * 10.0 ** rng.uniform(-100, 100, size=(7, 1, 1))
    S = minors_at(P.reshape((7, 12)), np.array(centre_index(0, 4)).T).reshape((7, 4, 4))
    C = (P[:, 2:, :] @ S)[:, 0]
    ref = optical_centre(P)
    for c, r in zip(C, ref, strict=True):
        np.testing.assert_allclose(c, r, rtol=1e-12, atol=1e-13 * np.abs(r).max())
    assert np.array_equal(np.diagonal(S, axis1=1, axis2=2), np.zeros((7, 4)))


def test_validated_unit_direct_is_the_careful_path_bit_for_bit(rng):
    for n in range(3000):
        core = [(3,), (3, 3, 3), (4,)][n % 3]
        batch = [(), (1,), (2,), (7,)][n % 4]
        exponents = rng.uniform(-130, 130, size=batch + (1,) * len(core))
        x = rng.normal(size=batch + core) * 10.0 ** exponents
        if n % 5 == 0:
            x = x.tolist()
        np.testing.assert_array_equal(validated_unit(x, core, "x"), careful_unit(x, core, "x"))


def test_validated_unit_direct_leaves_the_rest_to_the_careful_path(rng):
    for value in (1e200, 1e-200, 1e-300, 1e300):
        x = rng.normal(size=(2, 3)) * value
        np.testing.assert_array_equal(validated_unit(x, (3,), "v"), careful_unit(x, (3,), "v"))
    x = rng.normal(size=(3, 3))
    x[1] = 0.0
    with pytest.raises(ZeroVectorError, match=r"v\[1\] is zero"):
        validated_unit(x, (3,), "v")
    x[1] = [1.0, np.nan, 0.0]
    with pytest.raises(InvalidInputError, match=r"v\[1\] has a non-finite entry"):
        validated_unit(x, (3,), "v")
    with pytest.raises(InvalidInputError, match="shape"):
        validated_unit([[1.0, 2.0]], (3,), "v")
    with pytest.raises(InvalidInputError, match="array of numbers"):
        validated_unit([[1.0, "a", 2.0]], (3,), "v")
    assert validated_unit(np.zeros((0, 3)), (3,), "v").shape == (0, 3)


def test_one_line_transfer_as_before(rng):
    P = rng.normal(size=(3, 3, 4))
    T = trifocal_from_cameras(P).tensor
    L = join(*rng.normal(size=(2, 12, 4)))
    lj, lk = project_line(P[1], L), project_line(P[2], L)
    for n in range(12):
        out = lines_transfer(T.tolist(), lj[n:n + 1].tolist(), lk[n:n + 1].tolist())
        li = bilinear(careful_unit(T, (3, 3, 3), "t"), careful_unit(lj[n:n + 1], (3,), "l"),
                      careful_unit(lk[n:n + 1], (3,), "l"))
        size = np.sqrt(np.sum(li * li, axis=-1))
        # nested floats take the plain-Python path (transfer_lines_scalar): the same sums in
        # another order, so equal to rounding
        np.testing.assert_allclose(out.transfer.values, li / size[:, None], rtol=0,
                                   atol=4 * np.finfo(float).eps)
        np.testing.assert_allclose(out.transfer.conditioning, size, rtol=1e-14)
        d = out.diagnostics.as_dict()
        assert d["condition"]["min_relative_size"] == pytest.approx(float(size[0]), rel=1e-14)
        assert d["degeneracies"] == [] and d["warnings"] == []
        arrays = lines_transfer(T, lj[n:n + 1], lk[n:n + 1])      # the array path, as before
        np.testing.assert_array_equal(arrays.transfer.values, li / size[:, None])
        np.testing.assert_array_equal(arrays.transfer.conditioning, size)


def test_one_degenerate_line_transfer_as_before(rng):
    P = rng.normal(size=(3, 3, 4))
    C = optical_centre(P)
    T = trifocal_from_cameras(P).tensor
    through_c1 = join(C[0], rng.normal(size=4))                   # Theorem 1.1a
    plane_23 = join(C[1] + C[2], C[1] - 2 * C[2] + rng.normal(size=4))   # Theorem 1.1b
    for L, code in ((through_c1, "epipolar_lines_of_view_i"),
                    (plane_23, "corresponding_epipolar_lines")):
        out = lines_transfer(T, project_line(P[1], L)[None], project_line(P[2], L)[None])
        assert out.transfer.degeneracies() == [code]
        np.testing.assert_array_equal(out.transfer.values, np.zeros((1, 3)))
        assert not out.transfer.defined.any()
        assert [d["code"] for d in out.diagnostics.degeneracies] == [code]
        assert out.diagnostics.degeneracies[0]["detail"] == "1 line transfer(s) undefined"

