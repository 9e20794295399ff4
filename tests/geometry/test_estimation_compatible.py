"""Three fundamental matrices against eq. 17, and the tensor they determine."""

import numpy as np

from app.geometry.estimation import fundamental_compatible
from app.geometry.trifocal import tensor_from_cameras
from app.geometry.two_view import fundamental_from_cameras
from tests.geometry.estimation_scenes import cameras
from tests.geometry.helpers import proportional_error


def _fs(P):
    return (fundamental_from_cameras(P[0], P[1]), fundamental_from_cameras(P[1], P[2]),
            fundamental_from_cameras(P[2], P[0]))


class TestFundamentalCompatible:
    def test_fundamentals_of_three_cameras_are_compatible_and_give_their_tensor(self, rng):
        for _ in range(5):
            P = rng.normal(size=(3, 3, 4))
            r = fundamental_compatible(*_fs(P))
            assert r.compatible and np.max(r.residuals) < 1e-10
            T = tensor_from_cameras(*P)
            assert proportional_error(r.tensor.ravel(), T.ravel()) < 1e-9
            assert np.allclose(r.cameras[0], np.eye(3, 4))
            # the returned cameras have the given F's
            for F, G in zip(_fs(P), _fs(r.cameras), strict=True):
                assert proportional_error(F.ravel(), G.ravel()) < 1e-9
        P = cameras(rng)
        assert fundamental_compatible(*_fs(P)).compatible

    def test_one_perturbed_fundamental_is_not_compatible(self, rng):
        P = rng.normal(size=(3, 3, 4))
        F12, F23, F31 = _fs(P)
        # keep rank 2: move F23 along a rank-2 direction that changes its epipoles
        u, s, vt = np.linalg.svd(F23)
        u2 = u @ np.linalg.qr(np.eye(3) + 0.05 * rng.normal(size=(3, 3)))[0]
        bad = u2 @ np.diag(s) @ vt
        r = fundamental_compatible(F12, bad, F31)
        assert not r.compatible and r.tensor is None and np.max(r.residuals) > 1e-4

    def test_collinear_centres_are_compatible_but_give_no_tensor(self, rng):
        P = rng.normal(size=(3, 3, 4))
        # centres C1, C2 and C3 = C1 + C2 (collinear): move camera 3 onto that centre
        from app.geometry.camera import optical_centre
        C = optical_centre(P)
        C3 = C[0] / C[0][3] + 0.7 * (C[1] / C[1][3] - C[0] / C[0][3])
        A = P[2][:, :3]
        P[2] = np.column_stack([A, -A @ C3[:3]])
        r = fundamental_compatible(*_fs(P))
        assert r.compatible and r.tensor is None
        assert [d["code"] for d in r.diagnostics.degeneracies] == ["collinear_centres"]
