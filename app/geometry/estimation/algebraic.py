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
from .linear import complement_basis

MAX_ITERATIONS = 50
STEP = 1e-7                 # forward-difference step on the unit sphere
# LM stops when |r|^2 decreases by less than this fraction (the epipoles are then within about
# its square root, relatively, of the minimum's; the gold standard refines them further), or
# when |r|^2 is at rounding level of |R|^2 (exact data).
TOLERANCE = 1e-10
EXACT = 1e-28


def _tangent(e: Array) -> Array:
    """Orthonormal bases (..., 3, 2) of the planes orthogonal to the unit vectors e (..., 3)."""
    return np.swapaxes(complement_basis(e), -1, -2)


def basis(e21: Array, e31: Array) -> Array:
    """The orthonormal 27x15 matrices E (B, 27, 15) of the tensors with these epipoles (B, 3).

    Slice n of the tensor holds the block n of each part: ``B[:, k] e31^T`` for the 6 columns
    of X, ``-e21 f_j^T`` for the 9 of Y, in the order (n, k) and (n, j).
    """
    b = e21.shape[0]
    B = _tangent(e21)                                               # (b, 3, 2)
    xs = (B[:, :, None, :] * e31[:, None, :, None]).reshape(b, 9, 2)  # [(u, v), k]
    ys = -(e21[:, :, None, None] * np.eye(3)[None, None]).reshape(b, 9, 3)  # [(u, v), j]
    E = np.zeros((b, 27, 15))
    for n in range(3):
        E[:, 9 * n:9 * n + 9, 2 * n:2 * n + 2] = xs
        E[:, 9 * n:9 * n + 9, 6 + 3 * n:9 + 3 * n] = ys
    return E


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
    _, _, vt = np.linalg.svd(RE, full_matrices=False)
    x = vt[:, -1, :]
    r = np.einsum("bij,bj->bi", RE, x)
    return r, x, E


def _with_jacobian(R: Array, e21: Array, e31: Array
                   ) -> tuple[Array, Array, Array, Array, Array, Array]:
    """r (27,), x (15,), E (27, 15) at the epipoles, the forward-difference Jacobian (27, 4)
    of r over the tangent steps of e21 then e31 (one batch of 5 evaluations), and the two
    tangent bases (3, 2) it stepped along."""
    B21, B31 = _tangent(e21), _tangent(e31)
    steps = np.zeros((5, 4))
    steps[1:] = STEP * np.eye(4)
    a = e21[None] + steps[:, :2] @ B21.T
    b = e31[None] + steps[:, 2:] @ B31.T
    a /= np.sqrt(np.einsum("ij,ij->i", a, a))[:, None]
    b /= np.sqrt(np.einsum("ij,ij->i", b, b))[:, None]
    rd, xd, Ed = _evaluate(R, a, b)
    # the sign of each singular vector is free: align the displaced ones with the first
    sign = np.where(xd[1:] @ xd[0] < 0, -1.0, 1.0)
    J = (rd[1:] * sign[:, None] - rd[0]).T / STEP
    return rd[0], xd[0], Ed[0], J, B21, B31


def _moved(e: Array, Bt: Array, d: Array) -> Array:
    out = e + Bt @ d
    res: Array = out / math.sqrt(float(out @ out))
    return res


def algebraic_solution(R: Array, T0: Array, *, deadline: float | None = None,
                       max_iterations: int = MAX_ITERATIONS,
                       tolerance: float = TOLERANCE) -> AlgebraicSolution:
    """Minimise the algebraic error |R t| over trifocal tensors t, from the epipoles of T0.

    Parameters
    ----------
    R : array, shape (K, 27)
        The linear system (or its triangular factor), in normalised coordinates.
    T0 : array, shape (3, 3, 3)
        The linear estimate whose epipoles start the iteration.
    deadline : float, optional
        A ``time.monotonic()`` value; DeadlineExceeded is raised past it.
    tolerance : float
        LM stops when |r|^2 decreases by less than this fraction in a step.
    """
    if R.shape[0] > 27:
        R = np.asarray(np.linalg.qr(R, mode="r"))
    e21, e31 = epipoles_from_tensor(T0)
    e21, e31 = np.asarray(e21, dtype=np.float64), np.asarray(e31, dtype=np.float64)
    mu = 1e-3
    scale = float(np.sum(R * R))
    r, x, E, J, B21, B31 = _with_jacobian(R, e21, e31)
    f = float(r @ r)
    converged = False
    it = 0
    for it in range(1, max_iterations + 1):  # noqa: B007
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("algebraic estimation")
        g = J.T @ r
        H = J.T @ J
        accepted = False
        while mu < 1e16:
            d = np.linalg.solve(H + mu * np.diag(np.diag(H) + 1e-300), -g)
            na, nb = _moved(e21, B21, d[:2]), _moved(e31, B31, d[2:])
            # the trial point and the displaced points of its Jacobian in one batch: when the
            # step is taken (the usual case) the next iteration needs no other evaluation
            rn, xn, En, Jn, Bn21, Bn31 = _with_jacobian(R, na, nb)
            fn = float(rn @ rn)
            if fn <= f:
                small = (f - fn <= tolerance * f or float(d @ d) < 1e-20
                         or fn <= EXACT * scale)
                e21, e31, r, x, E, J, f = na, nb, rn, xn, En, Jn, fn
                B21, B31 = Bn21, Bn31
                mu = max(mu / 10, 1e-12)
                accepted = True
                converged = small
                break
            mu *= 10
        if not accepted or converged or f == 0.0:
            converged = True
            break
    t = (E @ x).reshape(3, 3, 3)
    X = B21 @ x[:6].reshape(3, 2).T               # X[:, n] = sum_k x[n, k] b_k
    Y = x[6:].reshape(3, 3).T                                 # Y[:, n] = sum_j x[n, j] f_j
    P = np.stack([np.eye(3, 4), np.column_stack([X, e21]), np.column_stack([Y, e31])])
    return AlgebraicSolution(tensor=t, cameras=P, e21=e21, e31=e31, error=math.sqrt(f),
                             iterations=it, converged=converged)
