"""Hartley's normalisation per view (``linear.normalise``'s ``nm``): the maps of points,
lines, segments, tensors, cameras."""

import numpy as np

from app.geometry.camera import project_points
from app.geometry.estimation import linear as L
from app.geometry.trifocal import tensor_from_cameras
from tests.geometry.helpers import assert_proportional


def normalisation(points=None, lines=None, segments=None):
    """The normalisation of validated measurements, as every estimator takes it."""
    return L.normalise(L.correspondences(points, lines, segments)).nm


def _scene(rng, n=20):
    P = rng.normal(size=(3, 3, 4))
    P[0] = np.eye(3, 4)
    X = np.concatenate([rng.normal(size=(n, 3)), np.ones((n, 1))], axis=1)
    X[:, 2] += 6.0
    m = np.einsum("vab,nb->nva", P, X)
    px = m[..., :2] / m[..., 2:] * 300.0 + 500.0          # pixels far from the origin
    return P, X, px


class TestNormalise:
    def test_points_have_centroid_zero_and_mean_distance_sqrt2(self, rng):
        _, _, px = _scene(rng)
        nm = normalisation(points=px)
        p = nm.points(px)
        assert np.max(np.abs(p.mean(axis=0))) < 1e-12
        assert np.allclose(np.sqrt((p ** 2).sum(-1)).mean(axis=0), np.sqrt(2.0), atol=1e-12)
        assert np.allclose(nm.points_to_pixels(p), px, atol=1e-9)
        assert np.allclose(nm.H @ nm.H_inv, np.eye(3), atol=1e-12)

    def test_lines_keep_incidence_and_segments_map_their_end_points(self, rng):
        _, _, px = _scene(rng)
        nm = normalisation(points=px)
        a, b = px[:10], px[10:]
        h = lambda x: np.concatenate([x, np.ones(x.shape[:-1] + (1,))], -1)  # noqa: E731
        lines = np.cross(h(a), h(b))
        ln = nm.lines(lines)
        assert np.max(np.abs(np.einsum("nva,nva->nv", ln, h(nm.points(a))))) < 1e-12
        seg = np.concatenate([a, b], axis=-1)
        sn = nm.segments(seg)
        assert np.allclose(sn[..., :2], nm.points(a)) and np.allclose(sn[..., 2:], nm.points(b))
        # distances scale by s_v in each view
        d_px = np.linalg.norm(a - b, axis=-1)
        d_n = np.linalg.norm(nm.points(a) - nm.points(b), axis=-1)
        assert np.allclose(d_n, d_px * nm.scale, rtol=1e-12)

    def test_tensor_and_cameras_go_to_normalised_coordinates_and_back(self, rng):
        P, X, px = _scene(rng)
        # the cameras of the pixels, K P, in the world frame G X (G = diag(K, 1)) where P1 = [I|0]
        K = np.array([[300.0, 0, 500.0], [0, 300.0, 500.0], [0, 0, 1]])
        G = np.eye(4)
        G[:3, :3] = K
        Ppx = K @ P @ np.linalg.inv(G)
        Xw = X @ G.T
        assert np.allclose(Ppx[0], np.eye(3, 4))
        m = project_points(Ppx, Xw[:, None, :])
        assert np.allclose(m[..., :2] / m[..., 2:], px)
        nm = normalisation(points=px)
        T = tensor_from_cameras(Ppx[0], Ppx[1], Ppx[2])
        Tn = nm.tensor_to_normalised(T)
        Pn = nm.cameras_to_normalised(Ppx)
        assert np.allclose(Pn[0], np.eye(3, 4))
        assert_proportional(Tn, tensor_from_cameras(Pn[0], Pn[1], Pn[2]), ncore=3)
        assert_proportional(nm.tensor_to_pixels(Tn), T, ncore=3)
        assert np.allclose(nm.cameras_to_pixels(Pn), Ppx, atol=1e-9 * np.abs(Ppx).max())
        # the normalised cameras image the normalised points (world point G_1 Xw,
        # G_1 = diag(H_1, 1))
        G1 = np.eye(4)
        G1[:3, :3] = nm.H[0]
        mn = project_points(Pn, (Xw @ G1.T)[:, None, :])
        assert np.allclose(mn[..., :2] / mn[..., 2:], nm.points(px), atol=1e-9)
        # line transfer (docs/conventions.md §1) holds in pixels and, with normalised lines, in
        # normalised coords
        h = lambda x: np.concatenate([x, np.ones(x.shape[:-1] + (1,))], -1)  # noqa: E731
        lines = np.cross(h(px[:10]), h(px[10:]))
        assert_proportional(np.einsum("nu,kuv,nv->nk", lines[:, 1], T, lines[:, 2]), lines[:, 0],
                            tol=1e-9)
        ln = nm.lines(lines)
        assert_proportional(np.einsum("nu,kuv,nv->nk", ln[:, 1], Tn, ln[:, 2]), ln[:, 0], tol=1e-9)

    def test_lines_alone_set_the_frame_and_views_without_positions_keep_identity(self, rng):
        _, _, px = _scene(rng)
        h = lambda x: np.concatenate([x, np.ones(x.shape[:-1] + (1,))], -1)  # noqa: E731
        lines = np.cross(h(px[:10]), h(px[10:]))
        nm = normalisation(lines=lines)
        assert not np.allclose(nm.H[0], np.eye(3))
        through_origin = np.tile([1.0, 2.0, 0.0], (4, 3, 1))
        assert np.allclose(normalisation(lines=through_origin).H, np.eye(3))
        same = np.tile([3.0, 4.0], (5, 3, 1))
        nm1 = normalisation(points=same)
        assert np.allclose(nm1.scale, 1.0) and np.allclose(nm1.points(same), 0.0)
