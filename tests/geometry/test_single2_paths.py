"""The single-item paths' validation, coincidence test and diagnostics against the general ones:
``as_conditioned`` against ``as_array`` then ``condition``, the coincidence test that
``_three_views_small`` runs only on collinear triples against ``pairs_coincide`` on every
triple, and the diagnostics read in plain Python against the array reductions."""

import numpy as np
import pytest

from app.geometry import InvalidInputError, lines_transfer, three_views, two_views
from app.geometry._arrays import as_array, validated_unit_pair
from app.geometry.camera import validate_cameras
from app.geometry.errors import GeometryError
from app.geometry.trifocal import trifocal_from_cameras, validate_vectors
from tests.geometry.helpers import compare_three
from tests.reference import careful_unit, reference_three_views, reference_two_views


def camera_at(rng, centre):
    """A random camera whose optical centre is (centre, 1)."""
    return rng.normal(size=(3, 3)) @ np.concatenate([np.eye(3), -centre[:, None]], axis=1)


@pytest.mark.parametrize("shape", [(), (6,)])
def test_coincidence_on_collinear_triples_only_as_before(rng, shape):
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


def test_single_item_diagnostics_are_the_reference_values(rng):
    for n in range(50):
        scale = 10.0 ** rng.uniform(-120, 120, size=(3, 1, 1))
        P = rng.normal(size=(3, 3, 4)) * scale
        given = P.tolist() if n % 2 else P
        cond = three_views(given).diagnostics.condition
        s = validate_cameras(as_array(P, (3, 3, 4), "c"), "c", with_singular_values=True)[1]
        want = {f"camera_{k + 1}": float(s[k, 0] / s[k, 2]) for k in range(3)}
        # the singular values from the closed forms where they are within 1e-13 of LAPACK's
        assert cond == pytest.approx(want, rel=1e-12, abs=0.0)
        assert all(type(v) is float for v in cond.values())
        ref = reference_two_views(P[:2])
        cond = two_views(P[:2].tolist() if n % 2 else P[:2]).diagnostics.condition
        want = {"camera_1": float(ref["condition"][0]), "camera_2": float(ref["condition"][1])}
        assert cond == pytest.approx(want, rel=1e-12, abs=0.0)
        assert all(type(v) is float for v in cond.values())


def test_validated_unit_pair_is_one_by_one_bit_for_bit(rng):
    for n in range(2000):
        batch = [(1,), (), (3,), (2, 2)][n % 4]
        exponents = rng.uniform(-160, 160, size=(2,) + batch + (1,))
        x = rng.normal(size=(2,) + batch + (3,)) * 10.0 ** exponents
        a, b = (x[0].tolist(), x[1].tolist()) if n % 3 else (x[0], x[1].tolist())
        got = validated_unit_pair(a, b, (3,))
        far = bool(np.all(np.abs(x) < 1e140)) and bool(
            np.all(np.sum(x * x, axis=-1) > 1e-280))
        assert (got is not None) == far
        if got is not None:
            np.testing.assert_array_equal(got[0], careful_unit(a, (3,), "a"))
            np.testing.assert_array_equal(got[1], careful_unit(b, (3,), "b"))


def test_validated_unit_pair_leaves_the_rest_to_one_by_one():
    line = [[1.0, 2.0, 3.0]]
    for a, b in ((line, [[1.0, 2.0, 3.0], [1.0, 0.0, 0.0]]), (line, [1.0, 2.0, 3.0]),
                 (line, [[0.0, 0.0, 0.0]]), (line, [[1.0, float("nan"), 0.0]]),
                 (line, [[1.0, "a", 0.0]]), (line, [[1.0, 2.0]]), ([], []),
                 (line, [[1e300, 0.0, 0.0]])):
        assert validated_unit_pair(a, b, (3,)) is None


@pytest.mark.parametrize("case", range(6))
def test_line_transfer_errors_as_before(case):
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


def test_not_trifocal_warning_as_before(rng):
    from app.geometry._arrays import norm, unit
    from app.geometry.decompose import epipoles_from_tensor
    from app.geometry.manifold import residual
    from app.geometry.transfer import _epipoles_and_warnings

    for shape in ((), (1,), (4,)):
        T = unit(rng.normal(size=shape + (3, 3, 3)), 3)
        e21, e31 = epipoles_from_tensor(T)
        worst = float(np.maximum.reduce(norm(residual(T, e21, e31), 3), axis=None))
        warnings = _epipoles_and_warnings(T)[2]
        assert len(warnings) == 1 and f"at least {worst:.3g} of it" in warnings[0]
        out = lines_transfer(T.reshape((-1, 3, 3, 3))[0], [[1.0, 2.0, 3.0]], [[3.0, 1.0, 2.0]])
        assert out.diagnostics.warnings and out.transfer.warnings == out.diagnostics.warnings


def test_single_triple_outputs_stay_c_contiguous(rng):
    # orjson writes C-contiguous arrays itself; anything else costs the router a fallback
    v = trifocal_from_cameras(rng.normal(size=(3, 3, 4)).tolist())
    for x in (v.tensor, *v.epipoles.values(), *v.fundamentals.values()):
        assert x.flags.c_contiguous and x.dtype == np.float64
    pair = two_views(rng.normal(size=(2, 3, 4)).tolist())
    for x in (pair.F, pair.e12, pair.e21):
        assert x.flags.c_contiguous and x.dtype == np.float64
