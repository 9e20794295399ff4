"""The entry points of app/geometry/operations.py on one request's item and on batches:
three_views and two_views against the plain formulas of tests/reference.py (values,
diagnostics, coincidence, refusals), lines_transfer's values, cases and errors, and the
validation of vectors and tensors (validate_vectors, validate_tensor, points_transfer's
one-pass pair) against the careful path."""

import numpy as np
import pytest

from app.geometry import (
    DegenerateConfigurationError,
    InvalidInputError,
    RankDeficientCameraError,
    ZeroVectorError,
    lines_transfer,
    points_transfer,
    three_views,
    two_views,
)
from app.geometry.camera import (
    optical_centre,
    project_line,
    validate_cameras,
)
from app.geometry.errors import GeometryError
from app.geometry.lines import join
from app.geometry.transfer import transfer_points
from app.geometry.trifocal import (
    bilinear,
    trifocal_from_cameras,
    validate_tensor,
    validate_vectors,
)
from tests.geometry.helpers import assert_close, compare_three
from tests.geometry.scenes import collinear_cameras
from tests.reference import careful_unit, reference_three_views, reference_two_views

SHAPES = [(), (1,), (5,), (2, 3)]


def scaled_cameras(rng, shape, views=3):
    P = rng.normal(size=shape + (views, 3, 4))
    return P * 10.0 ** rng.uniform(-120, 120, size=shape + (views, 1, 1))


def camera_at(rng, centre):
    """A random camera whose optical centre is (centre, 1)."""
    return rng.normal(size=(3, 3)) @ np.concatenate([np.eye(3), -centre[:, None]], axis=1)


class TestThreeViews:
    def test_three_views_diagnostics_as_before(self, rng):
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

    @pytest.mark.parametrize("shape", [(), (6,)])
    def test_coincidence_on_collinear_triples_only_as_before(self, rng, shape):
        # pairs of centres apart by 1e-13 .. 1e-7 relative: both sides of COINCIDENT_TOL
        for _ in range(30):
            items = []
            for _ in range(int(np.prod(shape))):
                c = rng.normal(size=(3, 3))
                gap = 10.0 ** rng.uniform(-13, -7)
                c[2] = c[1] + gap * rng.normal(size=3)
                if rng.uniform() < 0.3:
                    c[0] = c[1] + (1.0 + rng.uniform()) * (c[2] - c[1]) / gap   # collinear
                items.append(np.stack([camera_at(rng, x) for x in c]))
            P = np.array(items).reshape(shape + (3, 3, 4))
            P = P * 10.0 ** rng.uniform(-120, 120, size=shape + (3, 1, 1))
            got, ref = trifocal_from_cameras(P), reference_three_views(P)
            np.testing.assert_array_equal(got.coincident, ref["coincident"])
            np.testing.assert_array_equal(got.collinear, ref["collinear"])
            assert np.all(got.collinear[..., None] | ~got.coincident)
            compare_three(got, ref, skip_pairs=("23",))

    def test_single_item_diagnostics_are_the_reference_values(self, rng):
        for n in range(50):
            scale = 10.0 ** rng.uniform(-120, 120, size=(3, 1, 1))
            P = rng.normal(size=(3, 3, 4)) * scale
            given = P.tolist() if n % 2 else P
            cond = three_views(given).diagnostics.condition
            s = validate_cameras(P, "c", with_singular_values=True)[1]
            want = {f"camera_{k + 1}": float(s[k, 0] / s[k, 2]) for k in range(3)}
            # the singular values from the closed forms where they are within 1e-13 of LAPACK's
            assert cond == pytest.approx(want, rel=1e-12, abs=0.0)
            assert all(type(v) is float for v in cond.values())
            ref = reference_two_views(P[:2])
            cond = two_views(P[:2].tolist() if n % 2 else P[:2]).diagnostics.condition
            want = {"camera_1": float(ref["condition"][0]), "camera_2": float(ref["condition"][1])}
            assert cond == pytest.approx(want, rel=1e-12, abs=0.0)
            assert all(type(v) is float for v in cond.values())

    def test_single_triple_outputs_stay_c_contiguous(self, rng):
        # orjson writes C-contiguous arrays itself; anything else costs the router a fallback
        v = trifocal_from_cameras(rng.normal(size=(3, 3, 4)).tolist())
        for x in (v.tensor, *v.epipoles.values(), *v.fundamentals.values()):
            assert x.flags.c_contiguous and x.dtype == np.float64
        pair = two_views(rng.normal(size=(2, 3, 4)).tolist())
        for x in (pair.F, pair.e12, pair.e21):
            assert x.flags.c_contiguous and x.dtype == np.float64


class TestTwoViews:
    def test_two_views_equal_the_previous_code(self, rng):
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

    def test_two_views_refuse_what_they_refused(self, rng):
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


class TestLinesTransfer:
    def test_one_line_transfer_as_before(self, rng):
        P = rng.normal(size=(3, 3, 4))
        T = trifocal_from_cameras(P).tensor
        L = join(*rng.normal(size=(2, 12, 4)))
        lj, lk = project_line(P[1], L), project_line(P[2], L)
        for n in range(12):
            out = lines_transfer(T.tolist(), lj[n:n + 1].tolist(), lk[n:n + 1].tolist())
            li = bilinear(careful_unit(T, (3, 3, 3), "t"), careful_unit(lj[n:n + 1], (3,), "l"),
                          careful_unit(lk[n:n + 1], (3,), "l"))
            size = np.sqrt(np.sum(li * li, axis=-1))
            # nested floats take the lanes formula on floats (transfer_lines_scalar): the same
            # sums in another order, so equal to rounding
            np.testing.assert_allclose(out.transfer.values, li / size[:, None], rtol=0,
                                       atol=4 * np.finfo(float).eps)
            np.testing.assert_allclose(out.transfer.conditioning, size, rtol=1e-14)
            d = out.diagnostics.as_dict()
            assert d["condition"]["min_relative_size"] == pytest.approx(float(size[0]), rel=1e-14)
            assert d["degeneracies"] == [] and d["warnings"] == []
            # lines given as arrays take the same lanes formula on arrays, whose sums are one
            # matrix product: equal to rounding
            arrays = lines_transfer(T, lj[n:n + 1], lk[n:n + 1])
            np.testing.assert_allclose(arrays.transfer.values, out.transfer.values, rtol=0,
                                       atol=4 * np.finfo(float).eps)
            np.testing.assert_allclose(arrays.transfer.conditioning, out.transfer.conditioning,
                                       rtol=1e-14)

    def test_one_degenerate_line_transfer_as_before(self, rng):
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

    @pytest.mark.parametrize("case", range(6))
    def test_line_transfer_errors_as_before(self, case):
        T = np.arange(27.0).reshape((3, 3, 3)) + 1.0
        good = [[1.0, 2.0, 3.0]]
        a, b = [(good, [[1.0, 2.0, 3.0], [0.0, 1.0, 0.0]]), ([[0.0, 0.0, 0.0]], good),
                (good, [[np.inf, 0.0, 0.0]]), (good, [[1.0, 2.0]]), ([[1.0, "x", 0.0]], good),
                (good, [[0.0, 0.0, 0.0]])][case]
        with pytest.raises(GeometryError) as new:
            lines_transfer(T, a, b)
        with pytest.raises(GeometryError) as old:
            x, y = validate_vectors(a, "lines_j"), validate_vectors(b, "lines_k")
            if x.shape != y.shape:
                raise InvalidInputError(f"lines_j and lines_k must have the same number of items "
                                        f"({x.shape[0]} != {y.shape[0]})", field="lines_k")
        assert type(new.value) is type(old.value)
        assert str(new.value) == str(old.value)
        assert new.value.field == old.value.field and new.value.index == old.value.index

    def test_not_trifocal_warning_as_before(self, rng):
        from app.geometry.decompose import epipoles_from_tensor
        from app.geometry.manifold import residual
        from tests.reference import norm, unit

        for shape in ((), (1,), (4,)):
            T = unit(rng.normal(size=shape + (3, 3, 3)), 3)
            e21, e31 = epipoles_from_tensor(T)
            worst = float(np.max(norm(residual(T, e21, e31), 3)))
            out = lines_transfer(T, np.ones(shape + (3,)), np.ones(shape + (3,)))
            assert len(out.diagnostics.warnings) == 1
            assert f"at least {worst:.3g} of it" in out.diagnostics.warnings[0]
            one = lines_transfer(T.reshape((-1, 3, 3, 3))[0], [[1.0, 2.0, 3.0]], [[3.0, 1.0, 2.0]])
            assert one.diagnostics.warnings and one.transfer.warnings == one.diagnostics.warnings


class TestValidateVectors:
    def test_few_vectors_are_the_careful_path_bit_for_bit(self, rng):
        for n in range(2000):
            batch = [(), (1,), (2,), (7,)][n % 4]
            exponents = rng.uniform(-130, 130, size=batch + (1,))
            x = rng.normal(size=batch + (3,)) * 10.0 ** exponents
            if n % 5 == 0:
                x = x.tolist()
            np.testing.assert_array_equal(validate_vectors(x, "x"), careful_unit(x, (3,), "x"))

    def test_extreme_scales_and_bad_input(self, rng):
        for value in (1e200, 1e-200, 1e-300, 1e300):
            x = rng.normal(size=(2, 3)) * value
            np.testing.assert_array_equal(validate_vectors(x, "v"), careful_unit(x, (3,), "v"))
        x = rng.normal(size=(3, 3))
        x[1] = 0.0
        with pytest.raises(ZeroVectorError, match=r"v\[1\] is zero"):
            validate_vectors(x, "v")
        x[1] = [1.0, np.nan, 0.0]
        with pytest.raises(InvalidInputError, match=r"v\[1\] has a non-finite entry"):
            validate_vectors(x, "v")
        with pytest.raises(InvalidInputError, match="shape"):
            validate_vectors([[1.0, 2.0]], "v")
        with pytest.raises(InvalidInputError, match="array of numbers"):
            validate_vectors([[1.0, "a", 2.0]], "v")
        assert validate_vectors(np.zeros((0, 3)), "v").shape == (0, 3)


class TestValidateTensor:
    def test_few_tensors_are_the_careful_path_bit_for_bit(self, rng):
        for n in range(1000):
            batch = [(), (1,), (2,), (7,)][n % 4]
            exponents = rng.uniform(-130, 130, size=batch + (1, 1, 1))
            x = rng.normal(size=batch + (3, 3, 3)) * 10.0 ** exponents
            want = careful_unit(x, (3, 3, 3), "t")
            np.testing.assert_array_equal(validate_tensor(x), want)
            if n % 5 == 0:      # nested floats: one tensor on floats, to rounding
                np.testing.assert_allclose(validate_tensor(x.tolist()), want, rtol=0,
                                           atol=4e-16)

    def test_extreme_scales_and_bad_input(self, rng):
        for value in (1e200, 1e-200, 1e-300, 1e300):
            x = rng.normal(size=(2, 3, 3, 3)) * value
            np.testing.assert_array_equal(validate_tensor(x), careful_unit(x, (3, 3, 3), "t"))
        x = rng.normal(size=(2, 3, 3, 3))
        x[1] = 0.0
        with pytest.raises(ZeroVectorError, match=r"tensor\[1\] is zero"):
            validate_tensor(x)
        with pytest.raises(InvalidInputError, match="shape"):
            validate_tensor(np.ones((3, 3)))


class TestPointsTransfer:
    """Its two batches of points, validated in one pass where they are plain and not extreme,
    give what validating each by the careful path gives, bit for bit."""

    def test_the_pair_is_one_by_one_bit_for_bit(self, rng):
        T = trifocal_from_cameras(rng.normal(size=(3, 3, 4))).tensor
        for n in range(600):
            batch = [(1,), (), (3,), (2, 2)][n % 4]
            exponents = rng.uniform(-160, 160, size=(2,) + batch + (1,))
            x = rng.normal(size=(2,) + batch + (3,)) * 10.0 ** exponents
            a, b = (x[0].tolist(), x[1].tolist()) if n % 3 else (x[0], x[1].tolist())
            got = points_transfer(T, a, b).transfer
            want = transfer_points(validate_tensor(T), careful_unit(a, (3,), "a"),
                                   careful_unit(b, (3,), "b"))
            np.testing.assert_array_equal(got.values, want.values)
            np.testing.assert_array_equal(got.defined, want.defined)

    def test_what_the_pair_leaves_is_validated_one_by_one(self, rng):
        T = trifocal_from_cameras(rng.normal(size=(3, 3, 4))).tensor
        point = [[1.0, 2.0, 3.0]]
        with pytest.raises(InvalidInputError, match="same number of items"):
            points_transfer(T, point, [[1.0, 2.0, 3.0], [1.0, 0.0, 0.0]])
        with pytest.raises(InvalidInputError, match="same number of items"):
            points_transfer(T, point, [1.0, 2.0, 3.0])
        with pytest.raises(ZeroVectorError, match=r"points_j\[0\] is zero"):
            points_transfer(T, point, [[0.0, 0.0, 0.0]])
        with pytest.raises(InvalidInputError, match="non-finite"):
            points_transfer(T, point, [[1.0, float("nan"), 0.0]])
        with pytest.raises(InvalidInputError, match="array of numbers"):
            points_transfer(T, point, [[1.0, "a", 0.0]])
        with pytest.raises(InvalidInputError, match="shape"):
            points_transfer(T, point, [[1.0, 2.0]])
        with pytest.raises(InvalidInputError, match=r"points_i must have shape"):
            points_transfer(T, [], [])
        far = points_transfer(T, point, [[1e300, 0.0, 0.0]]).transfer
        near = points_transfer(T, point, [[1.0, 0.0, 0.0]]).transfer
        np.testing.assert_array_equal(far.values, near.values)
