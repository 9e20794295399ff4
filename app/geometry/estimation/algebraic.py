"""The algebraic estimate on the manifold (Hartley & Zisserman, alg. 16.2).

The linear solution t minimises |A t| over all of R^27, so it is in general not a trifocal
tensor. Hartley's form (Prop. 16, the sign of docs/conventions.md) writes every trifocal tensor
with P1 = [I|0], P2 = [X|e21], P3 = [Y|e31] as

    T[n] = X[:, n] e31^T - e21 Y[:, n]^T,

linear in the 18 entries of X and Y once the epipoles are fixed. The 3 directions
X -> X + e21 w^T, Y -> Y + e31 w^T leave T unchanged; writing X's columns in an orthonormal
basis (b_1, b_2) of the plane orthogonal to e21 removes them, and then the 15 tensors
``b_k e31^T`` (at slice n) and ``-e21 f_j^T`` (at slice n, f_j the unit vectors) are
orthonormal: their inner products are (b_k . b_k')(e31 . e31), (e21 . e21)(f_j . f_j') and
(b_k . e21)(e31 . f_j) = 0. With E(e21, e31) the 27x15 matrix of them, every tensor with these
epipoles is t = E x with |t| = |x|, so the best one is x = the right singular vector of the
smallest singular value of R E (R: the triangular factor of the linear system A, |A t| = |R t|),
and the algebraic error ``r(e21, e31) = R E x`` is a function of the epipoles alone (variable
projection). Levenberg-Marquardt minimises |r|^2 over the epipoles, each moved in the tangent
plane of its unit sphere and normalised again (4 parameters), from the epipoles of the linear
tensor. Every iterate is a trifocal tensor, so the result lies on the manifold to rounding.

**Jacobian** (closed form). The space of tensors with epipoles (e21', e31') near (e21, e31)
is also spanned by the columns of E with b_k kept (they stay a complement of e21'): moving
e21 by delta changes the 9 columns of Y to ``-e21' f_j^T``, so ``dE x = -delta Y_n^T`` at
slice n, and moving e31 by eps gives ``dE x = X[:, n] eps^T``. That basis is orthonormal only
at (e21, e31), so x minimises the Rayleigh quotient ``|M x|^2 / |E x|^2`` (M = R E), the
generalised eigenproblem ``M^T M x = lam E^T E x``, lam = sigma_min^2. With the SVD M =
U S V^T, the other 14 singular triplets U', s', V', y = dE x, z = R y, t = E x and
``w = R^T r - lam t``, first-order perturbation of that eigenproblem (|E x| = 1 kept) gives

    dr = z - (t . y) r - U' diag(s' / (s'^2 - lam)) V'^T (dE^T w + E^T (R^T z - lam y)),

with ``dE^T w`` the 15 numbers ``-(delta^T W_n)_j`` (Y's) for e21 and ``b_k^T W_n eps``
(X's) for e31 (W_n = slice n of w). One SVD per evaluation, none per direction.

**Lanes.** Every function takes leading batch dimensions: the problems of a batch are the
lanes of one loop, each with its own damping (Marquardt's, ``H + mu diag H``), a step taken
where it lowers that lane's |r|^2 and refused (mu times 10) where it does not, masks instead
of branches, until every lane has converged (batch == loop). The 4x4 damped systems are
``manifold.solve``'s, on Python floats for one problem and on arrays over many.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .._arrays import Array
from ..decompose import epipoles_from_tensor
from ..errors import DeadlineExceeded
from ..manifold.solve import factor4, solve4
from .linear import complement_basis

MAX_ITERATIONS = 50
# A lane stops when a step lowers |r|^2 by less than TOLERANCE of it (the epipoles are then
# within about its square root, relatively, of the minimum's; the gold standard refines them
# further), or when |r|^2 is below EXACT |R|^2 (exact data).
TOLERANCE, EXACT = 1e-10, 1e-28
# Marquardt's mu: from MU_START, never below MU_MIN; beyond MU_MAX no step lowers |r|^2 any
# more (converged to rounding).
MU_START, MU_MIN, MU_MAX = 1e-3, 1e-12, 1e16


def _tangent(e: Array) -> Array:
    """Orthonormal bases (..., 3, 2) of the planes orthogonal to the unit vectors e (..., 3)."""
    return np.swapaxes(complement_basis(e), -1, -2)


def _basis(B21: Array, e21: Array, e31: Array) -> Array:
    b = e21.shape[0]
    xs = (B21[:, :, None, :] * e31[:, None, :, None]).reshape(b, 9, 2)  # [(u, v), k]
    ys = -(e21[:, :, None, None] * np.eye(3)[None, None]).reshape(b, 9, 3)  # [(u, v), j]
    E = np.zeros((b, 27, 15))
    for n in range(3):
        E[:, 9 * n:9 * n + 9, 2 * n:2 * n + 2] = xs
        E[:, 9 * n:9 * n + 9, 6 + 3 * n:9 + 3 * n] = ys
    return E


def basis(e21: Array, e31: Array) -> Array:
    """The orthonormal 27x15 matrices E (B, 27, 15) of the tensors with these epipoles (B, 3).

    Slice n of the tensor holds the block n of each part: ``B[:, k] e31^T`` for the 6 columns
    of X, ``-e21 f_j^T`` for the 9 of Y, in the order (n, k) and (n, j).
    """
    return _basis(_tangent(e21), e21, e31)


@dataclass(frozen=True)
class AlgebraicSolution:
    """In normalised coordinates, for a batch (...) of problems: ``tensor`` (..., 3, 3, 3)
    unit, ``cameras`` (..., 3, 3, 4) with P1 = [I|0], the epipoles (..., 3), the algebraic
    error |R t| (...), iterations (...) and convergence (...)."""

    tensor: Array
    cameras: Array
    e21: Array
    e31: Array
    error: Array
    iterations: Array
    converged: Array


@dataclass(frozen=True)
class _Point:
    """One iterate of every lane (b lanes): the epipoles, their tangent bases (b, 3, 2), the
    residual r (b, 27) and f = |r|^2 (b,), x (b, 15), E (b, 27, 15) and J = dr (b, 27, 4)."""

    e21: Array
    e31: Array
    B21: Array
    B31: Array
    r: Array
    f: Array
    x: Array
    E: Array
    J: Array

    def where(self, take: Array, other: _Point) -> _Point:
        """``other`` in the lanes ``take``, self elsewhere."""
        if take.all():
            return other
        if not take.any():
            return self
        return _Point(*(np.where(take.reshape((-1,) + (1,) * (a.ndim - 1)), b, a)
                        for a, b in ((getattr(self, k), getattr(other, k))
                                     for k in self.__dataclass_fields__)))


def _evaluate(R: Array, e21: Array, e31: Array) -> _Point:
    """r, x, E and the closed-form Jacobian (module docstring) at unit epipoles (b, 3)."""
    b = e21.shape[0]
    B21, B31 = _tangent(np.stack([e21, e31]))                          # both in one pass
    E = _basis(B21, e21, e31)
    M = R @ E
    U, s, vt = np.linalg.svd(M, full_matrices=False)
    x = vt[:, -1]
    r = (M @ x[:, :, None])[:, :, 0]
    f = np.einsum("bi,bi->b", r, r)
    lam = (s[:, -1] * s[:, -1])[:, None]
    t = (E @ x[:, :, None])[:, :, 0]
    Xt = x[:, :6].reshape(b, 3, 2) @ np.swapaxes(B21, 1, 2)            # [n, u] = X[u, n]
    Y = x[:, 6:].reshape(b, 3, 3)                                      # [n, v] = Y[v, n]
    B21t, B31t = np.swapaxes(B21, 1, 2), np.swapaxes(B31, 1, 2)        # [i, u]
    y = np.concatenate([-(B21t[:, :, None, :, None] * Y[:, None, :, None, :]),  # e21 moved
                        Xt[:, None, :, :, None] * B31t[:, :, None, None, :]],  # e31 moved
                       axis=1).reshape(b, 4, 27)
    z = y @ np.swapaxes(R, 1, 2)
    w = ((r[:, None, :] @ R)[:, 0] - lam * t).reshape(b, 3, 3, 3)
    q = np.zeros((b, 4, 15))
    q[:, :2, 6:] = -np.swapaxes(B21t[:, None] @ w, 1, 2).reshape(b, 2, 9)      # [i, (n, j)]
    q[:, 2:, :6] = (B21t[:, None] @ w @ B31[:, None]).transpose(0, 3, 1, 2).reshape(b, 2, 6)
    p = q + (z @ R - lam[:, :, None] * y) @ E
    gap = s[:, :-1] * s[:, :-1] - lam
    coef = s[:, :-1] / np.where(gap > 0, gap, np.inf)                 # 0 where not simple
    c = (p @ np.swapaxes(vt[:, :-1], 1, 2)) * coef[:, None]
    dr = z - (y @ t[:, :, None]) * r[:, None] - c @ np.swapaxes(U[:, :, :-1], 1, 2)
    return _Point(e21, e31, B21, B31, r, f, x, E, np.swapaxes(dr, 1, 2))


def _damped_steps(J: Array, r: Array, mu: Array) -> tuple[Array, Array]:
    """The LM steps d (b, 4), ``(H + D) d = -g`` with H = J^T J, g = J^T r and D = mu diag H,
    by ``manifold.solve`` on the lanes (floats for one problem; LAPACK where a pivot is not
    positive), and the decrease of |r|^2 the model predicts, ``-g.d + d.D d`` (b,)."""
    H = np.einsum("bip,biq->bpq", J, J)
    g = np.einsum("bip,bi->bp", J, r)
    D = mu[:, None] * np.einsum("bpp->bp", H) + 1e-300
    A = H + D[:, :, None] * np.eye(4)
    d: Array | None = None
    if len(mu) == 1:
        try:
            factors, ok = factor4(A[0].tolist())
            if ok:
                d = -np.array([solve4(factors, g[0].tolist())])
        except ZeroDivisionError:
            pass
        if d is None:
            d = -np.linalg.solve(A, g[..., None])[..., 0]
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            factors, ok = factor4(A.transpose(1, 2, 0))
            d = -np.stack(solve4(factors, tuple(g.T)), axis=-1)
        if not ok.all():
            d[~ok] = -np.linalg.solve(A[~ok], g[~ok][..., None])[..., 0]
    return d, np.einsum("bp,bp->b", d, D * d - g)


def _moved(e: Array, Bt: Array, d: Array) -> Array:
    out = e + np.einsum("bij,bj->bi", Bt, d)
    res: Array = out / np.sqrt(np.einsum("bi,bi->b", out, out))[:, None]
    return res


def _tensor_and_cameras(E: Array, B21: Array, x: Array, e21: Array, e31: Array
                        ) -> tuple[Array, Array]:
    """The tensors t = E x (b, 3, 3, 3) and their cameras (b, 3, 3, 4), P1 = [I|0]."""
    b = len(x)
    t = (E @ x[:, :, None]).reshape(b, 3, 3, 3)
    P = np.zeros((b, 3, 3, 4))
    P[:, 0, :, :3] = np.eye(3)
    P[:, 1, :, :3] = B21 @ np.swapaxes(x[:, :6].reshape(b, 3, 2), 1, 2)   # X[:, n]
    P[:, 2, :, :3] = np.swapaxes(x[:, 6:].reshape(b, 3, 3), 1, 2)          # Y[:, n]
    P[:, 1, :, 3], P[:, 2, :, 3] = e21, e31
    return t, P


def with_epipoles(R: Array, e21: Array, e31: Array) -> tuple[Array, Array]:
    """The unit tensor (..., 3, 3, 3) of least algebraic error |R t| among those with the
    epipoles e21, e31 (..., 3), unit, and its cameras (..., 3, 3, 4), P1 = [I|0]: one step of
    alg. 16.2 with the epipoles fixed, x the least right singular vector of R E.

    The linear method's cameras: its tensor is not trifocal, so it has no cameras of its
    own; those of the tensor with its epipoles that best satisfies the same equations are the
    data's completion of them (BoofCV's TrifocalLinearPoint7 applies this step to its tensor
    itself; Hartley & Zisserman 15.1's formulas complete them from the tensor's part off the
    manifold instead: Julià's scene, N = 100, RMS 0.967 against 0.984 px)."""
    batch = np.broadcast_shapes(e21.shape[:-1], e31.shape[:-1])
    a = np.broadcast_to(e21, batch + (3,)).reshape(-1, 3)
    c = np.broadcast_to(e31, batch + (3,)).reshape(-1, 3)
    R = np.broadcast_to(R, batch + R.shape[-2:]).reshape((-1,) + R.shape[-2:])
    B21 = _tangent(a)
    E = _basis(B21, a, c)
    x = np.linalg.svd(R @ E)[2][:, -1]
    t, P = _tensor_and_cameras(E, B21, x, a, c)
    return t.reshape(batch + (3, 3, 3)), P.reshape(batch + (3, 3, 4))


def algebraic_solution(R: Array, T0: Array, *, deadline: float | None = None,
                       max_iterations: int = MAX_ITERATIONS,
                       tolerance: float = TOLERANCE) -> AlgebraicSolution:
    """Minimise the algebraic error |R t| over trifocal tensors t, from the epipoles of T0,
    for each problem of a batch (module docstring).

    Parameters
    ----------
    R : array, shape (..., K, 27), K >= 27
        The linear system (or its triangular factor), in normalised coordinates.
    T0 : array, shape (..., 3, 3, 3)
        The linear estimate whose epipoles start the iteration.
    deadline : float, optional
        A ``time.monotonic()`` value; DeadlineExceeded is raised past it.
    tolerance : float
        A lane stops when a step lowers its |r|^2 by less than this fraction.
    """
    T0 = np.asarray(T0, dtype=np.float64)
    batch = T0.shape[:-3]
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-2] > 27:
        R = np.asarray(np.linalg.qr(R, mode="r"))
    R = np.broadcast_to(R, batch + (27, 27)).reshape(-1, 27, 27)
    e21, e31 = epipoles_from_tensor(T0.reshape(-1, 3, 3, 3))
    scale = np.einsum("bij,bij->b", R, R)
    cur = _evaluate(R, np.asarray(e21, dtype=np.float64), np.asarray(e31, dtype=np.float64))
    mu = np.full(len(R), MU_START)
    done = cur.f <= EXACT * scale
    its = np.zeros(len(R), dtype=np.int64)
    for _ in range(max_iterations):
        if done.all():
            break
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("algebraic estimation")
        d, pred = _damped_steps(cur.J, cur.r, mu)
        # the model predicts a decrease below tolerance^2: the step would move the epipoles
        # by about what the last step taken with a decrease of ``tolerance`` leaves, so the
        # lane has converged without evaluating it (the gold standard's start: one evaluation
        # fewer)
        done = done | (pred <= tolerance * tolerance * cur.f)
        if done.all():
            break
        its += ~done
        # the trial point with its Jacobian: when the step is taken (the usual case) the next
        # iteration needs no other evaluation
        trial = _evaluate(R, _moved(cur.e21, cur.B21, d[:, :2]), _moved(cur.e31, cur.B31, d[:, 2:]))
        better = (trial.f <= cur.f) & ~done
        small = ((cur.f - trial.f <= tolerance * cur.f) | (np.einsum("bp,bp->b", d, d) < 1e-20)
                 | (trial.f <= EXACT * scale))
        cur = cur.where(better, trial)
        mu = np.where(better, np.maximum(mu / 10, MU_MIN), mu * 10)
        # a refused step that promised less than the tolerance: f is at its rounding
        done = (done | (better & small) | (~better & (pred <= tolerance * cur.f))
                | (mu >= MU_MAX) | (cur.f == 0.0))
    t, P = _tensor_and_cameras(cur.E, cur.B21, cur.x, cur.e21, cur.e31)
    return AlgebraicSolution(tensor=t.reshape(batch + (3, 3, 3)),
                             cameras=P.reshape(batch + (3, 3, 4)),
                             e21=cur.e21.reshape(batch + (3,)), e31=cur.e31.reshape(batch + (3,)),
                             error=np.sqrt(cur.f).reshape(batch), iterations=its.reshape(batch),
                             converged=done.reshape(batch))
