"""Plücker lines of P^3: the identities of Props. 1, 4 and 5, and the meets
(docs/conventions.md §1)."""

import numpy as np

from app.geometry import lines as pl
from app.geometry.lines import centre_of_rows, inner, join, meet
from tests.reference import meet_line_plane, point_of_planes


def det4(*rows):
    return np.linalg.det(np.stack(rows, axis=-2))


class TestInner:
    def test_prop4_join_join_is_det(self, rng):
        A, B, C, D = rng.normal(size=(4, 50, 4))
        np.testing.assert_allclose(inner(join(A, B), join(C, D)), det4(A, B, C, D),
                                   rtol=1e-10, atol=1e-12)

    def test_prop4_meet_meet_is_det(self, rng):
        P, Q, R, S = rng.normal(size=(4, 50, 4))
        np.testing.assert_allclose(inner(meet(P, Q), meet(R, S)), det4(P, Q, R, S),
                                   rtol=1e-10, atol=1e-12)

    def test_prop4_meet_join_is_bracket(self, rng):
        P, Q, A, B = rng.normal(size=(4, 50, 4))
        expected = (np.sum(P * A, -1) * np.sum(Q * B, -1)
                    - np.sum(Q * A, -1) * np.sum(P * B, -1))
        np.testing.assert_allclose(inner(meet(P, Q), join(A, B)), expected, rtol=1e-10,
                                   atol=1e-12)


class TestIsLine:
    def test_prop1_joins_and_meets_are_lines_random_vectors_are_not(self, rng):
        A, B = rng.normal(size=(2, 20, 4))
        assert pl.is_line(join(A, B)).all()
        assert pl.is_line(meet(A, B)).all()
        assert not pl.is_line(rng.normal(size=(20, 6))).any()


class TestCoplanar:
    def test_prop5_coplanar_iff_inner_zero(self, rng):
        X, A, B = rng.normal(size=(3, 20, 4))
        # two lines through a common point X are coplanar; generic lines are not
        assert pl.coplanar(join(X, A), join(X, B)).all()
        C, D = rng.normal(size=(2, 20, 4))
        assert not pl.coplanar(join(A, B), join(C, D)).any()


class TestMeet:
    def test_meet_is_the_intersection_of_the_planes(self, rng):
        P, Q = rng.normal(size=(2, 10, 4))
        L = meet(P, Q)
        # every point of the line lies on both planes: points of L = L_matrix-images of planes
        R = rng.normal(size=(10, 4))
        X = meet_line_plane(L, R)
        np.testing.assert_allclose(np.sum(X * P, -1), 0, atol=1e-12)
        np.testing.assert_allclose(np.sum(X * Q, -1), 0, atol=1e-12)
        np.testing.assert_allclose(np.sum(X * R, -1), 0, atol=1e-12)

    def test_meet_of_three_planes_lies_on_all(self, rng):
        # the reference point of three planes (tests/reference.py), from their meets
        P, Q, R = rng.normal(size=(3, 30, 4))
        X = point_of_planes(P, Q, R)
        for plane in (P, Q, R):
            np.testing.assert_allclose(np.sum(X * plane, -1), 0, atol=1e-12)
        assert np.all(np.linalg.norm(X, axis=-1) > 1e-6)

    def test_batch_equals_loop(self, rng):
        A, B = rng.normal(size=(2, 7, 4))
        batch = meet(A, B)
        for n in range(7):
            np.testing.assert_array_equal(batch[n], meet(A[n], B[n]))


class TestJoin:
    def test_join_of_coincident_points_vanishes(self, rng):
        A = rng.normal(size=4)
        assert np.allclose(join(A, 3 * A), 0)

    def test_batch_equals_loop(self, rng):
        A, B = rng.normal(size=(2, 7, 4))
        batch = join(A, B)
        for n in range(7):
            np.testing.assert_array_equal(batch[n], join(A[n], B[n]))


class TestCentreOfRows:
    def test_meet_line_plane_zero_when_line_in_plane(self, rng):
        A, B, C = rng.normal(size=(3, 4))
        plane = centre_of_rows(np.stack([A, B, C]))  # plane through A, B, C
        assert np.allclose(meet_line_plane(join(A, B), plane), 0, atol=1e-12)
        assert not np.allclose(meet_line_plane(join(A, B), rng.normal(size=4)), 0)
