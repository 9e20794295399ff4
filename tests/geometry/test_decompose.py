"""Decomposition (Props. 18-20): null lines, epipoles, F_12, F_13, canonical cameras."""

import numpy as np

from app.geometry import decompose_tensor
from app.geometry.camera import optical_centre, project_points
from app.geometry.decompose import decompose
from app.geometry.trifocal import canonical_tensor, tensor_from_cameras, trifocal_from_cameras
from app.geometry.two_view import compatibility_residuals, fundamental_from_cameras
from tests.geometry.helpers import assert_proportional, proportional_error


class TestDecompose:
    def test_recovers_epipoles_fundamentals_and_rebuilds(self, rng):
        P = rng.normal(size=(25, 3, 3, 4))
        T = trifocal_from_cameras(P).tensor
        dec = decompose(T)
        C = optical_centre(P)
        assert_proportional(dec.e21, project_points(P[:, 1], C[:, 0]))
        assert_proportional(dec.e31, project_points(P[:, 2], C[:, 0]))
        assert_proportional(dec.F12, fundamental_from_cameras(P[:, 0], P[:, 1]), ncore=2)
        assert_proportional(dec.F13, fundamental_from_cameras(P[:, 0], P[:, 2]), ncore=2)
        assert np.max(dec.rebuild_error) < 1e-10
        assert_proportional(tensor_from_cameras(dec.cameras[:, 0], dec.cameras[:, 1],
                                                dec.cameras[:, 2]), T, ncore=3)

    def test_null_lines_pass_through_the_epipoles(self, rng):
        P = rng.normal(size=(10, 3, 3, 4))
        dec = decompose(trifocal_from_cameras(P).tensor)
        assert np.max(np.abs(np.einsum("kni,ki->kn", dec.null.left, dec.e21))) < 1e-10
        assert np.max(np.abs(np.einsum("kni,ki->kn", dec.null.right, dec.e31))) < 1e-10

    def test_fundamentals_from_one_tensor_satisfy_eq17(self, rng):
        P = rng.normal(size=(10, 3, 3, 4))
        dec = decompose(trifocal_from_cameras(P).tensor)
        Q = dec.cameras
        F23 = fundamental_from_cameras(Q[:, 1], Q[:, 2])
        F31 = np.swapaxes(dec.F13, -1, -2)
        assert np.max(compatibility_residuals(dec.F12, F23, F31)) < 1e-10


class TestDecomposeTensor:
    def test_other_views_tensors_match_the_cameras(self, rng):
        P = rng.normal(size=(3, 3, 4))
        r = decompose_tensor(trifocal_from_cameras(P).tensor)
        T2, T3 = r.other_views
        assert_proportional(T2, trifocal_from_cameras(P, 2).tensor, ncore=3)
        assert_proportional(T3, trifocal_from_cameras(P, 3).tensor, ncore=3)

    def test_remark1_rank_one_slice_still_decomposes(self, rng):
        # canonical cameras with X[:, 0] = e21 make T[0] = e21 (e31 - Y[:, 0])^T of rank 1
        X, Y = rng.normal(size=(2, 3, 3))
        e21, e31 = rng.normal(size=(2, 3))
        X[:, 0] = e21
        T = canonical_tensor(X, e21, Y, e31)
        T /= np.linalg.norm(T)
        assert np.linalg.matrix_rank(T[0]) == 1
        r = decompose_tensor(T)
        assert r.decomposition.rebuild_error < 1e-10
        assert proportional_error(r.decomposition.e21, e21) < 1e-10
        assert [d["code"] for d in r.diagnostics.degeneracies] == ["rank_one_slice"]

    def test_random_tensor_is_reported_as_not_trifocal(self, rng):
        T = rng.normal(size=(3, 3, 3))
        r = decompose_tensor(T)
        assert r.decomposition.rebuild_error > 1e-3
        assert any("not trifocal" in w for w in r.diagnostics.warnings)
