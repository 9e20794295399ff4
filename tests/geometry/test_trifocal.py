"""Three cameras (section 5): eq. 22 in the orders of docs/conventions.md, Hartley's form, transfer
(eq. 21), point transfer, trilinearities, epipolar transfer, and the degenerate cases by name."""

import numpy as np
import pytest

from app.geometry import (
    DegenerateConfigurationError,
    InvalidInputError,
    lines_transfer,
    points_epipolar_transfer,
    points_transfer,
    three_views,
)
from app.geometry.camera import optical_centre, project_line, project_points
from app.geometry.lines import join
from app.geometry.trifocal import (
    canonical_tensor,
    tensor_from_cameras,
    trifocal_from_cameras,
)
from tests.geometry.helpers import assert_proportional, det4_tensor, proportional_error
from tests.geometry.scenes import collinear_cameras
from tests.reference import trilinearities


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


def test_batch_equals_loop(rng):
    P = rng.normal(size=(6, 3, 3, 4))
    batch = trifocal_from_cameras(P).tensor
    for n in range(6):
        np.testing.assert_array_equal(batch[n], trifocal_from_cameras(P[n]).tensor)


@pytest.mark.parametrize("scale", [1e-150, 1e150, 1e300])
def test_extreme_magnitudes_give_the_same_tensor(rng, scale):
    P = rng.normal(size=(3, 3, 4))
    np.testing.assert_allclose(trifocal_from_cameras(P * scale).tensor,
                               trifocal_from_cameras(P).tensor, rtol=1e-12, atol=1e-14)


def test_transfer_through_a_tensor_that_is_not_trifocal_warns(rng):
    T = rng.normal(size=(3, 3, 3))
    out = lines_transfer(T, rng.normal(size=(2, 3)), rng.normal(size=(2, 3)))
    assert any("not trifocal" in w for w in out.diagnostics.warnings)
    good = trifocal_from_cameras(rng.normal(size=(3, 3, 4))).tensor
    assert not lines_transfer(good, rng.normal(size=(2, 3)),
                              rng.normal(size=(2, 3))).diagnostics.warnings
