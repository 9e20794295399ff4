"""The algebraic estimate on the manifold (Hartley & Zisserman, alg. 16.2).

The linear solution t minimises |A t| over all of R^27, so it is in general not a trifocal
tensor. Hartley's form (Prop. 16, SPEC sign) writes every trifocal tensor with P1 = [I|0],
P2 = [X|e21], P3 = [Y|e31] as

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
tensor; its Jacobian comes from forward differences, the 4 displaced epipole pairs evaluated
together with the current one as one batch of SVDs. Every iterate is a trifocal tensor, so the
result lies on the manifold to rounding.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .._arrays import Array
from ..decompose import epipoles_from_tensor
from ..errors import DeadlineExceeded

MAX_ITERATIONS = 50
STEP = 1e-7                 # forward-difference step on the unit sphere
TOLERANCE = 1e-14           # relative decrease of |r|^2 (and step) at which LM stops


def _tangent(e: Array) -> Array:
    """Orthonormal bases (..., 3, 2) of the planes orthogonal to the unit vectors e (..., 3)."""
    k = np.argmin(np.abs(e), axis=-1)
    axis = np.eye(3)[k]
    p = np.cross(e, axis)
    p /= np.sqrt(np.einsum("...a,...a->...", p, p))[..., None]
    q = np.cross(e, p)
    return np.stack([p, q], axis=-1)


def basis(e21: Array, e31: Array) -> Array:
    """The orthonormal 27x15 matrices E (..., 27, 15) of the tensors with these epipoles."""
    batch = e21.shape[:-1]
    B = _tangent(e21)                                          # (..., 3, 2)
    eye = np.eye(3)
    # X part: T[n][u][v] = B[u, k] e31[v], column (n, k)
    xs = np.einsum("nm,...uk,...v->...nuvmk", eye, B, e31).reshape(batch + (27, 6))
    # Y part: T[n][u][v] = -e21[u] f_j[v], column (n, j)
    ys = -np.einsum("nm,...u,vj->...nuvmj", eye, e21, eye).reshape(batch + (27, 9))
    return np.concatenate([xs, ys], axis=-1)


@dataclass(frozen=True)
class AlgebraicSolution:
    """In normalised coordinates: ``tensor`` (3, 3, 3) unit, ``cameras`` (3, 3, 4) with
    P1 = [I|0], the epipoles, the algebraic error |R t|, iterations and convergence."""

    tensor: Array
    cameras: Array
    e21: Array
    e31: Array
    error: float
    iterations: int
    converged: bool


def _evaluate(R: Array, e21: Array, e31: Array) -> tuple[Array, Array, Array]:
    """Residuals r (B, 27), coefficients x (B, 15), bases E (B, 27, 15) for B epipole pairs."""
    E = basis(e21, e31)
    RE = R @ E
    _, _, vt = np.linalg.svd(RE)
    x = vt[:, -1, :]
    r = np.einsum("bij,bj->bi", RE, x)
    return r, x, E


def _moved(e: Array, Bt: Array, d: Array) -> Array:
    out = e + Bt @ d
    res: Array = out / math.sqrt(float(out @ out))
    return res


def algebraic_solution(R: Array, T0: Array, *, deadline: float | None = None,
                       max_iterations: int = MAX_ITERATIONS) -> AlgebraicSolution:
    """Minimise the algebraic error |R t| over trifocal tensors t, from the epipoles of T0.

    Parameters
    ----------
    R : array, shape (K, 27)
        The linear system (or its triangular factor), in normalised coordinates.
    T0 : array, shape (3, 3, 3)
        The linear estimate whose epipoles start the iteration.
    deadline : float, optional
        A ``time.monotonic()`` value; DeadlineExceeded is raised past it.
    """
    if R.shape[0] > 27:
        R = np.asarray(np.linalg.qr(R, mode="r"))
    e21, e31 = epipoles_from_tensor(T0)
    e21, e31 = np.asarray(e21, dtype=np.float64), np.asarray(e31, dtype=np.float64)
    mu = 1e-3
    r, x, E = _evaluate(R, e21[None], e31[None])
    f = float(r[0] @ r[0])
    converged = False
    it = 0
    for it in range(1, max_iterations + 1):  # noqa: B007
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("algebraic estimation")
        B21, B31 = _tangent(e21), _tangent(e31)
        # the 4 displaced epipole pairs, evaluated as one batch (lanes)
        steps = STEP * np.eye(4)
        a = e21[None] + steps[:, :2] @ B21.T
        b = e31[None] + steps[:, 2:] @ B31.T
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        b /= np.linalg.norm(b, axis=1, keepdims=True)
        rd, xd, _ = _evaluate(R, a, b)
        # the sign of each singular vector is free: align it with the current one
        sign = np.where(xd @ x[0] < 0, -1.0, 1.0)
        J = ((rd * sign[:, None]) - r[0]).T / STEP              # (27, 4)
        g = J.T @ r[0]
        H = J.T @ J
        accepted = False
        while mu < 1e16:
            d = np.linalg.solve(H + mu * np.diag(np.diag(H) + 1e-300), -g)
            na, nb = _moved(e21, B21, d[:2]), _moved(e31, B31, d[2:])
            rn, xn, En = _evaluate(R, na[None], nb[None])
            fn = float(rn[0] @ rn[0])
            if fn <= f:
                small = f - fn <= TOLERANCE * f or float(d @ d) < TOLERANCE
                e21, e31, r, x, E, f = na, nb, rn, xn, En, fn
                mu = max(mu / 10, 1e-12)
                accepted = True
                converged = small
                break
            mu *= 10
        if not accepted or converged or f == 0.0:
            converged = True
            break
    t = (E[0] @ x[0]).reshape(3, 3, 3)
    X = _tangent(e21) @ x[0, :6].reshape(3, 2).T               # X[:, n] = sum_k x[n, k] b_k
    Y = x[0, 6:].reshape(3, 3).T                                 # Y[:, n] = sum_j x[n, j] f_j
    P = np.stack([np.eye(3, 4), np.column_stack([X, e21]), np.column_stack([Y, e31])])
    return AlgebraicSolution(tensor=t, cameras=P, e21=e21, e31=e31, error=math.sqrt(f),
                             iterations=it, converged=converged)
