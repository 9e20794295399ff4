"""The one-tensor path of the distance (manifold.lm_one._levenberg_marquardt_one and its cameras)
against the batched loop it replaces for K = 1, and check_tensors on one tensor against a
batch, on exact, near, far, random and rank-1-slice tensors."""

import numpy as np
import pytest

from app.geometry import check_tensors, manifold
from app.geometry.decompose import canonical_cameras, epipoles_from_tensor, rebuild_error
from app.geometry.manifold import nearest_trifocal
from tests.geometry import manifold_model as model
from tests.geometry.helpers import assert_proportional
from tests.geometry.scenes import mixed, noisy, unit


def batched_reference(T):
    """nearest_trifocal of one tensor (3, 3, 3) through the batched loop (K = 1, not handed on
    to the one-tensor loop), as before: from the grid's two starts alone when it is far at
    the decomposition's epipoles, otherwise from those, restarted from the grid's starts
    when it ends far."""
    flat = T.reshape(1, 3, 3, 3)
    a0, b0 = epipoles_from_tensor(flat)
    runs = []
    if manifold.objective._objective_at(flat, a0, b0)[0] <= manifold.EARLY_RESTART ** 2:
        runs.append(manifold.lm._levenberg_marquardt(flat, a0, b0, 100, None, hand_off=0))
    if not runs or runs[0][2][0] > manifold.RESTART_ABOVE ** 2:
        ua, vb = manifold.grid._grid_starts(flat)
        runs.append(manifold.lm._levenberg_marquardt(
            np.repeat(flat, 2, axis=0), ua.reshape(-1, 3), vb.reshape(-1, 3), 100, None,
            hand_off=0))
    a, b, f, conv, _, R = min(((e[0][k:k + 1], e[1][k:k + 1], e[2][k:k + 1], e[3][k:k + 1],
                                None, e[5][k:k + 1]) for e in runs for k in range(len(e[2]))),
                              key=lambda e: float(e[2][0]))
    nearest = flat - R
    return (np.sqrt(np.minimum(f, 1.0))[0], nearest[0], canonical_cameras(nearest, a, b)[0],
            a[0], b[0], bool(conv[0]))


def cameras_up_to_sign(P, Q, a, b, qa, qb):
    """Q with the signs of its epipoles aligned on P's: P2 = [T b | a], P3 = [Y(a) | b]."""
    sa, sb = np.sign(a @ qa), np.sign(b @ qb)
    Q = Q.copy()
    Q[1, :, :3] *= sb
    Q[1, :, 3] *= sa
    Q[2, :, :3] *= sa
    Q[2, :, 3] *= sb
    return np.max(np.abs(P - Q))


def test_one_tensor_loop_equals_the_batched_loop(rng):
    T = mixed(rng)
    a0, b0 = epipoles_from_tensor(T)
    for n in range(len(T)):
        a, b, f, conv, its, R = manifold.lm._levenberg_marquardt(
            T[n:n + 1], a0[n:n + 1], b0[n:n + 1], 100, None, hand_off=0)
        x, f1, conv1, its1, R1, cams1 = manifold.lm_one._levenberg_marquardt_one(
            T[n], np.concatenate([a0[n], b0[n]]).tolist(), 100, None)
        assert all(type(v) is float for v in [*x, *R1, f1])
        assert f1 == pytest.approx(f[0], rel=1e-9, abs=1e-22)   # f of R to rounding
        R1 = np.array(R1).reshape(3, 3, 3)
        np.testing.assert_allclose(R1, R[0], atol=1e-12)
        assert_proportional(np.array(x[:3]), a[0], tol=1e-7)
        assert_proportional(np.array(x[3:]), b[0], tol=1e-7)
        assert conv1 == bool(conv[0])
        assert its1 == its[0]
        # the cameras it hands on are the canonical cameras of T - R at its end point
        want = canonical_cameras((T[n] - R1)[None], np.array([x[:3]]), np.array([x[3:]]))[0]
        np.testing.assert_allclose(np.array(cams1), want, atol=1e-13)


def _matrices_and_end(T, monkeypatch):
    """The number of step matrices the one-tensor loop makes from the decomposition's
    epipoles, and its x, f, converged."""
    made = []
    init = manifold.lm_one._StepOne.__init__

    def counted(self, *args):
        made.append(1)
        init(self, *args)

    monkeypatch.setattr(manifold.lm_one._StepOne, "__init__", counted)
    a0, b0 = epipoles_from_tensor(T)
    x, f, conv, _, _, _ = manifold.lm_one._levenberg_marquardt_one(
        T, np.concatenate([a0, b0]).tolist(), 100, None)
    monkeypatch.undo()
    return len(made), x, f, conv


def test_one_tensor_loop_goes_on_with_its_chord(rng, monkeypatch):
    """Near the manifold one Newton matrix takes the loop to the end: the steps after the
    first reuse it (a chord), and the end is the minimum a tightly converged scipy LM reaches
    from the same start. With CUBIC too large for any step to go unevaluated, the chord is
    never reused and the loop needs more matrices for the same end."""
    from scipy.optimize import least_squares

    from tests.reference import ab_residual
    for T in noisy(rng, 12, 1e-6):
        made, x, f, conv = _matrices_and_end(T, monkeypatch)
        assert made == 1 and conv
        a0, b0 = epipoles_from_tensor(T)
        ref = least_squares(ab_residual, np.concatenate([a0, b0]), args=(T,), method="lm",
                            xtol=1e-15, ftol=1e-15, gtol=1e-15)
        assert np.sqrt(f) == pytest.approx(np.linalg.norm(ref.fun), rel=1e-9)
        monkeypatch.setattr(manifold.lm_one, "CUBIC", 1e30)
        made_fresh, _, f_fresh, conv_fresh = _matrices_and_end(T, monkeypatch)
        assert made_fresh > 1 and conv_fresh
        assert f_fresh == pytest.approx(f, rel=1e-9)


def test_state_of_one_tensor_equals_the_model(rng):
    """The one-tensor loop's gradient, matrices, steps and residual at a point are the model's
    in R^6 (tests/geometry/manifold_model.py)."""
    T = unit(rng.normal(size=(6, 3, 3, 3)))
    P6 = np.eye(6)
    for t in T:
        x = rng.normal(size=(2, 3))
        x = (x / np.linalg.norm(x, axis=1, keepdims=True)).reshape(6)
        NS = model.moments(t[None])
        W, cc = model.at(NS, x[None])
        ten = manifold.objective._TensorOne(t)
        np.testing.assert_allclose(ten.A, -NS[0, 0, :3, :3], atol=1e-15)
        np.testing.assert_allclose(ten.B, -NS[0, 0, 3:, 3:], atol=1e-15)
        pt = manifold.lm_one._PointOne(ten, x.tolist())
        np.testing.assert_allclose(pt.c, cc[0, 1:], atol=1e-15)
        R = np.array(pt.residual(t.reshape(27).tolist())).reshape(3, 3, 3)
        np.testing.assert_allclose(R, model.residual_at(t[None], x[None], W, cc)[0], atol=1e-14)
        for kind, damp in (("newton", 1e-12), ("gauss-newton", 0.37)):
            g6, g, M, s6 = (v[0] for v in model.tangent_model(t[None], x[None], kind))
            np.testing.assert_allclose(pt.g6a + pt.g6b, g6, atol=1e-14)
            np.testing.assert_allclose(pt.gradient(), g, atol=1e-14)
            full = model.step_system(x[None], M[None], s6[None], damp)[0]
            step = manifold.lm_one._StepOne(pt, ten, kind == "newton", s6[0] + damp, s6[3] + damp)
            E = np.zeros((6, 4))
            E[:3, 0], E[:3, 1], E[3:, 2], E[3:, 3] = step.p, step.q, step.r, step.s
            np.testing.assert_allclose(E.T @ E, np.eye(4), atol=1e-15)
            np.testing.assert_allclose(E @ E.T, P6 - model.BLOCKS * np.outer(x, x), atol=1e-15)
            # any g, tangent or not (the chord applies a factored step at the next point)
            for v in (g, rng.normal(size=6)):
                d, step2, gd = step.solve(v.tolist())
                want = -np.linalg.solve(full, v)
                np.testing.assert_allclose(d, want, rtol=1e-10, atol=1e-13)
                assert step2 == pytest.approx(want @ want, rel=1e-10)
                assert gd == pytest.approx(v @ want, rel=1e-10, abs=1e-15)


def to_items(v):
    """(K, ...) to the batched loop's layout, items last."""
    return np.ascontiguousarray(np.moveaxis(v, 0, -1))


@pytest.mark.parametrize("K", [7, 131])
def test_state_of_the_batched_loop_equals_the_model(rng, K):
    """The batched loop's state and steps (items on the last axis: ``_Point``, ``_Step``) are
    the model's, for a mix of Newton and Gauss-Newton items, and for indefinite Newton
    matrices (left to LAPACK by ``solve.factor4``)."""
    T = unit(rng.normal(size=(K, 3, 3, 3)))
    T[:K // 2] = noisy(rng, K // 2, 1e-3)
    x = rng.normal(size=(K, 2, 3))
    x = (x / np.linalg.norm(x, axis=-1, keepdims=True)).reshape(K, 6)
    Ts = to_items(T)
    AB = np.stack([np.einsum("nuvk,nwvk->uwk", Ts, Ts), np.einsum("nuvk,nuwk->vwk", Ts, Ts)])
    xs = to_items(x.reshape(K, 2, 3))
    pt = manifold.lm._Point(Ts, AB, xs)
    NS = model.moments(T)
    W, cc = model.at(NS, x)
    np.testing.assert_allclose(np.moveaxis(pt.residual(Ts), -1, 0),
                               model.residual_at(T, x, W, cc), atol=1e-14)
    np.testing.assert_allclose(np.moveaxis(pt.c, -1, 0), cc[:, 1:], atol=1e-15)
    # f from the residual when an item is near (the closed form would keep only about 1e-4
    # of a relative accuracy there), and from the closed form when all are far
    f = np.sum(model.residual_at(T, x, W, cc) ** 2, axis=(1, 2, 3))
    T2 = np.einsum("nuvk,nuvk->k", Ts, Ts)
    near = noisy(rng, 1, 1e-6)[0]
    Tn = Ts.copy()
    Tn[..., 0] = near
    a0, b0 = epipoles_from_tensor(near)
    xn = xs.copy()
    xn[0, :, 0], xn[1, :, 0] = a0, b0
    ABn = np.stack([np.einsum("nuvk,nwvk->uwk", Tn, Tn), np.einsum("nuvk,nuwk->vwk", Tn, Tn)])
    ptn = manifold.lm._Point(Tn, ABn, xn)
    fn = ptn.objective(Tn, np.einsum("nuvk,nuvk->k", Tn, Tn))
    assert fn[0] < 1e-10 and fn[0] == pytest.approx(
        np.sum(np.moveaxis(ptn.residual(Tn), -1, 0)[0] ** 2), rel=1e-12, abs=0)
    assert np.all(f > manifold.lm.CLOSED_FORM_ABOVE)         # random points: the closed form
    np.testing.assert_allclose(pt.objective(Ts, T2), f, rtol=1e-12)
    newton = rng.random(K) < 0.5
    gn = model.tangent_model(T, x, "gauss-newton")
    nt = model.tangent_model(T, x, "newton")
    g6, g, _, s6 = nt
    np.testing.assert_allclose(np.moveaxis(pt.g6, -1, 0).reshape(K, 6), g6, atol=1e-14)
    M = np.where(newton[:, None, None], nt[2], gn[2])
    damp = np.where(newton, 1e-12, 0.37 * rng.random(K))
    full = model.step_system(x, M, s6, damp)
    s = np.stack([s6[:, 0], s6[:, 3]])
    step = manifold.lm._Step(pt, Ts, AB, newton, s + damp)
    # some Newton matrices at these points are indefinite: those items go to LAPACK
    assert not np.all(step.ok) and np.all(newton[~step.ok])  # Gauss-Newton's are definite
    E = np.moveaxis(step.E, -1, 0)                      # (K, 2, 2, 3)
    np.testing.assert_allclose(np.einsum("ksiu,ksju->ksij", E, E),
                               np.broadcast_to(np.eye(2), (K, 2, 2, 2)), atol=1e-15)
    np.testing.assert_allclose(np.einsum("ksiu,ksu->ksi", E, x.reshape(K, 2, 3)), 0.0,
                               atol=1e-15)
    want = -np.linalg.solve(full, g[..., None])[..., 0]
    d, step2, gd = step.step(pt.g6)
    d = np.moveaxis(d, -1, 0).reshape(K, 6)
    scale = np.max(np.abs(want), axis=-1, keepdims=True)
    cond = np.linalg.cond(full)[:, None]
    assert np.all(np.abs(d - want) <= 1e-13 * cond * scale)
    np.testing.assert_allclose(step2, np.sum(want * want, -1), rtol=1e-9 * np.max(cond))
    np.testing.assert_allclose(gd, np.sum(g * want, -1), rtol=1e-9 * np.max(cond), atol=1e-15)
    # the chord: this step's matrix applied to any g at another point
    v = rng.normal(size=(K, 6))
    want = -np.linalg.solve(full, v[..., None])[..., 0]
    d, step2, gd = step.solve(to_items(v.reshape(K, 2, 3)))
    d = np.moveaxis(d, -1, 0).reshape(K, 6)
    scale = np.max(np.abs(want), axis=-1, keepdims=True)
    assert np.all(np.abs(d - want) <= 1e-13 * cond * scale)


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
