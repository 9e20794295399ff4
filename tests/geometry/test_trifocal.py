"""Three cameras (section 5): eq. 22 in the orders of docs/conventions.md, Hartley's form, transfer
(eq. 21), point transfer, trilinearities, epipolar transfer, and the degenerate cases by name;
``trifocal_from_cameras`` against the plain formulas of tests/reference.py, its condition
numbers and collinearity against LAPACK and exact arithmetic, a batch against a loop."""

from decimal import Decimal, localcontext
from fractions import Fraction
from typing import Any

import numpy as np
import pytest

from app.geometry import (
    DegenerateConfigurationError,
    InvalidInputError,
    RankDeficientCameraError,
    lines_transfer,
    points_epipolar_transfer,
    points_transfer,
    three_views,
)
from app.geometry.camera import RANK_TOL, optical_centre, project_line, project_points
from app.geometry.errors import ZeroVectorError
from app.geometry.lines import join
from app.geometry.trifocal import (
    COLLINEAR_TOL,
    VIEW_ORDERS,
    canonical_tensor,
    tensor_from_cameras,
    trifocal_from_cameras,
    validate_tensor,
)
from tests.geometry.helpers import (
    assert_lists_fail_as_arrays,
    assert_lists_read_as_arrays,
    assert_proportional,
    compare_three,
    det4_tensor,
    lapack_singular_values,
    proportional_error,
    straddling_rank_tol,
)
from tests.geometry.scenes import (
    CAMERA_KINDS,
    centres_off_a_line,
    collinear_cameras,
    krt,
    with_values,
)
from tests.reference import careful_unit, reference_three_views, trilinearities


def test_eq22_equals_brute_force_determinants(rng):
    P = rng.normal(size=(3, 3, 4))
    np.testing.assert_allclose(tensor_from_cameras(P[0], P[1], P[2]), det4_tensor(*P),
                               rtol=1e-10, atol=1e-12)


def test_hartley_zisserman_convention(rng):
    """T_i^{qr} = (-1)^(i+1) det[~a^i; b^q; c^r] (H&Z eq. 15.9, 1-based i)."""
    A, B, C = rng.normal(size=(3, 3, 4))
    T = np.empty((3, 3, 3))
    for i in range(3):
        rest = [r for r in range(3) if r != i]
        for q in range(3):
            for r in range(3):
                T[i, q, r] = (-1) ** i * np.linalg.det(np.stack([A[rest[0]], A[rest[1]], B[q],
                                                                 C[r]]))
    np.testing.assert_allclose(tensor_from_cameras(A, B, C), T, rtol=1e-10, atol=1e-12)


def test_hartley_form_is_eq22_for_canonical_cameras(rng):
    X, Y = rng.normal(size=(2, 3, 3))
    e21, e31 = rng.normal(size=(2, 3))
    P1 = np.eye(3, 4)
    P2 = np.concatenate([X, e21[:, None]], 1)
    P3 = np.concatenate([Y, e31[:, None]], 1)
    np.testing.assert_allclose(tensor_from_cameras(P1, P2, P3), canonical_tensor(X, e21, Y, e31),
                               rtol=1e-10, atol=1e-12)


def test_line_transfer_gives_the_image_of_the_space_line(rng):
    P = rng.normal(size=(3, 3, 4))
    L = join(*rng.normal(size=(2, 40, 4)))
    l1, l2, l3 = (project_line(P[n], L) for n in range(3))
    T = trifocal_from_cameras(P).tensor
    out = lines_transfer(T, l2, l3)
    assert_proportional(out.transfer.values, l1)
    assert all(c is None for c in out.transfer.degeneracies())
    # a line of view 1 that is not the image gives a clearly different answer
    assert np.min(proportional_error(out.transfer.values, np.roll(l1, 1, axis=0))) > 1e-3


@pytest.mark.parametrize("view", [1, 2, 3])
def test_view_orders_transfer_into_their_view(rng, view):
    P = rng.normal(size=(3, 3, 4))
    r = three_views(P, view)
    i, j, k = (v - 1 for v in r.views.views)
    assert (i, j, k) == {1: (0, 1, 2), 2: (1, 2, 0), 3: (2, 0, 1)}[view]
    L = join(*rng.normal(size=(2, 10, 4)))
    li = lines_transfer(r.views.tensor, project_line(P[j], L), project_line(P[k], L))
    assert_proportional(li.transfer.values, project_line(P[i], L))


def test_swapping_j_and_k_transposes_and_negates(rng):
    P = rng.normal(size=(3, 3, 4))
    T = tensor_from_cameras(P[0], P[1], P[2])
    Ts = tensor_from_cameras(P[0], P[2], P[1])
    np.testing.assert_allclose(Ts, -np.swapaxes(T, -1, -2), rtol=1e-10, atol=1e-12)


def test_epipoles_and_fundamentals_of_the_triple(rng):
    P = rng.normal(size=(3, 3, 4))
    r = three_views(P).views
    C = optical_centre(P)
    for key, e in r.epipoles.items():
        a, b = int(key[0]) - 1, int(key[1]) - 1
        assert_proportional(e, project_points(P[a], C[b]))
    M = rng.normal(size=(5, 4))
    for key, F in r.fundamentals.items():
        a, b = int(key[0]) - 1, int(key[1]) - 1
        res = np.einsum("ni,ij,nj->n", project_points(P[b], M), F, project_points(P[a], M))
        assert np.max(np.abs(res)) < 1e-10


def test_point_transfer_and_trilinearities(rng):
    P = rng.normal(size=(3, 3, 4))
    M = rng.normal(size=(40, 4))
    m1, m2, m3 = (project_points(P[n], M) for n in range(3))
    T = trifocal_from_cameras(P).tensor
    out = points_transfer(T, m1, m2)
    assert_proportional(out.transfer.values, m3)
    tri = trilinearities(T, m1 / np.linalg.norm(m1, axis=1)[:, None],
                         m2 / np.linalg.norm(m2, axis=1)[:, None],
                         m3 / np.linalg.norm(m3, axis=1)[:, None])
    assert np.max(np.abs(tri)) < 1e-12
    wrong = trilinearities(T, m1, m2, np.roll(m3, 1, axis=0))
    assert np.min(np.max(np.abs(wrong), axis=(1, 2))) > 1e-6


def test_epipolar_transfer_gives_the_third_image(rng):
    P = rng.normal(size=(3, 3, 4))
    M = rng.normal(size=(40, 4))
    m1, m2, m3 = (project_points(P[n], M) for n in range(3))
    out = points_epipolar_transfer(P, m1, m2)
    assert_proportional(out.transfer.values, m3, tol=1e-8)
    assert not out.diagnostics.degeneracies


def test_points_on_the_trifocal_plane_fail_epipolar_transfer_by_name(rng):
    P = rng.normal(size=(3, 3, 4))
    C = optical_centre(P)
    M = np.stack([C[0] + 2 * C[1] - C[2], 3 * C[0] - C[1] + 0.5 * C[2]])   # on the plane
    M = np.concatenate([M, rng.normal(size=(1, 4))])                     # and one that is not
    m1, m2 = project_points(P[0], M), project_points(P[1], M)
    out = points_epipolar_transfer(P, m1, m2)
    assert out.transfer.degeneracies() == ["trifocal_plane", "trifocal_plane", None]
    assert out.diagnostics.degeneracies[0]["code"] == "trifocal_plane"
    # the tensor still transfers such points (section 5.1: the reason to have it)
    T = trifocal_from_cameras(P).tensor
    pt = points_transfer(T, m1, m2)
    assert pt.transfer.degeneracies() == [None, None, None]
    assert_proportional(pt.transfer.values, project_points(P[2], M))


def test_collinear_centres_the_tensor_is_trifocal_epipolar_transfer_always_fails(rng):
    from app.geometry import check_tensors
    P = collinear_cameras(rng)
    r = three_views(P)
    assert [d["code"] for d in r.diagnostics.degeneracies] == ["collinear_centres"]
    check = check_tensors(r.views.tensor)
    assert bool(check.is_trifocal)
    M = rng.normal(size=(5, 4))
    out = points_epipolar_transfer(P, project_points(P[0], M), project_points(P[1], M))
    assert out.transfer.degeneracies() == ["collinear_centres"] * 5
    # the tensor still transfers lines between the views
    L = join(*rng.normal(size=(2, 5, 4)))
    lt = lines_transfer(r.views.tensor, project_line(P[1], L), project_line(P[2], L))
    assert_proportional(lt.transfer.values, project_line(P[0], L), tol=1e-8)


def test_coincident_centres_are_refused_by_name(rng):
    P = rng.normal(size=(3, 3, 4))
    P[2] = rng.normal(size=(3, 3)) @ P[1]
    with pytest.raises(DegenerateConfigurationError, match=r"\(2, 3\)") as info:
        three_views(P)
    assert info.value.code == "coincident_centres"


def test_theorem1_corresponding_epipolar_lines(rng):
    P = rng.normal(size=(3, 3, 4))
    C = optical_centre(P)
    # a line of an epipolar plane of the pair (2, 3), the plane (C2, C3, X), through neither
    # centre: its images l2, l3 are corresponding epipolar lines
    X = rng.normal(size=4)
    L = join(C[1] + C[2], C[1] - 2 * C[2] + X)
    l2, l3 = project_line(P[1], L), project_line(P[2], L)
    T = trifocal_from_cameras(P).tensor
    out = lines_transfer(T, l2, l3)
    assert out.transfer.degeneracies() == ["corresponding_epipolar_lines"]


def test_theorem1_epipolar_lines_of_view_i(rng):
    P = rng.normal(size=(3, 3, 4))
    C = optical_centre(P)
    L = join(C[0], rng.normal(size=4))             # a line through C1: an optical ray of view 1
    l2, l3 = project_line(P[1], L), project_line(P[2], L)
    T = trifocal_from_cameras(P).tensor
    out = lines_transfer(T, l2, l3)
    assert out.transfer.degeneracies() == ["epipolar_lines_of_view_i"]
    assert out.diagnostics.degeneracies[0]["code"] == "epipolar_lines_of_view_i"


def test_point_transfer_from_an_epipole_is_undefined(rng):
    P = rng.normal(size=(3, 3, 4))
    C = optical_centre(P)
    e12 = project_points(P[0], C[1])               # the image of C2 in view 1
    m2 = rng.normal(size=3)
    T = trifocal_from_cameras(P).tensor
    out = points_transfer(T, e12[None], m2[None])
    assert out.transfer.degeneracies() == ["point_on_epipolar_line"]


def test_transfer_rejects_mismatched_lengths(rng):
    T = trifocal_from_cameras(rng.normal(size=(3, 3, 4))).tensor
    with pytest.raises(InvalidInputError, match="same number"):
        lines_transfer(T, rng.normal(size=(3, 3)), rng.normal(size=(2, 3)))


def test_transfer_through_a_tensor_that_is_not_trifocal_warns(rng):
    T = rng.normal(size=(3, 3, 3))
    out = lines_transfer(T, rng.normal(size=(2, 3)), rng.normal(size=(2, 3)))
    assert any("not trifocal" in w for w in out.diagnostics.warnings)
    good = trifocal_from_cameras(rng.normal(size=(3, 3, 4))).tensor
    assert not lines_transfer(good, rng.normal(size=(2, 3)),
                              rng.normal(size=(2, 3))).diagnostics.warnings


# --- trifocal_from_cameras ------------------------------------------------------------------

def _scaled_cameras(rng, shape):
    P = rng.normal(size=shape + (3, 3, 4))
    return P * 10.0 ** rng.uniform(-120, 120, size=shape + (3, 1, 1))


def _exact_singular(P):
    """The singular values of the float matrix P (3, 4), to 50 digits: the characteristic
    polynomial of P P^T in rational arithmetic, its roots by bisection between its critical
    points."""
    A = [[Fraction(x) for x in row] for row in P.tolist()]
    G = [[sum(A[i][k] * A[j][k] for k in range(4)) for j in range(3)] for i in range(3)]
    c2 = G[0][0] + G[1][1] + G[2][2]
    c1 = sum(G[i][i] * G[j][j] - G[i][j] ** 2 for i, j in ((0, 1), (0, 2), (1, 2)))
    c0 = (G[0][0] * (G[1][1] * G[2][2] - G[1][2] ** 2)
          - G[0][1] * (G[0][1] * G[2][2] - G[1][2] * G[0][2])
          + G[0][2] * (G[0][1] * G[1][2] - G[1][1] * G[0][2]))
    with localcontext() as ctx:
        ctx.prec = 60
        C2, C1, C0 = (Decimal(c.numerator) / Decimal(c.denominator) for c in (c2, c1, c0))

        def f(x):
            return ((x - C2) * x + C1) * x - C0

        r = max(C2 * C2 - 3 * C1, Decimal(0)).sqrt()
        a, b = (C2 - r) / 3, (C2 + r) / 3             # f' = 0: a root in each interval
        out = []
        for lo, hi in ((b, C2), (a, b), (Decimal(0), a)):
            rising = f(hi) > f(lo)
            for _ in range(200):
                mid = (lo + hi) / 2
                if (f(mid) > 0) == rising:
                    hi = mid
                else:
                    lo = mid
            out.append(float(((lo + hi) / 2).sqrt()))
        return out


def _assert_same(a, b, n=None):
    """The outputs of two calls bit for bit (item n of b when given)."""
    def at(x):
        return x if n is None else x[n]
    np.testing.assert_array_equal(a.tensor, at(b.tensor))
    np.testing.assert_array_equal(a.condition, at(b.condition))
    np.testing.assert_array_equal(a.coincident, at(b.coincident))
    np.testing.assert_array_equal(a.collinear, at(b.collinear))
    for key in a.epipoles:
        np.testing.assert_array_equal(a.epipoles[key], at(b.epipoles[key]))
    for key in a.fundamentals:
        np.testing.assert_array_equal(a.fundamentals[key], at(b.fundamentals[key]))


class TestTrifocalFromCameras:
    @pytest.mark.parametrize("view", [1, 2, 3])
    @pytest.mark.parametrize("shape", [(), (1,), (5,), (2, 3), (30,)])
    def test_equals_the_reference(self, rng, view, shape):
        for _ in range(4 if shape == (30,) else 20):
            P = _scaled_cameras(rng, shape)
            got = trifocal_from_cameras(P, view)
            assert got.views == tuple(v + 1 for v in VIEW_ORDERS[view])
            compare_three(got, reference_three_views(P, view))

    @pytest.mark.parametrize("view", [1, 2, 3])
    def test_nested_lists_equal_an_array_bit_for_bit(self, view):
        rng = np.random.default_rng(view)
        for n in range(40):
            P = rng.normal(size=(3, 3, 4))
            if n % 4 == 1:
                P = P * 10.0 ** rng.integers(-120, 120, size=(3, 1, 1))
            if n % 4 == 2:
                P[:, 2, :3] = 0.0                                   # affine cameras
            if n % 4 == 3:
                P = collinear_cameras(rng)
            got = trifocal_from_cameras(P.tolist(), view)
            _assert_same(got, trifocal_from_cameras(P, view))
            assert got.tensor.shape == (3, 3, 3) and got.condition.shape == (3,)
            assert got.tensor.flags.c_contiguous

    @pytest.mark.parametrize("m", [2, 23, 24, 25, 300, 4097])
    def test_batch_equals_loop_bit_for_bit(self, rng, m):
        P = _scaled_cameras(rng, (m,))
        P[1] = collinear_cameras(rng)
        P[0, 0] = krt(rng, 1e3)                           # LAPACK's singular values
        batch = trifocal_from_cameras(P, 2)
        for n in sorted({0, 1, m // 2, m - 1}):
            _assert_same(trifocal_from_cameras(P[n], 2), batch, n)
        assert bool(batch.collinear[1]) and not batch.collinear[0]

    @pytest.mark.parametrize("scale", [1e-150, 1e150, 1e300])
    def test_extreme_magnitudes_give_the_same_tensor(self, rng, scale):
        P = rng.normal(size=(3, 3, 4))
        np.testing.assert_allclose(trifocal_from_cameras(P * scale).tensor,
                                   trifocal_from_cameras(P).tensor, rtol=1e-12, atol=1e-14)

    def test_collinear_and_coincident_triples(self, rng):
        for _ in range(10):
            P = collinear_cameras(rng)
            got, ref = trifocal_from_cameras(P), reference_three_views(P)
            assert bool(got.collinear) and not got.coincident.any()
            compare_three(got, ref)
            Q = rng.normal(size=(3, 3, 4))
            Q[2] = rng.normal(size=(3, 3)) @ Q[1]           # C2 = C3
            got, ref = trifocal_from_cameras(Q), reference_three_views(Q)
            assert got.coincident.tolist() == [False, False, True]
            # F_23 and e_23, e_32 are rounding noise there: the rest must agree
            compare_three(got, ref, skip_pairs=("23",))
            for cams in (Q, Q.tolist()):
                with pytest.raises(DegenerateConfigurationError, match=r"\(2, 3\)") as err:
                    three_views(cams)
                assert err.value.code == "coincident_centres"
        r = three_views(collinear_cameras(rng).tolist())
        assert [d["code"] for d in r.diagnostics.degeneracies] == ["collinear_centres"]

    def test_the_collinearity_decision_is_lapacks(self, rng):
        outcomes = set()
        for n in range(200):
            P = centres_off_a_line(rng, 10.0 ** rng.uniform(-14, -4) if n % 4
                                   else rng.uniform(0.1, 1.0))
            got, ref = trifocal_from_cameras(P.tolist(), 1 + n % 3), reference_three_views(P)
            outcomes.add(bool(ref["collinear"]))
            assert bool(got.collinear) == bool(ref["collinear"])
            assert got.coincident.tolist() == ref["coincident"].tolist()
        assert outcomes == {False, True}                   # both sides of COLLINEAR_TOL
        assert COLLINEAR_TOL >= 1e-10                      # what the coincidence test needs

    def test_condition_numbers_agree_withlapack_singular_values(self, rng):
        for name, make in CAMERA_KINDS.items():
            if name == "nearly_rank_2":
                continue
            P = np.stack([[make(rng) for _ in range(3)] for _ in range(100)])
            s = lapack_singular_values(P)
            cameras = np.all(s[..., 2] > RANK_TOL * s[..., 0], axis=-1)      # integers: not all
            P, s = P[cameras], s[cameras]
            want = s[..., 0] / s[..., 2]
            got = trifocal_from_cameras(P).condition
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)
            np.testing.assert_array_equal(trifocal_from_cameras(P[7].tolist()).condition,
                                          got[7])

    def test_condition_numbers_are_lapacks_where_the_closed_form_cannot_tell(self, rng):
        # sigma_1 / sigma_3 beyond 57 (LAPACK's own error could exceed 1e-13 on sigma_3), two
        # singular values within 1e-6 of each other, equal ones: LAPACK's, bit for bit
        for _ in range(50):
            a, b = rng.uniform(0.1, 1.0, size=2)
            close = 1.0 + 1e-6 * rng.uniform(-1, 1)
            for cams in ([with_values(rng, [1.0, rng.uniform(0.02, 1.0),
                                            1 / rng.uniform(57, 1e6)]), krt(rng, 1e3),
                          with_values(rng, [1.0, close, a])],
                         [with_values(rng, [1.0, b, b * close]), np.eye(3, 4),
                          np.c_[np.eye(3), rng.normal(size=3)]]):
                P = np.stack(cams)
                s = lapack_singular_values(P)
                np.testing.assert_array_equal(trifocal_from_cameras(P.tolist()).condition,
                                              s[:, 0] / s[:, 2])

    def test_condition_numbers_are_within_1e_13_of_the_exact_ones(self):
        rng = np.random.default_rng(7)
        for _ in range(6):
            for name, make in CAMERA_KINDS.items():
                if name in ("nearly_rank_2", "krt_1e3"):
                    continue
                P = np.stack([make(rng) for _ in range(3)])
                _, e = np.frexp(np.max(np.abs(P), axis=(1, 2), keepdims=True))
                got = trifocal_from_cameras(P.tolist()).condition
                for x, Q in zip(got.tolist(), np.ldexp(P, -e), strict=True):
                    s = _exact_singular(Q)
                    if s[0] / s[2] < 57:
                        assert abs(x - s[0] / s[2]) <= 2.1e-13 * s[0] / s[2]

    def test_the_rank_decision_is_lapacks(self, rng):
        outcomes = set()
        for P, _, _, deficient in straddling_rank_tol(rng, 3, 100):
            outcomes.add(deficient)
            for cams in (P.tolist(), P, np.stack([P] * 30)):
                if deficient:
                    with pytest.raises(RankDeficientCameraError):
                        trifocal_from_cameras(cams)
                else:
                    trifocal_from_cameras(cams)
        assert outcomes == {False, True}                   # both sides of RANK_TOL

    @pytest.mark.parametrize("shape", [(), (4,), (30,)])
    def test_refuses_what_is_not_a_camera_triple(self, rng, shape):
        P = rng.normal(size=shape + (3, 3, 4))
        bad = P.copy()
        bad[(..., 1, 2, slice(None))] = bad[(..., 1, 0, slice(None))] * 3.0     # rank 2
        with pytest.raises(RankDeficientCameraError) as err:
            trifocal_from_cameras(bad)
        want = (0,) * len(shape) + (1,)
        assert err.value.index == want and str(err.value).startswith(
            "cameras" + "".join(f"[{i}]" for i in want))
        zero = P.copy()
        zero[(..., 2, slice(None), slice(None))] = 0.0
        with pytest.raises(RankDeficientCameraError, match="not a camera"):
            trifocal_from_cameras(zero)
        nan = P.copy()
        nan[(..., 0, 1, 2)] = np.nan
        with pytest.raises(InvalidInputError, match="non-finite"):
            trifocal_from_cameras(nan)
        with pytest.raises(InvalidInputError, match="shape"):
            trifocal_from_cameras(P[..., :3])
        with pytest.raises(InvalidInputError, match="view"):
            trifocal_from_cameras(P, 4)

    def test_a_batch_names_the_same_camera_as_the_loop(self, rng):
        P = rng.normal(size=(40, 3, 3, 4))
        P[17, 2, 2] = P[17, 2, 0] + P[17, 2, 1]
        P[30, 0] = 0.0
        with pytest.raises(RankDeficientCameraError) as batch:
            trifocal_from_cameras(P)
        with pytest.raises(RankDeficientCameraError) as one:
            trifocal_from_cameras(P[17])
        assert batch.value.index == (17, 2) and one.value.index == (2,)

    @pytest.mark.parametrize("bad", [
        "x", [[[1.0] * 4] * 3] * 2, [[[1.0] * 4] * 3] * 4, [[[1.0] * 4] * 2] * 3,
        [[[1] * 4] * 3] * 3, [[[float("inf")] * 4] * 3] * 3, [[[1e308] * 4] * 3] * 3,
    ])
    def test_lists_are_read_as_arrays(self, bad):
        assert_lists_read_as_arrays(trifocal_from_cameras, bad, _assert_same)

    def test_lists_fail_as_arrays(self, rng):
        P = rng.normal(size=(3, 3, 4))
        flat = P.copy()
        flat[1, 2] = flat[1, 0] - 2 * flat[1, 1]
        assert isinstance(assert_lists_fail_as_arrays(three_views, flat),
                          RankDeficientCameraError)
        zero = P.copy()
        zero[2] = 0.0
        assert_lists_fail_as_arrays(three_views, zero)

    def test_no_item(self):
        got = trifocal_from_cameras(np.zeros((0, 3, 3, 4)))
        assert got.tensor.shape == (0, 3, 3, 3) and got.condition.shape == (0, 3)
        with pytest.raises(ValueError):
            three_views(np.zeros((0, 3, 3, 4)))              # no item: no worst condition number





class TestValidateTensor:
    def test_lists_equal_an_array(self) -> None:
        rng = np.random.default_rng(4)
        for n in range(300):
            T = rng.normal(size=(3, 3, 3)) * 10.0 ** rng.integers(-120, 120)
            if n % 5 == 0:
                T[rng.integers(0, 3)] = 0.0                     # a zero slice is still a tensor
            got = validate_tensor(T.tolist())
            want = validate_tensor(T)                           # an array: the numpy path
            assert got.shape == (3, 3, 3) and got.dtype == np.float64
            np.testing.assert_allclose(got, want, rtol=0, atol=4e-16)
            np.testing.assert_allclose(got, careful_unit(T, (3, 3, 3), "t"), rtol=0, atol=4e-16)
            assert abs(np.linalg.norm(got) - 1.0) <= 4e-16

    @pytest.mark.parametrize("bad", [
        "x", [[[1.0] * 3] * 3] * 2, [[[1.0] * 3] * 2] * 3, [[[1.0] * 2] * 3] * 3,
        [[[1] * 3] * 3] * 3, [[[True] * 3] * 3] * 3, [[[float("nan")] * 3] * 3] * 3,
        [[[float("inf")] + [1.0] * 2] * 3] * 3, [[[1e200] * 3] * 3] * 3,
        [[[1e-150] * 3] * 3] * 3, [[[0.0] * 3] * 3] * 3, [[[[1.0] * 3] * 3] * 3],
    ])
    def test_anything_else_as_an_array(self, bad: Any) -> None:
        assert_lists_read_as_arrays(validate_tensor, bad, np.testing.assert_array_equal)

    def test_the_errors_are_the_array_paths(self) -> None:
        with pytest.raises(ZeroVectorError):
            validate_tensor([[[0.0] * 3] * 3] * 3)
        with pytest.raises(InvalidInputError) as err:
            validate_tensor([[[float("nan")] * 3] * 3] * 3)
        assert "non-finite" in str(err.value)
        tiny = np.full((3, 3, 3), 1e-200)
        np.testing.assert_allclose(validate_tensor(tiny.tolist()), np.full((3, 3, 3), 27 ** -0.5),
                                   rtol=1e-15)
