"""The distance of one tensor (Python floats) against the same tensor in a batch (arrays), and
check_tensors on one tensor against a batch, on exact, near, far, random and rank-1-slice
tensors."""

import numpy as np
import pytest

from app.geometry import check_tensors, manifold
from app.geometry.decompose import canonical_cameras, rebuild_error
from app.geometry.manifold import lm, nearest_trifocal
from tests.geometry.helpers import assert_proportional
from tests.geometry.scenes import mixed, unit


def batched_reference(T):
    """nearest_trifocal of one tensor (3, 3, 3) as an item of a batch (on arrays, handed on
    to floats only for its last iterations)."""
    batch = T[None].repeat(lm.HAND_OFF + 2, axis=0)
    p = nearest_trifocal(batch)
    return (p.distance[0], p.nearest[0], p.cameras[0], p.epipoles[0][0], p.epipoles[1][0],
            bool(p.converged[0]))


def cameras_up_to_sign(P, Q, a, b, qa, qb):
    """Q with the signs of its epipoles aligned on P's: P2 = [T b | a], P3 = [Y(a) | b]."""
    sa, sb = np.sign(a @ qa), np.sign(b @ qb)
    Q = Q.copy()
    Q[1, :, :3] *= sb
    Q[1, :, 3] *= sa
    Q[2, :, :3] *= sa
    Q[2, :, 3] *= sb
    return np.max(np.abs(P - Q))


def to_items(v):
    """(K, ...) to the batched loop's layout, items last."""
    return np.ascontiguousarray(np.moveaxis(v, 0, -1))


def test_factor4_solves_as_lapack_on_floats_and_across_items(rng):
    """``solve.factor4`` and ``solve4``, one formula for the four lanes of one matrix (floats)
    and of many (arrays over the items, last): without row exchanges they solve every positive
    definite matrix as LAPACK does, bit for bit the same on floats and on arrays, and flag
    (``ok`` False) exactly the matrices with a non-positive pivot, which the steps leave to
    LAPACK."""
    K = 40
    A = rng.normal(size=(K, 4, 4))
    H = A @ A.swapaxes(1, 2) + 0.1 * np.eye(4)              # positive definite
    H[::3] = A[::3] + A[::3].swapaxes(1, 2)                # indefinite
    H[1, 0, 0] = 0.0
    H[1, 0, 1:] = H[1, 1:, 0] = 1.0
    y = rng.normal(size=(K, 4))
    with np.errstate(divide="ignore", invalid="ignore"):
        r, ok = manifold.solve.factor4(to_items(H))
        x = np.stack(manifold.solve.solve4(r, to_items(y)), axis=-1)
    definite = np.linalg.eigvalsh(H)[:, 0] > 0
    np.testing.assert_array_equal(ok, definite)
    want = np.linalg.solve(H, y[..., None])[..., 0]
    cond = np.linalg.cond(H)[:, None]
    scale = np.max(np.abs(want), -1, keepdims=True)
    assert np.all(np.abs(x - want)[definite] <= (1e-14 * cond * scale)[definite])
    for k in range(K):
        if k == 1:
            with pytest.raises(ZeroDivisionError):             # a zero pivot on floats
                manifold.solve.factor4(H[k].tolist())
            continue
        rk, okk = manifold.solve.factor4(H[k].tolist())
        assert okk == definite[k]
        if okk:
            assert list(manifold.solve.solve4(rk, y[k].tolist())) == x[k].tolist()


@pytest.mark.parametrize("shape", [(), (1,), (1, 1)])
def test_nearest_of_one_tensor_equals_the_batched_path(rng, shape):
    T = mixed(rng)
    for n in range(len(T)):
        p = nearest_trifocal(T[n].reshape(shape + (3, 3, 3)))
        dist, nearest, cams, a, b, conv = batched_reference(T[n])
        assert p.distance.shape == shape and p.distance.dtype == np.float64
        assert p.nearest.shape == shape + (3, 3, 3) and p.cameras.shape == shape + (3, 3, 4)
        assert p.converged.shape == shape and p.converged.dtype == bool
        assert p.iterations.shape == shape and p.iterations.dtype == np.int64
        assert all(e.shape == shape + (3,) for e in p.epipoles)
        assert float(p.distance.reshape(())) == pytest.approx(dist, rel=1e-10, abs=1e-14)
        np.testing.assert_allclose(p.nearest.reshape(3, 3, 3), nearest, atol=1e-10)
        pa, pb = (e.reshape(3) for e in p.epipoles)
        assert_proportional(pa, a, tol=1e-7)
        assert_proportional(pb, b, tol=1e-7)
        assert cameras_up_to_sign(cams, p.cameras.reshape(3, 3, 4), a, b, pa, pb) < 1e-7
        assert bool(p.converged.reshape(())) == conv
        assert rebuild_error(unit(p.nearest), p.cameras) < 1e-9


def test_cameras_of_one_tensor_are_the_canonical_cameras_of_the_nearest(rng):
    T = mixed(rng)
    for n in range(len(T)):
        p = nearest_trifocal(T[n])
        want = canonical_cameras(p.nearest, *p.epipoles)
        np.testing.assert_allclose(p.cameras, want, atol=1e-12)


def test_check_of_one_tensor_equals_the_batch(rng):
    T = mixed(rng)
    batch = check_tensors(T)
    for n in range(len(T)):
        one = check_tensors(T[n])
        assert float(one.projection.distance) == pytest.approx(
            float(batch.projection.distance[n]), rel=1e-10, abs=1e-14)
        np.testing.assert_allclose(one.projection.nearest, batch.projection.nearest[n],
                                   atol=1e-10)
        assert bool(one.is_trifocal) == bool(batch.is_trifocal[n])


def test_diagnostics_of_one_tensor_as_np_all_gives_them(rng):
    """The verdicts over the batch by one ufunc reduction name what np.all named."""
    T = mixed(rng)
    for t in [*T, T[:3], T[-3:]]:
        c = check_tensors(t)
        d = c.diagnostics.as_dict()
        assert not d["warnings"] or not bool(np.all(c.projection.converged))
        rank_one = not bool(np.all(c.algebraic.slice_rank_two))
        lines = not bool(np.all(c.algebraic.null_lines_rank_two))
        codes = [x["code"] for x in d["degeneracies"]]
        assert codes == ([*(["rank_one_slice"] if rank_one else []),
                          *(["degenerate_null_lines"] if lines else [])])
