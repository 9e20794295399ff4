"""Distance to the manifold of trifocal tensors, and the nearest trifocal tensor.

Every tensor of the form ``T[n] = X[:, n] b^T - a Y[:, n]^T`` is trifocal (Definition 1, with
the sign of docs/conventions.md §1), so for fixed epipoles (a, b) = (e21, e31) the trifocal
tensors form a linear space whose orthogonal complement is ``{N : a^T N[n] = 0, N[n] b = 0}``.
The least-squares residual of a unit tensor against that space is therefore
``R[n] = Q_a T[n] Q_b`` with ``Q_x = I - x x^T``, and

    distance(T)^2 = min over unit a, b of  sum_n |Q_a T[n] Q_b|^2,

a nonlinear least-squares problem in the four degrees of freedom of the epipoles, the other 14
of the 18-dimensional manifold (X, Y up to gauge, and scale) being eliminated exactly (variable
projection). It is solved by a damped Newton method on the two spheres, batched over tensors,
from the decomposition's epipoles. Tensors far from the manifold start again from two
directions b of a search over a grid, for each of which the least objective over a is known
in closed form (``_grid_starts``), so that they do not stop in a poor local minimum; from
there a damped Newton method in b alone minimises that closed form (``_direction_newton``).

The derivatives come in closed form from 3x3 quantities. For unit a, b,
``f = |T|^2 - a^T A a - b^T B b + sum_n c_n^2`` with ``A = sum_n T_n T_n^T``,
``B = sum_n T_n^T T_n`` and ``c_n = a^T T_n b = x^T S_n x / 2``, where x = (a, b) and
``S_n = [[0, T_n], [T_n^T, 0]]``, whose gradient is ``Z_n = S_n x = (T_n b, T_n^T a)``. With
``N = -blockdiag(A, B)``, half the gradient in R^6 is ``g = N x + sum_n c_n Z_n`` and half the
Hessian ``N + sum_n (Z_n Z_n^T + c_n S_n)``; the Gauss-Newton matrix (J^T J of the residual) is
``N + sum_n Z_n Z_n^T`` with the signs of its diagonal blocks flipped. On S^2 x S^2 both act
on the tangent space through the projector P, plus ``diag(s_a I, s_b I)`` with
``s = -x . g`` per sphere. The objective itself is always evaluated from R, which keeps its
relative accuracy when f is tiny.

Far from a minimum the steps are Levenberg-Marquardt (Gauss-Newton, as the optimiser always
was, so that it settles in the same minima); once a step is shorter than ``SWITCH`` (or from
the start when ``f <= NEAR``, a distance below 1e-3) they are Newton steps, which converge
quadratically. A Newton step too short for the cubic remainder of the model to undo
its predicted decrease is taken without evaluating f, and so is the last step, whose
predicted decrease is negligible: from the decomposition's epipoles a tensor with noise 1e-6
takes two iterations.
"""

from __future__ import annotations

import math
import operator
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import _kernels as _k
from ._arrays import Array, some
from ._sym3 import PAIRS as _PAIRS
from ._sym3 import (
    eigenvector,
    eigenvector_one,
    largest_eigenvalue,
    largest_eigenvalue_one,
    symmetric,
)
from .decompose import (
    NullLines,
    canonical_cameras,
    common_points_one,
    epipoles_from_null_lines,
    epipoles_from_tensor,
)
from .errors import DeadlineExceeded

MAX_ITERATIONS = 100
# Tensors this close to the manifold converge from the decomposition's epipoles; farther ones
# are restarted from more points (a test compares with 30 random starts over all 24 camera
# parameters).
RESTART_ABOVE = 1e-3
# Converged when a step would lower f/2 by at most PRED_TOL f (or is shorter than 1e-12).
PRED_TOL = 1e-12
# Newton steps from the start for f <= NEAR, otherwise after a Gauss-Newton step shorter than
# SWITCH (larger values reach other, sometimes poorer, minima from far starts).
NEAR = 1e-6
SWITCH = 1e-2
NEWTON_MU = 1e-12
# Along a step d the remainder of the quadratic model of f is below about 6 |d|^3 for a unit
# tensor (f is a trigonometric polynomial of degree 4 along great circles, with values in
# [0, 1]); a Newton step with CUBIC |d|^3 <= its predicted decrease is taken unevaluated.
CUBIC = 100.0
# The batched loop hands its last items to the one-tensor loop once at most this many iterate
# (and a batch this small goes there whole): an iteration of the batched loop over a few items
# costs 110-150 us, one of the one-tensor loop about 30 (near tensors take two or three).
HAND_OFF = 6
# Steps over at least this many items are solved by ``_lu`` across the items, fewer by LAPACK.
LU_ITEMS = 128
# Tensors farther than this from the manifold at their starting epipoles (|residual| there)
# run from the grid's starts instead (nearest_trifocal).
EARLY_RESTART = 0.1
# The batched loop evaluates f from its closed form when f is over this for every item.
CLOSED_FORM_ABOVE = 1e-3
# nearest_trifocal runs the optimiser over blocks of at most this many tensors.
DISTANCE_BLOCK = 32768

_EYE = np.eye(3)


@dataclass(frozen=True)
class Projection:
    distance: Array     # (...): |T - T*| for the unit tensor T: the sine of the angle
    nearest: Array      # (..., 3, 3, 3): T*, the nearest trifocal tensor at the scale of T
    cameras: Array | None   # (..., 3, 3, 4): canonical witness cameras of T* (or not asked)
    epipoles: tuple[Array, Array]  # (e21, e31) of T*
    converged: Array    # (...)
    iterations: Array   # (...)


def _projector(x: Array) -> Array:
    out: Array = _EYE - x[..., :, None] * x[..., None, :]
    return out


def residual(T: Array, a: Array, b: Array) -> Array:
    """``Q_a T[n] Q_b`` for unit a, b: the part of T no tensor with these epipoles explains."""
    out: Array = _projector(a)[..., None, :, :] @ T @ _projector(b)[..., None, :, :]
    return out


def _hemisphere(count: int) -> Array:
    """count unit vectors (count, 3) spread evenly over the half sphere z > 0 (a Fibonacci
    lattice: equal areas, no clusters), which is every direction up to sign."""
    i = np.arange(count) + 0.5
    z = i / count
    phi = i * (math.pi * (3.0 - math.sqrt(5.0)))
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


# The further starts of a far tensor come from the distance minimised over a for each b of a
# grid (``_grid_starts``): GRID_POINTS directions, and a second start at least
# acos(GRID_APART) = 26 degrees from the first (on 2,000 random tensors against a reference
# from 3,000 directions and 8 runs each: 2 poorer minima with these, 9 with the three pairs of
# singular vectors of the unfoldings used before, and a run takes 9 iterations against 16).
GRID_POINTS = 60
GRID_APART = 0.9
_GRID = _hemisphere(GRID_POINTS)
_GRID_CLOSE = np.abs(_GRID @ _GRID.T) >= GRID_APART      # (G, G): within 26 degrees
# The grid is ranked in float32: float32 leaves its values g = tr C - lambda_max(C) within
# some 1e-7 of float64's, and a coarse grid's values differ by far more than that (on 3,000
# random tensors: the same two starts for every one, in 9.8 ms against 17.5); where two are
# that close, either is as good a start for the Newton steps, which run in float64
_GRID32 = _GRID.astype(np.float32)
# the grid's arrays for this many tensors at a time stay in cache (G x 9 floats per tensor)
GRID_ITEMS = 1024


def _grid_starts(T: Array) -> tuple[Array, Array]:
    """Two starting pairs (a, b) for each tensor T (K, 3, 3, 3), as (K, 2, 3) each.

    For fixed unit b, ``sum_n |Q_a T_n Q_b|^2 = tr C - a^T C a`` with
    ``C = sum_n T_n Q_b T_n^T = A - sum_n (T_n b)(T_n b)^T``, least, tr C - lambda_max(C), at
    the top eigenvector of C: so the objective minimised over a is a function of b alone, on
    directions up to sign. It is evaluated on the grid ``_GRID``; the starts are its least
    direction, and the least one at least acos(GRID_APART) from it, each with its best a.
    """
    b, C = _grid_search(T, True)
    a = np.linalg.eigh(C)[1][..., -1]                   # (2, K, 3)
    return np.ascontiguousarray(a.swapaxes(0, 1)), b


def _grid_directions(T: Array) -> Array:
    """The directions b (K, 2, 3) of ``_grid_starts`` alone (``_direction_newton`` finds its
    own a)."""
    return _grid_search(T, False)[0]


def _grid_search(T: Array, with_c: bool) -> tuple[Array, Array]:
    """The directions b (K, 2, 3) of ``_grid_starts`` and, if with_c, C at each (2, K, 3, 3)
    (otherwise an empty array), C to float32's precision."""
    K = T.shape[0]
    G = _GRID.shape[0]
    pick = np.empty((2, K), dtype=np.int64)
    C = np.empty((2, K, 3, 3) if with_c else (0,))
    for lo in range(0, K, GRID_ITEMS):
        hi = min(K, lo + GRID_ITEMS)
        n = hi - lo
        X = np.ascontiguousarray(T[lo:hi].transpose(3, 1, 2, 0),
                                 dtype=np.float32).reshape(3, 9 * n)
        w = (_GRID32 @ X).reshape(G, 3, 3, n)        # w[g, n, u, k] = (T_n b_g)[u]
        A = np.einsum("vnuk,vnwk->uwk", X.reshape(3, 3, 3, n), X.reshape(3, 3, 3, n))
        # the entries c00, c11, c22, c01, c02, c12 of C at each grid direction, (G, n) each
        entries = [A[u, v] - np.einsum("gnk,gnk->gk", w[:, :, u], w[:, :, v])
                   for u, v in _PAIRS]
        g = entries[0] + entries[1] + entries[2] - largest_eigenvalue(entries)   # (G, n)
        first = np.argmin(g, axis=0)
        second = np.argmin(np.where(_GRID_CLOSE[first].T, np.inf, g), axis=0)
        pick[0, lo:hi], pick[1, lo:hi] = first, second
        if with_c:
            items = np.arange(n)
            for s, at in enumerate((first, second)):
                C[s, lo:hi] = np.moveaxis(symmetric([v[at, items] for v in entries]), -1, 0)
    return np.ascontiguousarray(_GRID[pick].swapaxes(0, 1)), C


def _sum_squares(R: Array) -> Array:
    out: Array = np.einsum("knuv,knuv->k", R, R)
    return out


# --- many tensors -------------------------------------------------------------------------
#
# The batched loop keeps the items on the last axis of every array (T as (3, 3, 3, K), the
# point x = (a, b) as (2, 3, K)), so that each numpy call runs over K contiguous items and the
# 3-vectors and 3x3 blocks are its leading axes (with the items first, numpy's inner loops ran
# over 3 or 6 entries, and an iteration cost 2.4 us per item at K = 10,000, against 0.6 us
# now). It computes the quantities of the one-tensor loop below, and solves each step's
# system P (M + D) P + XX in the 4-dimensional tangent space it acts on, as that loop does:
# with E = blockdiag([p q], [r s]) orthonormal tangent bases at a and b, P = E E^T and the
# inverse is E H^-1 E^T + XX, H = E^T (M + D) E (``_Step``).


class _Point:
    """The state at x (2, 3, K): Z (2, 3, 3, K) with Z[0, n] = T_n b and Z[1, n] = T_n^T a
    (the a and b parts of Z_n), c (3, K) with c_n = a . T_n b, and half the gradient
    g6 (2, 3, K) = N x + sum_n c_n Z_n, by sphere."""

    __slots__ = ("Z", "c", "g6", "x")

    def __init__(self, T: Array, AB: Array, x: Array) -> None:
        Z, c = _contractions(T, x)
        self.g6: Array = np.einsum("nk,snuk->suk", c, Z) - np.einsum("suwk,swk->suk", AB, x)
        self.x, self.Z, self.c = x, Z, c

    def residual(self, T: Array) -> Array:
        """``Q_a T_n Q_b`` (3, 3, 3, K) (``_residual_items``)."""
        return _residual_items(T, self.x, self.Z, self.c)

    def objective(self, T: Array, T2: Array) -> Array:
        """f = |R|^2 (K,), for T2 = |T|^2: from the closed form
        ``|T|^2 - sum_n (|T_n b|^2 + |T_n^T a|^2 - c_n^2)`` when it is over CLOSED_FORM_ABOVE
        for every item (its absolute error, of order eps |T|^2, is then at most 1e-12 f),
        otherwise from the residual, which keeps the relative accuracy of a small f."""
        f = _closed_form(T2, self.Z, self.c)
        if np.all(f > CLOSED_FORM_ABOVE):
            return f
        return _sum_squares_items(self.residual(T))

    def take(self, keep: Array) -> None:
        self.x, self.Z, self.c, self.g6 = (_compress(keep, v) for v in (self.x, self.Z,
                                                                        self.c, self.g6))

    def subset(self, keep: Array) -> _Point:
        """A new point of the items where keep (K,) is true."""
        out = object.__new__(_Point)
        out.x, out.Z, out.c, out.g6 = (_compress(keep, v) for v in (self.x, self.Z, self.c,
                                                                     self.g6))
        return out

    def merge(self, take: Array, other: _Point) -> None:
        """This point where take is false, other's where it is true."""
        self.x, self.Z, self.c, self.g6 = (np.where(take, u, v) for u, v in zip(
            (other.x, other.Z, other.c, other.g6), (self.x, self.Z, self.c, self.g6),
            strict=True))


def _residual_items(T: Array, x: Array, Z: Array, c: Array) -> Array:
    """``Q_a T_n Q_b = T_n - a (T_n^T a - c_n b)^T - (T_n b) b^T`` (3, 3, 3, K) for T
    (3, 3, 3, K) at x = (a, b) (2, 3, K), with Z, c of ``_contractions``."""
    a, b = x
    w = Z[1] - c[:, None] * b
    out: Array = a[:, None] * w[:, None]            # two temporaries of T's size, not four
    np.subtract(T, out, out=out)
    out -= Z[0][:, :, None] * b
    return out


def _contractions(T: Array, x: Array) -> tuple[Array, Array]:
    """Z (2, 3, 3, K) with Z[0, n] = T_n b and Z[1, n] = T_n^T a, and c (3, K) with
    c_n = a . T_n b, for T (3, 3, 3, K) at x = (a, b) (2, 3, K)."""
    Z = np.empty((2,) + T.shape[:2] + T.shape[3:])
    np.einsum("nuvk,vk->nuk", T, x[1], out=Z[0])
    np.einsum("nuvk,uk->nvk", T, x[0], out=Z[1])
    c: Array = np.einsum("nuk,uk->nk", Z[0], x[0])
    return Z, c


def _closed_form(T2: Array, Z: Array, c: Array) -> Array:
    """f = |T|^2 - sum_n (|T_n b|^2 + |T_n^T a|^2 - c_n^2) (K,), for T2 = |T|^2 and Z, c
    of ``_contractions``: |Q_a T Q_b|^2 to an absolute error of order eps |T|^2."""
    out: Array = T2 - np.einsum("snuk,snuk->k", Z, Z) + np.einsum("nk,nk->k", c, c)
    return out


def _compress(keep: Array, v: Array) -> Array:
    """The items of v (..., K) where keep (K,) is true, C-contiguous (``v[..., keep]`` puts
    the items first in memory)."""
    out: Array = np.compress(keep, v, axis=-1)
    return out


def _sum_squares_items(R: Array) -> Array:
    out: Array = np.einsum("nuvk,nuvk->k", R, R)
    return out


_AXES_12 = np.eye(3)[1:, :, None]          # e_1, e_2 as (2, 3, 1)


def _tangent_bases(x: Array) -> Array:
    """E (2, 2, 3, K): for each unit vector x[s] (x (2, 3, K)) two unit vectors E[s, 0],
    E[s, 1] with (x[s], E[s, 0], E[s, 1]) orthonormal, as ``_tangent_basis``: the columns
    e_1 - h x_1 / (1 + |x_0|) and e_2 - h x_2 / (1 + |x_0|), h = x + sign(x_0) e_0."""
    x0 = x[:, 0]
    h = x.copy()
    h[:, 0] += np.copysign(1.0, x0)
    xw = x[:, 1:] / (1.0 + np.abs(x0))[:, None]
    out: Array = _AXES_12 - xw[:, :, None] * h[:, None]
    return out


_Factors = tuple[Array, tuple[Array, Array] | None]


def _lu(H: Array) -> _Factors:
    """LU factors of each H[..., k] (4, 4, K): the rows in pivot order with the multipliers
    below the diagonal, and (the items whose rows were exchanged, their order (4, len)), or
    None where none were.

    Without row exchanges where every pivot that gives is positive: then H is positive
    definite (its pivots are ratios of its leading minors) and elimination is stable without
    them, the usual case for Gauss-Newton matrices and for Newton matrices near a minimum.
    The other items with partial pivoting, as ``_lu_one`` (the first of equal pivots).
    Raises LinAlgError on a zero pivot, as np.linalg.solve did over a batch.
    """
    size = H.shape[0]
    a = H.copy()
    with np.errstate(divide="ignore", invalid="ignore"):    # items with a zero pivot:
        for k in range(size - 1):                           # pivoted below
            m = a[k + 1:, k] / a[k, k]
            a[k + 1:, k] = m
            a[k + 1:, k + 1:] -= m[:, None] * a[k, k + 1:]
    definite = np.all(a.reshape((size * size,) + a.shape[2:])[::size + 1] > 0, axis=0)
    if np.all(definite):
        return a, None
    other = np.flatnonzero(~definite)
    a[..., other], order = _lu_pivoted(np.take(H, other, axis=-1))
    return a, (other, order)


def _lu_pivoted(H: Array) -> tuple[Array, Array]:
    """``_lu`` with partial pivoting for every item."""
    a = H
    size, K = a.shape[0], a.shape[-1]
    order = np.broadcast_to(np.arange(size)[:, None], (size, K))
    items = np.arange(K)
    for k in range(size - 1):
        p = np.argmax(np.abs(a[k:, k]), axis=0)
        if p.any():
            perm = np.broadcast_to(np.arange(size)[:, None], (size, K)).copy()
            perm[k] = p + k
            perm[p + k, items] = k
            a = np.take_along_axis(a, perm[:, None], axis=0)
            order = np.take_along_axis(order, perm, axis=0)
        if not np.all(a[k, k]):
            raise np.linalg.LinAlgError("Singular matrix")
        m = a[k + 1:, k] / a[k, k]
        a[k + 1:, k] = m
        a[k + 1:, k + 1:] -= m[:, None] * a[k, k + 1:]
    if not np.all(a[-1, -1]):
        raise np.linalg.LinAlgError("Singular matrix")
    return a, order


def _lu_solve(factors: _Factors, y: Array) -> Array:
    """x (4, K) with H x = y (4, K) from ``_lu(H)``."""
    r, pivoted = factors
    if pivoted is not None:
        other, order = pivoted
        y = y.copy()
        y[:, other] = np.take_along_axis(y[:, other], order, axis=0)
    y0, y1, y2, y3 = y
    y1 = y1 - r[1, 0] * y0
    y2 = y2 - (r[2, 0] * y0 + r[2, 1] * y1)
    y3 = (y3 - (r[3, 0] * y0 + r[3, 1] * y1 + r[3, 2] * y2)) / r[3, 3]
    y2 = (y2 - r[2, 3] * y3) / r[2, 2]
    y1 = (y1 - r[1, 2] * y2 - r[1, 3] * y3) / r[1, 1]
    y0 = (y0 - r[0, 1] * y1 - r[0, 2] * y2 - r[0, 3] * y3) / r[0, 0]
    return np.stack([y0, y1, y2, y3])


class _Step:
    """The 4x4 matrix H = E^T (M + diag(s + damp)) E of each item's step in the tangent
    space at x (``_StepOne``), factored. newton (K,) picks the Newton matrix
    ``N + sum_n (Z_n Z_n^T + c_n S_n)``, otherwise Gauss-Newton's ``N + sum_n Z_n Z_n^T``
    with its diagonal blocks negated; diag (2, K) is s + damp for each sphere."""

    __slots__ = ("E", "H", "factors", "x")

    def __init__(self, pt: _Point, T: Array, AB: Array, newton: Array, diag: Array) -> None:
        x = pt.x
        E = _tangent_bases(x)
        K = x.shape[-1]
        # the tangent coordinates of the Z_n, z (4, 3, K), and their Gram matrix
        z = np.einsum("snuk,siuk->sink", pt.Z, E).reshape((4, 3, K))
        H = np.einsum("ink,jnk->ijk", z, z)
        # N = -blockdiag(A, B) in the bases: the forms E[s]^T AB[s] E[s] (2, 2, 2, K)
        F = np.einsum("siuk,suwk,sjwk->sijk", E, AB, E, optimize=False)
        sign = np.where(newton, 1.0, -1.0)
        H[:2, :2] -= F[0]
        H[2:, 2:] -= F[1]
        H[:2, :2] *= sign
        H[2:, 2:] *= sign
        if newton.any():            # S_n's block sum_n c_n T_n, in the bases
            C = np.einsum("nk,nuvk->uvk", pt.c, T)
            FC = np.einsum("iuk,uvk,jvk->ijk", E[0], C, E[1], optimize=False)
            FC *= newton
            H[:2, 2:] += FC
            H[2:, :2] += FC.swapaxes(0, 1)
        flat = H.reshape((16, K))
        flat[0:6:5] += diag[0]
        flat[10:16:5] += diag[1]
        # over few items one LAPACK call costs less than the numpy calls of _lu
        self.factors = _lu(H) if K >= LU_ITEMS else None
        self.x, self.E, self.H = x, E, H

    def take(self, keep: Array) -> None:
        """Only the items where keep (K,) is true, as ``_Point.take``."""
        self.x, self.E, self.H, self.factors = self._kept(keep)

    def subset(self, keep: Array) -> _Step:
        """A new step of the items where keep (K,) is true."""
        out = object.__new__(_Step)
        out.x, out.E, out.H, out.factors = self._kept(keep)
        return out

    def _kept(self, keep: Array) -> tuple[Array, Array, Array, _Factors | None]:
        x, E, H = (_compress(keep, v) for v in (self.x, self.E, self.H))
        if self.factors is None:
            return x, E, H, None
        r, pivoted = self.factors
        if pivoted is not None:
            other, order = pivoted
            kept = keep[other]
            place = np.cumsum(keep) - 1              # the kept items' new indices
            pivoted = (place[other[kept]], order[:, kept]) if kept.any() else None
        return x, E, H, (_compress(keep, r), pivoted)

    def _solve(self, rhs: Array) -> Array:
        """H^-1 rhs (4, K)."""
        if self.factors is None:
            out: Array = np.linalg.solve(self.H.transpose(2, 0, 1), rhs.T[..., None])[..., 0].T
            return out
        return _lu_solve(self.factors, rhs)

    def step(self, g6: Array) -> tuple[Array, Array, Array]:
        """At its own x: d = -E H^-1 E^T g6 (2, 3, K) (E^T g6 = E^T P g6), |d|^2 and P g6 . d
        (K,), the last two from the tangent coordinates y = -H^-1 E^T g6 (E orthonormal)."""
        K = g6.shape[-1]
        rhs = np.einsum("siuk,suk->sik", self.E, g6).reshape((4, K))
        y = self._solve(rhs)
        d = np.einsum("sik,siuk->suk", y.reshape((2, 2, K)), self.E)
        np.negative(d, out=d)
        return d, np.einsum("ik,ik->k", y, y), -np.einsum("ik,ik->k", rhs, y)

    def solve(self, g: Array) -> tuple[Array, Array, Array]:
        """d = -(E H^-1 E^T + XX) g (2, 3, K) for any g (2, 3, K), |d|^2 and g . d (K,): the
        chord, this step's matrix at the next point."""
        x, E = self.x, self.E
        K = x.shape[-1]
        y = self._solve(np.einsum("siuk,suk->sik", E, g).reshape((4, K)))
        d = np.einsum("sik,siuk->suk", y.reshape((2, 2, K)), E)
        d += np.einsum("suk,suk->sk", x, g)[:, None] * x
        np.negative(d, out=d)
        dd = d.reshape((6, K))
        return d, np.einsum("ik,ik->k", dd, dd), np.einsum("ik,ik->k", g.reshape((6, K)), dd)

def _retract(x: Array, d: Array) -> Array:
    """(unit(a + d_a), unit(b + d_b)) for x, d (2, 3, K)."""
    y = x + d
    y /= np.sqrt(np.einsum("suk,suk->sk", y, y))[:, None]
    return y


def _negligible(step2: Array, pred: Array, f: Array) -> Array:
    out: Array = (step2 <= 1e-24) | ((pred >= 0) & (pred <= PRED_TOL * f))
    return out


def _levenberg_marquardt_few(T: Array, a: Array, b: Array, max_iter: int,
                             deadline: float | None
                             ) -> tuple[Array, Array, Array, Array, Array, Array]:
    """``_levenberg_marquardt`` of a few items, each by the one-tensor loop."""
    ends = [_levenberg_marquardt_one(t, [*u, *v], max_iter, deadline)
            for t, u, v in zip(T, a.tolist(), b.tolist(), strict=True)]
    x = np.array([e[0] for e in ends]).reshape((-1, 2, 3))
    R = np.array([e[4] for e in ends]).reshape((-1, 3, 3, 3))
    return (x[:, 0], x[:, 1], _sum_squares(R), np.array([e[2] for e in ends], dtype=bool),
            np.array([e[3] for e in ends], dtype=np.int64), R)


class _Run:
    """The batched loop's items and their state: indices idx into the outputs, the tensors T
    (3, 3, 3, K), |T|^2, AB, f, the damping (mu, newton, radius), the point pt, done, and the
    chord (the factored matrix of the last step, taken unevaluated) with the length of the
    steps since it was made (reach)."""

    __slots__ = ("AB", "T", "T2", "chord", "done", "f", "idx", "mu", "newton", "pt", "radius",
                 "reach")

    def __init__(self, idx: Array, T: Array, T2: Array, AB: Array, f: Array, mu: Array,
                 newton: Array, radius: Array, pt: _Point, done: Array,
                 chord: _Step | None, reach: Array) -> None:
        self.idx, self.T, self.T2, self.AB, self.f = idx, T, T2, AB, f
        self.mu, self.newton, self.radius, self.pt, self.done = mu, newton, radius, pt, done
        self.chord, self.reach = chord, reach

    def keep(self, keep: Array) -> None:
        """Only the items where keep (K,) is true from now on."""
        self.idx, self.T, self.T2, self.AB, self.f, self.mu, self.newton, self.radius, \
            self.done, self.reach = (_compress(keep, v) for v in (
                self.idx, self.T, self.T2, self.AB, self.f, self.mu, self.newton, self.radius,
                self.done, self.reach))
        self.pt.take(keep)
        if self.chord is not None:
            self.chord.take(keep)

    def split(self, part: Array, pt: _Point, done: Array, chord: _Step | None,
              reach: Array) -> _Run:
        """A run of the items where part (K,) is true, at pt, done, chord and reach given for
        those items; this run keeps the others."""
        idx, T, T2, AB, f, mu, newton, radius = (
            _compress(part, v) for v in (self.idx, self.T, self.T2, self.AB, self.f, self.mu,
                                         self.newton, self.radius))
        sub = _Run(idx, T, T2, AB, f, mu, newton, radius, pt, done, chord, reach)
        self.keep(~part)
        return sub


def _lm_loop(run: _Run, start: int, out: tuple[Array, Array, Array], max_iter: int,
             deadline: float | None, hand_off: int) -> None:
    """The iterations of ``_levenberg_marquardt`` from ``start`` for the items of run, each
    written to out = (x, converged, iterations) as it ends.

    As in the one-tensor loop, an item whose Newton step was taken unevaluated goes on with
    that step's matrix (a chord) while the chord's steps stay short enough, and makes a new
    one in the iteration where they do not: the items that part ways with the others go on in
    a loop of their own (near the manifold one matrix then serves most tensors to the end,
    where a batch that had to agree made two or three)."""
    x_out, conv_out, its_out = out
    for it in range(start, max_iter + 1):
        pt, done = run.pt, run.done
        ndone = np.count_nonzero(done)
        if ndone == run.idx.size:
            x_out[..., run.idx], conv_out[run.idx], its_out[run.idx] = pt.x, True, it
            return
        if ndone:
            di = run.idx[done]
            x_out[..., di], conv_out[di], its_out[di] = pt.x[..., done], True, it
            run.keep(~done)
            pt = run.pt
        idx, T, T2, AB, f = run.idx, run.T, run.T2, run.AB, run.f
        mu, newton, radius = run.mu, run.newton, run.radius
        if it == max_iter:
            x_out[..., idx], its_out[idx] = pt.x, it
            return
        if idx.size <= hand_off and run.chord is None:
            for j, i in enumerate(idx.tolist()):
                xj, _, conv_out[i], its_out[i], _, _ = _levenberg_marquardt_one(
                    T[..., j], pt.x[..., j].ravel().tolist(), max_iter, deadline,
                    (float(mu[j]), bool(newton[j]), float(radius[j])), it)
                x_out[..., i] = np.reshape(xj, (2, 3))
            return
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("the distance computation ran past the request deadline")
        k = idx.size
        s = -np.einsum("suk,suk->sk", pt.g6, pt.x)          # (s_a, s_b)
        chord = run.chord
        if chord is not None:
            # the last step was a short Newton step taken unevaluated: the Hessian has hardly
            # changed. The chord's step is taken unevaluated too where the Hessian's change
            # along the steps since (about 32 reach) and the cubic remainder cannot undo its
            # predicted decrease, as in the one-tensor loop
            d, step2, gd = chord.solve(pt.g6 + s[:, None] * pt.x)     # P g6
            pred = 0.5 * (NEWTON_MU * step2 - gd)
            final = _negligible(step2, pred, f)
            length = np.sqrt(step2)
            go = final | (CUBIC * step2 * (length + run.reach) <= pred)
            ngo = np.count_nonzero(go)
            if ngo < k:
                # the others make a new matrix, in this iteration, in a loop of their own
                rest = ~go
                sub = run.split(rest, run.pt.subset(rest), np.zeros(k - ngo, dtype=bool), None,
                                np.zeros(k - ngo))
                _lm_loop(sub, it, out, max_iter, deadline, hand_off)
                if not ngo:
                    return
                d, final, length = _compress(go, d), final[go], length[go]
                pt = run.pt
            xn = _retract(pt.x, d)
            if np.count_nonzero(final) == ngo:
                pt.x, run.done = xn, final
            else:
                run.pt, run.done, run.reach = _Point(run.T, run.AB, xn), final, run.reach + length
            continue
        # mu times trace(J^T J) / 4 = (s_a + s_b + f) / 2, as the optimiser always did
        damp = np.where(newton, NEWTON_MU, mu * ((s[0] + s[1] + f) / 2))
        step = _Step(pt, T, AB, newton, s + damp)
        d, step2, gd = step.step(pt.g6)
        # the decrease of f/2 the model predicts: -(g.d + d^T H d / 2), H d = -g - damp d
        pred = 0.5 * (damp * step2 - gd)
        final = _negligible(step2, pred, f)
        xn = _retract(pt.x, d)
        nfinal = np.count_nonzero(final)
        if nfinal == k:
            pt.x, run.done = xn, final
            continue
        blind = final | (newton & (CUBIC * step2 * np.sqrt(step2) <= pred))
        ptn = _Point(T, AB, xn)
        nblind = np.count_nonzero(blind)
        if nblind == k:
            run.pt, run.done = ptn, final
            run.chord, run.reach = step, np.sqrt(step2)
            continue
        ride = blind & ~final
        if ride.any():
            # taken unevaluated: these go on with this step's matrix, in a loop of their own
            sub = run.split(ride, ptn.subset(ride), np.zeros(np.count_nonzero(ride), bool),
                            step.subset(ride), np.sqrt(step2[ride]))
            _lm_loop(sub, it + 1, out, max_iter, deadline, hand_off)
            keep = ~ride
            ptn.take(keep)
            step2, final, blind = step2[keep], final[keep], blind[keep]
            idx, T, T2, AB, f = run.idx, run.T, run.T2, run.AB, run.f
            mu, newton, radius, pt = run.mu, run.newton, run.radius, run.pt
        fn = ptn.objective(T, T2)
        better = fn < f
        take = better | blind
        if np.all(take):
            run.pt, run.f = ptn, fn
        else:
            pt.merge(take, ptn)
            run.f = np.where(take, fn, f)
        run.mu = np.where(newton, mu, np.where(better, np.maximum(mu / 3, 1e-12), mu * 4))
        # a Newton step that failed: back to Gauss-Newton until the steps are 10x shorter
        run.radius = np.where(newton & ~take, radius * 1e-2, radius)
        run.newton = take & (newton | (step2 <= radius))
        run.done = final | (run.f <= 1e-30) | (run.mu > 1e12)


def _levenberg_marquardt(T: Array, a: Array, b: Array, max_iter: int, deadline: float | None,
                         hand_off: int = HAND_OFF
                         ) -> tuple[Array, Array, Array, Array, Array, Array]:
    """Batched damped Newton over (a, b) on S^2 x S^2. T (K, 3, 3, 3); a, b (K, 3).

    Once at most ``hand_off`` items iterate (and no chord step is pending) each goes on in
    the one-tensor loop from its state (``_lm_loop``). Returns a, b, f, converged, iterations
    and the residual R (K, 3, 3, 3) at (a, b), with ``f = |R|^2``.
    """
    K = T.shape[0]
    if K <= hand_off:
        return _levenberg_marquardt_few(T, a, b, max_iter, deadline)
    T = np.ascontiguousarray(np.moveaxis(T, 0, -1))      # (3, 3, 3, K)
    # A = sum_n T_n T_n^T and B = sum_n T_n^T T_n, (2, 3, 3, K)
    AB = np.stack([np.einsum("nuvk,nwvk->uwk", T, T), np.einsum("nuvk,nuwk->vwk", T, T)])
    x_out = np.stack([a.T, b.T])                                  # (2, 3, K)
    out = (x_out, np.zeros(K, dtype=bool), np.zeros(K, dtype=np.int64))
    pt = _Point(T, AB, x_out.copy())
    T2 = _sum_squares_items(T)
    f = pt.objective(T, T2)
    # mu: Levenberg-Marquardt damping of Gauss-Newton steps; newton: the next step is a
    # Newton step; radius: the squared Gauss-Newton step that switches to Newton
    run = _Run(np.arange(K), T, T2, AB, f, np.full(K, 1e-3), f <= NEAR, np.full(K, SWITCH ** 2),
               pt, f <= 1e-30, None, np.zeros(K))
    _lm_loop(run, 0, out, max_iter, deadline, hand_off)
    R = np.moveaxis(_residual_items(T, x_out, *_contractions(T, x_out)), -1, 0)
    return x_out[0].T, x_out[1].T, _sum_squares(R), out[1], out[2], R


# --- one tensor ---------------------------------------------------------------------------
#
# A request checks one tensor, and over one tensor each numpy call costs more than its
# arithmetic (inside the server several times more: its caches are the HTTP stack's). The
# loop below is ``_levenberg_marquardt`` for K = 1 on Python floats: the same quantities
# (A, B, Z_n = (T_n b, T_n^T a), c_n, the Newton and Gauss-Newton matrices in the tangent
# bases) written out for 3-vectors and 3x3 blocks, and the masks and gathers replaced by
# branches. It takes the same steps (a test compares it with the batched loop on every kind of
# tensor), and the batched loop hands it its last few items. After a step taken unevaluated
# both go on with that step's factored matrix (a chord) while the chord's steps stay as short
# (one tensor with noise 1e-6: 75-81 us against 99-103 with a second matrix).

_Vec = list[float]
_Mat = list[list[float]]


def _dot3(x: Sequence[float], y: Sequence[float]) -> float:
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]


class _TensorOne:
    """One tensor as Python floats: t (27, [n][u][v]), its rows T_n[u] and columns
    T_n[:, v] as 9 triples each (index 3 n + u, 3 n + v), and A = sum_n T_n T_n^T,
    B = sum_n T_n^T T_n as 3x3 lists."""

    __slots__ = ("A", "B", "cols", "rows", "t")

    def __init__(self, T: Array) -> None:
        t: _Vec = T.reshape(27).tolist()
        self.t = t
        self.rows = [(t[k], t[k + 1], t[k + 2]) for k in range(0, 27, 3)]
        self.cols = [(t[k], t[k + 3], t[k + 6]) for k in (0, 1, 2, 9, 10, 11, 18, 19, 20)]
        # A[u][w] sums T[n][u][v] T[n][w][v] over (n, v), B[v][w] T[n][u][v] T[n][u][w]
        # over (n, u): dot products of 9-vectors
        au = [t[3 * u:3 * u + 3] + t[9 + 3 * u:12 + 3 * u] + t[18 + 3 * u:21 + 3 * u]
              for u in range(3)]
        bv = [t[v::3] for v in range(3)]
        self.A = _gram(au)
        self.B = _gram(bv)


def _gram(v: list[_Vec]) -> _Mat:
    """The 3x3 matrix of dot products of three vectors."""
    d01 = sum(map(operator.mul, v[0], v[1]))
    d02 = sum(map(operator.mul, v[0], v[2]))
    d12 = sum(map(operator.mul, v[1], v[2]))
    return [[sum(map(operator.mul, v[0], v[0])), d01, d02],
            [d01, sum(map(operator.mul, v[1], v[1])), d12],
            [d02, d12, sum(map(operator.mul, v[2], v[2]))]]


class _PointOne:
    """The state of the one-tensor loop at x = (a, b): tb[3 n + u] = (T_n b)[u],
    ta[3 n + v] = (T_n^T a)[v], c[n] = a . T_n b, and half the gradient
    g6 = N x + sum_n c_n Z_n, by sphere."""

    __slots__ = ("a", "b", "c", "g6a", "g6b", "ta", "tb")

    def __init__(self, ten: _TensorOne, x: _Vec) -> None:
        a0, a1, a2, b0, b1, b2 = x
        tb = [r0 * b0 + r1 * b1 + r2 * b2 for r0, r1, r2 in ten.rows]
        ta = [a0 * r0 + a1 * r1 + a2 * r2 for r0, r1, r2 in ten.cols]
        c0 = a0 * tb[0] + a1 * tb[1] + a2 * tb[2]
        c1 = a0 * tb[3] + a1 * tb[4] + a2 * tb[5]
        c2 = a0 * tb[6] + a1 * tb[7] + a2 * tb[8]
        (A00, A01, A02), (A10, A11, A12), (A20, A21, A22) = ten.A
        (B00, B01, B02), (B10, B11, B12), (B20, B21, B22) = ten.B
        self.g6a = [c0 * tb[0] + c1 * tb[3] + c2 * tb[6] - (A00 * a0 + A01 * a1 + A02 * a2),
                    c0 * tb[1] + c1 * tb[4] + c2 * tb[7] - (A10 * a0 + A11 * a1 + A12 * a2),
                    c0 * tb[2] + c1 * tb[5] + c2 * tb[8] - (A20 * a0 + A21 * a1 + A22 * a2)]
        self.g6b = [c0 * ta[0] + c1 * ta[3] + c2 * ta[6] - (B00 * b0 + B01 * b1 + B02 * b2),
                    c0 * ta[1] + c1 * ta[4] + c2 * ta[7] - (B10 * b0 + B11 * b1 + B12 * b2),
                    c0 * ta[2] + c1 * ta[5] + c2 * ta[8] - (B20 * b0 + B21 * b1 + B22 * b2)]
        self.a, self.b, self.tb, self.ta, self.c = [a0, a1, a2], [b0, b1, b2], tb, ta, [c0, c1, c2]

    def residual(self, t: _Vec) -> _Vec:
        """``_Point.residual``: Q_a T_n Q_b = T_n - a (T_n^T a - c_n b)^T - (T_n b) b^T, flat."""
        a0, a1, a2 = self.a
        b0, b1, b2 = self.b
        ta, tb = self.ta, self.tb
        out: _Vec = []
        for n in range(3):
            cn, k = self.c[n], 3 * n
            w0, w1, w2 = ta[k] - cn * b0, ta[k + 1] - cn * b1, ta[k + 2] - cn * b2
            q0, q1, q2 = tb[k], tb[k + 1], tb[k + 2]
            i = 9 * n
            out += [t[i] - a0 * w0 - q0 * b0, t[i + 1] - a0 * w1 - q0 * b1,
                    t[i + 2] - a0 * w2 - q0 * b2, t[i + 3] - a1 * w0 - q1 * b0,
                    t[i + 4] - a1 * w1 - q1 * b1, t[i + 5] - a1 * w2 - q1 * b2,
                    t[i + 6] - a2 * w0 - q2 * b0, t[i + 7] - a2 * w1 - q2 * b1,
                    t[i + 8] - a2 * w2 - q2 * b2]
        return out

    def gradient(self) -> _Vec:
        """g = P g6, the tangent part of half the gradient."""
        a, b, ga, gb = self.a, self.b, self.g6a, self.g6b
        pa, pb = _dot3(a, ga), _dot3(b, gb)
        return [ga[0] - a[0] * pa, ga[1] - a[1] * pa, ga[2] - a[2] * pa,
                gb[0] - b[0] * pb, gb[1] - b[1] * pb, gb[2] - b[2] * pb]

    def cameras(self) -> list[_Mat]:
        """The canonical cameras of T - R at x, as nested lists (3, 3, 4): P1 = [I|0],
        P2 = [T_n b | a], P3 = [-Q_b T_n^T a | b] (the columns of T* = T - R are those of T,
        as R b = 0 and R^T a = 0)."""
        a, b, tb, ta, c = self.a, self.b, self.tb, self.ta, self.c
        return [[[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]],
                [[tb[u], tb[3 + u], tb[6 + u], a[u]] for u in range(3)],
                [[b[v] * c[0] - ta[v], b[v] * c[1] - ta[3 + v], b[v] * c[2] - ta[6 + v], b[v]]
                 for v in range(3)]]


def _sum_squares_floats(r: _Vec) -> float:
    out: float = sum(map(operator.mul, r, r))
    return out


def _tangent_basis(x: _Vec) -> tuple[_Vec, _Vec]:
    """Two unit vectors p, q with (x, p, q) orthonormal, for unit x: the second and third
    columns of the Householder reflection I - h h^T / (1 + |x_0|), h = x + sign(x_0) e_0,
    which maps e_0 to -sign(x_0) x (1 + |x_0| >= 1: no cancellation)."""
    x0, x1, x2 = x
    w = 1.0 / (1.0 + abs(x0))
    h0w = (x0 + math.copysign(1.0, x0)) * w
    w1, w2 = x1 * w, x2 * w
    return [-h0w * x1, 1.0 - x1 * w1, -x2 * w1], [-h0w * x2, -x2 * w1, 1.0 - x2 * w2]


def _form(X: _Mat, u: _Vec, v: _Vec) -> float:
    """u^T X v for 3x3 X."""
    return (u[0] * (X[0][0] * v[0] + X[0][1] * v[1] + X[0][2] * v[2])
            + u[1] * (X[1][0] * v[0] + X[1][1] * v[1] + X[1][2] * v[2])
            + u[2] * (X[2][0] * v[0] + X[2][1] * v[1] + X[2][2] * v[2]))


class _StepOne:
    """The 4x4 matrix of a step in the tangent space at x, H = E^T (M + diag(s + damp)) E,
    for E = blockdiag([p q], [r s]) orthonormal tangent bases at a and at b, and its LU
    factors, as ``_Step`` for one item. Since P = E E^T, (P (M + D) P + XX)^-1 =
    E H^-1 E^T + XX: the 6x6 system of a step solved in the four dimensions it acts on."""

    __slots__ = ("a", "b", "factors", "p", "q", "r", "s")

    def __init__(self, pt: _PointOne, ten: _TensorOne, newton: bool, diag_a: float,
                 diag_b: float) -> None:
        a, b = pt.a, pt.b
        p, q = _tangent_basis(a)
        r, s = _tangent_basis(b)
        tb, ta = pt.tb, pt.ta
        # the tangent coordinates of the Z_n = (T_n b, T_n^T a)
        zp = [p[0] * tb[k] + p[1] * tb[k + 1] + p[2] * tb[k + 2] for k in (0, 3, 6)]
        zq = [q[0] * tb[k] + q[1] * tb[k + 1] + q[2] * tb[k + 2] for k in (0, 3, 6)]
        zr = [r[0] * ta[k] + r[1] * ta[k + 1] + r[2] * ta[k + 2] for k in (0, 3, 6)]
        zs = [s[0] * ta[k] + s[1] * ta[k + 1] + s[2] * ta[k + 2] for k in (0, 3, 6)]
        dot = _dot3
        A, B = ten.A, ten.B
        # sum_n Z_n Z_n^T, and N = -blockdiag(A, B), in the basis
        zpp, zpq, zqq = dot(zp, zp), dot(zp, zq), dot(zq, zq)
        zrr, zrs, zss = dot(zr, zr), dot(zr, zs), dot(zs, zs)
        zpr, zps, zqr, zqs = dot(zp, zr), dot(zp, zs), dot(zq, zr), dot(zq, zs)
        app, apq, aqq = _form(A, p, p), _form(A, p, q), _form(A, q, q)
        brr, brs, bss = _form(B, r, r), _form(B, r, s), _form(B, s, s)
        if newton:      # N + sum_n (Z_n Z_n^T + c_n S_n), S_n's block C = sum_n c_n T_n
            c0, c1, c2 = pt.c
            rows = ten.rows
            C = [[c0 * x + c1 * y + c2 * z for x, y, z in zip(*r3, strict=True)]
                 for r3 in zip(rows[0:3], rows[3:6], rows[6:9], strict=True)]
            haa = [zpp - app, zpq - apq, zqq - aqq]
            hbb = [zrr - brr, zrs - brs, zss - bss]
            hab = [zpr + _form(C, p, r), zps + _form(C, p, s), zqr + _form(C, q, r),
                   zqs + _form(C, q, s)]
        else:           # N + sum_n Z_n Z_n^T with its diagonal blocks negated
            haa = [app - zpp, apq - zpq, aqq - zqq]
            hbb = [brr - zrr, brs - zrs, bss - zss]
            hab = [zpr, zps, zqr, zqs]
        H = [[haa[0] + diag_a, haa[1], hab[0], hab[1]],
             [haa[1], haa[2] + diag_a, hab[2], hab[3]],
             [hab[0], hab[2], hbb[0] + diag_b, hbb[1]],
             [hab[1], hab[3], hbb[1], hbb[2] + diag_b]]
        self.factors = _lu_one(H)
        self.a, self.b, self.p, self.q, self.r, self.s = a, b, p, q, r, s

    def solve(self, g: _Vec) -> tuple[_Vec, float, float]:
        """d = -(E H^-1 E^T + XX) g (XX g = 0 for g tangent at this x), |d|^2 and g . d."""
        a, b, p, q, r, s = self.a, self.b, self.p, self.q, self.r, self.s
        ga, gb = g[:3], g[3:]
        y0, y1, y2, y3 = _lu_solve_one(self.factors, [_dot3(p, ga), _dot3(q, ga),
                                                      _dot3(r, gb), _dot3(s, gb)])
        ka, kb = _dot3(a, ga), _dot3(b, gb)
        d = [-(y0 * p[i] + y1 * q[i] + ka * a[i]) for i in range(3)]
        d += [-(y2 * r[i] + y3 * s[i] + kb * b[i]) for i in range(3)]
        return (d, d[0] * d[0] + d[1] * d[1] + d[2] * d[2] + d[3] * d[3] + d[4] * d[4]
                + d[5] * d[5], sum(map(operator.mul, g, d)))


_LU = tuple[list[list[float]], list[int]]


def _lu_one(A: list[list[float]]) -> _LU:
    """The LU factors of a small square matrix by Gaussian elimination with partial pivoting
    (what LAPACK's getrf does for so small a matrix; the first of equal pivots): the rows in
    pivot order with the multipliers below the diagonal, and that order. On Python floats:
    inside the server a cold LAPACK call costs a request several times its arithmetic.
    Raises LinAlgError on a zero pivot, as np.linalg.inv and solve do."""
    size = len(A)
    a = [row[:] for row in A]
    order = list(range(size))
    for k in range(size):
        p, big = k, abs(a[k][k])
        for i in range(k + 1, size):
            v = abs(a[i][k])
            if v > big:
                p, big = i, v
        if big == 0.0:
            raise np.linalg.LinAlgError("Singular matrix")
        if p != k:
            a[k], a[p] = a[p], a[k]
            order[k], order[p] = order[p], order[k]
        rk = a[k]
        pivot = rk[k]
        rest = range(k + 1, size)
        for i in rest:
            ri = a[i]
            m = ri[k] / pivot
            ri[k] = m
            for j in rest:
                ri[j] -= m * rk[j]
    return a, order


def _lu_solve_one(factors: _LU, b: list[float]) -> list[float]:
    """x with A x = b from ``_lu_one(A)`` of a 4x4 A."""
    (r0, r1, r2, r3), order = factors
    y0, y1, y2, y3 = [b[i] for i in order]
    y1 -= r1[0] * y0
    y2 -= r2[0] * y0 + r2[1] * y1
    y3 -= r3[0] * y0 + r3[1] * y1 + r3[2] * y2
    y3 /= r3[3]
    y2 = (y2 - r2[3] * y3) / r2[2]
    y1 = (y1 - r1[2] * y2 - r1[3] * y3) / r1[1]
    y0 = (y0 - r0[1] * y1 - r0[2] * y2 - r0[3] * y3) / r0[0]
    return [y0, y1, y2, y3]


def _retract_one(x: _Vec, d: _Vec) -> _Vec:
    """``_retract`` of one x by the step d, on Python floats."""
    y0, y1, y2, y3, y4, y5 = (u + v for u, v in zip(x, d, strict=True))
    na = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    nb = math.sqrt(y3 * y3 + y4 * y4 + y5 * y5)
    return [y0 / na, y1 / na, y2 / na, y3 / nb, y4 / nb, y5 / nb]


def _negligible_one(step2: float, pred: float, f: float) -> bool:
    return step2 <= 1e-24 or 0 <= pred <= PRED_TOL * f


def _levenberg_marquardt_one(T: Array, x0: _Vec, max_iter: int, deadline: float | None,
                             damping: tuple[float, bool, float] | None = None, start: int = 0,
                             far_above: float = math.inf
                             ) -> tuple[_Vec, float, bool, int, _Vec, list[_Mat]]:
    """``_levenberg_marquardt`` for one tensor T (3, 3, 3) from x0 = (a, b) (six floats);
    from iteration ``start`` with the damping state (mu, newton, radius) the batched loop
    hands on, or from the beginning.

    Returns x, f, converged, iterations, and at x the residual R (27 floats, [n][u][v]) and
    the canonical cameras of T - R (``_PointOne.cameras``). When f at x0 is over far_above
    it returns there at once: x0, that f, not converged, 0 iterations, its R and no cameras.
    """
    ten = _TensorOne(T)
    t = ten.t
    x = list(x0)
    pt = _PointOne(ten, x)
    R0 = pt.residual(t)
    f = _sum_squares_floats(R0)
    if f > far_above:
        return x, f, False, 0, R0, []
    mu, newton, radius = (1e-3, f <= NEAR, SWITCH ** 2) if damping is None else damping
    done = f <= 1e-30
    conv, its = False, max_iter
    chord: _StepOne | None = None          # the last Newton step's matrix, factored
    reach = 0.0                            # the steps' lengths since it was (its error)
    for it in range(start, max_iter + 1):
        if done:
            conv, its = True, it
            break
        if it == max_iter:
            break
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("the distance computation ran past the request deadline")
        g = pt.gradient()
        if chord is not None:
            d, step2, gd = chord.solve(g)
            pred = 0.5 * (NEWTON_MU * step2 - gd)
            if _negligible_one(step2, pred, f):
                x, done = _retract_one(x, d), True
                continue
            # the chord's matrix is that of a point ``reach`` away: along the steps since, the
            # Hessian moved by at most about 32 reach (the bound on the third derivative
            # behind CUBIC), and the step is taken unevaluated if that error and the cubic
            # remainder cannot undo its predicted decrease
            length = math.sqrt(step2)
            if CUBIC * step2 * (length + reach) <= pred:
                x, reach = _retract_one(x, d), reach + length
                pt = _PointOne(ten, x)
                continue
            chord = None
        a, b = pt.a, pt.b
        sa = -(pt.g6a[0] * a[0] + pt.g6a[1] * a[1] + pt.g6a[2] * a[2])
        sb = -(pt.g6b[0] * b[0] + pt.g6b[1] * b[1] + pt.g6b[2] * b[2])
        damp = NEWTON_MU if newton else mu * ((sa + sb + f) / 2)
        step = _StepOne(pt, ten, newton, sa + damp, sb + damp)
        d, step2, gd = step.solve(g)
        pred = 0.5 * (damp * step2 - gd)
        xn = _retract_one(x, d)
        if _negligible_one(step2, pred, f):
            x, done = xn, True
            continue
        state = _PointOne(ten, xn)
        if newton and CUBIC * step2 * math.sqrt(step2) <= pred:
            x, pt, chord, reach = xn, state, step, math.sqrt(step2)
            continue
        fn = _sum_squares_floats(state.residual(t))
        better = fn < f
        if better:
            x, pt, f = xn, state, fn
        elif newton:
            # a Newton step that failed: back to Gauss-Newton until the steps are 10x shorter
            radius *= 1e-2
        if not newton:
            mu = max(mu / 3, 1e-12) if better else mu * 4
        newton = better and (newton or step2 <= radius)
        done = f <= 1e-30 or mu > 1e12
    if pt.a + pt.b != x:
        pt = _PointOne(ten, x)
    R = pt.residual(t)
    return x, _sum_squares_floats(R), conv, its, R, pt.cameras()


# the optimiser's ends for a batch: a, b, f, conv, its, R
_Ends = tuple[Array, Array, Array, Array, Array, Array]


# --- far tensors: Newton in the direction b alone ------------------------------------------
#
# Minimised over a in closed form (``_grid_starts``), the objective is a function of unit b
# alone, g(b) = tr C - lambda_1(C) with C = A - W W^T and W = [T_1 b, T_2 b, T_3 b], reached
# at the top eigenvector a of C. With u_n = a . T_n b, r_n = T_n^T a and
# G = sum_n (u_n T_n + (T_n b) r_n^T) (so that dC a = -G db), half its gradient and Hessian in
# R^3 are
#
#     grad / 2 = sum_n u_n r_n - B b,
#     Hess / 2 = sum_n r_n r_n^T - B - G^T M G,   M = sum_{k>1} v_k v_k^T / (lambda_1 - lambda_k)
#                                                   = (lambda_1 I - C + a a^T)^-1 - a a^T
#
# (the second derivative of a simple eigenvalue), and on the sphere the Hessian in a tangent
# basis E is E^T (Hess / 2) E - (b . grad / 2) I. This is variable projection carried one
# step further than the loop over (a, b): a two-dimensional Newton problem whose steps need
# no Gauss-Newton phase. From the grid's starts it reaches the same minima as the loop over
# (a, b) (on the benchmark's 1,000 random tensors and 2,000 others: the same f to 1e-15 for
# every one) in 4.2 iterations against 9.4, each of them cheaper (the runs of 1,000 tensors:
# 9.9 ms against 37); the Gauss-Newton runs of the loop over (a, b) crawled along the valleys
# of a and b together. It is for far tensors only: g from its closed form
# has an absolute error of order eps |T|^2, negligible against the f of a tensor farther than
# RESTART_ABOVE, not against that of a tensor near the manifold.

# a cross product of two rows of C - lambda_1 I shorter than this times their squared norm
# leaves the top eigenvector to LAPACK (lambda_1 double, or nearly)
CROSS_FLOOR = 1e-8
# the longest step in b (radians; the grid's points are 15 degrees apart): full Newton steps
# from the grid's starts were up to 7 radians long, and each one rejected cost an iteration
# (4.2 iterations a run with this bound, 5.1 without)
MAX_TURN = 0.5


def _top_eigenvector(C6: Array, lam: Array) -> Array:
    """The unit top eigenvector (3, K) of each symmetric C of entries C6 (6, K) (c00, c11, c22,
    c01, c02, c12), of top eigenvalue lam (``_sym3.eigenvector``; LAPACK's where lam is
    double, or nearly)."""
    a, top, rows2 = eigenvector(C6, lam)
    weak = np.flatnonzero(~(top > (CROSS_FLOOR * rows2) ** 2))
    if weak.size:
        C = np.moveaxis(symmetric([c[weak] for c in C6]), -1, 0)
        a[:, weak] = np.linalg.eigh(C)[1][..., -1].T
    return a


class _Direction:
    """The state at unit directions b (3, K) of tensors T (3, 3, 3, K): W (3, 3, K) with
    W[:, n] = T_n b, the entries C6 (6, K) of C = A - W W^T, lam = lambda_1(C), its unit
    eigenvector a (3, K), and g = tr C - lam (K,), for A6 the entries of A and T2 = |T|^2."""

    __slots__ = ("C6", "W", "a", "b", "g", "lam")

    def __init__(self, T: Array, A6: Array, T2: Array, b: Array) -> None:
        W = np.einsum("nuvk,vk->unk", T, b)
        WW = np.einsum("unk,vnk->uvk", W, W).reshape((9, -1))[[0, 4, 8, 1, 2, 5]]
        C6 = A6 - WW
        self.lam: Array = largest_eigenvalue(C6)
        self.a = _top_eigenvector(C6, self.lam)
        self.g: Array = T2 - WW[0] - WW[1] - WW[2] - self.lam
        self.b, self.W, self.C6 = b, W, C6

    def take(self, keep: Array) -> None:
        self.b, self.W, self.C6, self.lam, self.a, self.g = (
            _compress(keep, v) for v in (self.b, self.W, self.C6, self.lam, self.a, self.g))

    def merge(self, take: Array, other: _Direction) -> None:
        """This state where take is false, other's where it is true."""
        self.b, self.W, self.C6, self.lam, self.a, self.g = (np.where(take, u, v) for u, v in zip(
            (other.b, other.W, other.C6, other.lam, other.a, other.g),
            (self.b, self.W, self.C6, self.lam, self.a, self.g), strict=True))


def _top_eigenvector_one(c: _Vec, lam: float) -> _Vec:
    """``_top_eigenvector`` of one matrix."""
    a, top, rows2 = eigenvector_one(c, lam)
    if not top > (CROSS_FLOOR * rows2) ** 2:
        out: _Vec = np.linalg.eigh(symmetric(c))[1][:, -1].tolist()
        return out
    return a


class _DirectionOne:
    """``_Direction`` for one tensor: W[n] = T_n b, C's entries, lam, a and g."""

    __slots__ = ("C6", "W", "a", "b", "g", "lam")

    def __init__(self, ten: _TensorOne, A6: _Vec, T2: float, b: _Vec) -> None:
        W = [[_dot3(ten.rows[3 * n + u], b) for u in range(3)] for n in range(3)]
        WW = [W[0][u] * W[0][v] + W[1][u] * W[1][v] + W[2][u] * W[2][v] for u, v in _PAIRS]
        C6 = [A6[i] - WW[i] for i in range(6)]
        self.lam = largest_eigenvalue_one(C6)
        self.a = _top_eigenvector_one(C6, self.lam)
        self.g = T2 - WW[0] - WW[1] - WW[2] - self.lam
        self.b, self.W, self.C6 = b, W, C6


def _direction_step_one(ten: _TensorOne, st: _DirectionOne, radius: float
                        ) -> tuple[_Vec, float, float]:
    """``_direction_step`` for one tensor (b itself and NaN where the shifted H is
    singular)."""
    a, b, W = st.a, st.b, st.W
    u = [_dot3(a, W[n]) for n in range(3)]
    R = [[_dot3(a, ten.cols[3 * n + v]) for v in range(3)] for n in range(3)]   # T_n^T a
    B = ten.B
    grad = [R[0][v] * u[0] + R[1][v] * u[1] + R[2][v] * u[2] - _dot3(B[v], b)
            for v in range(3)]
    E = _tangent_basis(b)
    t = ten.t
    G = [[u[0] * t[3 * i + j] + u[1] * t[9 + 3 * i + j] + u[2] * t[18 + 3 * i + j]
          + W[0][i] * R[0][j] + W[1][i] * R[1][j] + W[2][i] * R[2][j] for j in range(3)]
         for i in range(3)]
    GE = [[_dot3(G[i], E[0]), _dot3(G[i], E[1])] for i in range(3)]
    RE = [[_dot3(R[n], E[0]), _dot3(R[n], E[1])] for n in range(3)]
    aGE = [a[0] * GE[0][j] + a[1] * GE[1][j] + a[2] * GE[2][j] for j in range(2)]
    c00, c11, c22, c01, c02, c12 = st.C6
    lam = st.lam
    m00, m11, m22 = lam - c00 + a[0] * a[0], lam - c11 + a[1] * a[1], lam - c22 + a[2] * a[2]
    m01, m02, m12 = a[0] * a[1] - c01, a[0] * a[2] - c02, a[1] * a[2] - c12
    i00, i01, i02 = m11 * m22 - m12 * m12, m02 * m12 - m01 * m22, m01 * m12 - m02 * m11
    i11, i12, i22 = m00 * m22 - m02 * m02, m01 * m02 - m00 * m12, m00 * m11 - m01 * m01
    det = m00 * i00 + m01 * i01 + m02 * i02
    det = det if abs(det) > 1e-300 else 1e-300
    Mi = [[i00 / det, i01 / det, i02 / det], [i01 / det, i11 / det, i12 / det],
          [i02 / det, i12 / det, i22 / det]]

    def entry(i: int, j: int) -> float:
        return (RE[0][i] * RE[0][j] + RE[1][i] * RE[1][j] + RE[2][i] * RE[2][j]
                - _form(B, E[i], E[j])
                - sum(GE[p][i] * Mi[p][q] * GE[q][j] for p in range(3) for q in range(3))
                + aGE[i] * aGE[j])

    sgb = _dot3(b, grad)
    h00, h01, h11 = entry(0, 0) - sgb, entry(0, 1), entry(1, 1) - sgb
    g0, g1 = _dot3(E[0], grad), _dot3(E[1], grad)
    half = (h00 + h11) / 2
    least = half - math.sqrt(max(half * half - (h00 * h11 - h01 * h01), 0.0))
    shift = max(0.0, -1.1 * least) + 1e-12 * (abs(h00) + abs(h11))
    s00, s11 = h00 + shift, h11 + shift
    dd = s00 * s11 - h01 * h01
    if not (dd != 0 and math.isfinite(dd)):
        return b, math.nan, math.nan
    t0 = (h01 * g1 - s11 * g0) / dd
    t1 = (h01 * g0 - s00 * g1) / dd
    length = math.sqrt(t0 * t0 + t1 * t1)
    if length > radius:
        t0, t1 = t0 * (radius / length), t1 * (radius / length)
    pred = -(g0 * t0 + g1 * t1) - 0.5 * (t0 * (h00 * t0 + h01 * t1) + t1 * (h01 * t0 + h11 * t1))
    bn = [b[k] + t0 * E[0][k] + t1 * E[1][k] for k in range(3)]
    s = 1.0 / math.sqrt(_dot3(bn, bn))
    return [bn[0] * s, bn[1] * s, bn[2] * s], t0 * t0 + t1 * t1, pred


def _direction_newton_one(T: Array, b0: _Vec, max_iter: int, deadline: float | None,
                          radius: float = MAX_TURN, start: int = 0) -> tuple[_Vec, bool, int]:
    """``_direction_newton`` for one tensor T (3, 3, 3) from unit b0, from iteration start
    with the step's bound radius (as the batched loop hands them on): x = (a, b), converged,
    iterations."""
    ten = _TensorOne(T)
    A6 = [ten.A[u][v] for u, v in _PAIRS]
    T2 = sum(v * v for v in ten.t)
    st = _DirectionOne(ten, A6, T2, list(b0))
    for it in range(start, max_iter):
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("the distance computation ran past the request deadline")
        bn, step2, pred = _direction_step_one(ten, st, radius)
        final = _negligible_one(step2, pred, st.g)
        if math.isfinite(pred):
            nxt = _DirectionOne(ten, A6, T2, bn)
            if nxt.g < st.g or final:
                st, radius = nxt, MAX_TURN
            else:
                radius = math.sqrt(step2) / 4
        else:
            radius /= 4
        if final or radius < 1e-12:
            return st.a + st.b, final, it + 1
    return st.a + st.b, False, max_iter


def _inverse_symmetric(m: Array) -> Array:
    """The inverse (3, 3, K) of each symmetric 3x3 matrix of entries m (6, K), by its
    cofactors (``_kernels.cofactors``; a zero determinant counted as 1e-300: the matrices here
    are positive definite unless lambda_1 is double)."""
    M = symmetric(m)
    cof = _k.cofactors(M)                    # symmetric, as M: the inverse is cof / det
    det = _k.dot0(M[0], cof[0])
    out: Array = cof / np.where(np.abs(det) > 1e-300, det, 1e-300)
    return out


def _direction_model(T: Array, B: Array, st: _Direction) -> tuple[Array, Array, Array]:
    """The quadratic model of g/2 at st in the tangent basis E (2, 3, K) of ``_tangent_bases``
    at b: E, the gradient's coordinates (2, K) and the Hessian's entries h00, h01, h11
    (3, K), for T (3, 3, 3, K) and B = sum_n T_n^T T_n (3, 3, K)."""
    a, b, W = st.a, st.b, st.W
    u = np.einsum("uk,unk->nk", a, W)
    R = np.einsum("nuvk,uk->vnk", T, a)                 # R[:, n] = T_n^T a
    grad = np.einsum("vnk,nk->vk", R, u) - np.einsum("uvk,vk->uk", B, b)
    E = _tangent_bases(b[None])[0]                       # (2, 3, K)
    G = np.einsum("nk,nuvk->uvk", u, T) + np.einsum("unk,vnk->uvk", W, R)
    GE = np.einsum("uvk,ivk->uik", G, E)
    RE = np.einsum("vnk,ivk->nik", R, E)
    aGE = np.einsum("uk,uik->ik", a, GE)
    c00, c11, c22, c01, c02, c12 = st.C6
    lam = st.lam
    Mi = _inverse_symmetric(np.array([lam - c00 + a[0] * a[0], lam - c11 + a[1] * a[1],
                                      lam - c22 + a[2] * a[2], a[0] * a[1] - c01,
                                      a[0] * a[2] - c02, a[1] * a[2] - c12]))
    H = (np.einsum("nik,njk->ijk", RE, RE) - np.einsum("iuk,uvk,jvk->ijk", E, B, E)
         - np.einsum("uik,uwk,wjk->ijk", GE, Mi, GE) + aGE[:, None] * aGE[None])
    sgb = np.einsum("uk,uk->k", b, grad)
    return E, np.einsum("iuk,uk->ik", E, grad), np.stack([H[0, 0] - sgb, H[0, 1], H[1, 1] - sgb])


def _direction_step(T: Array, B: Array, st: _Direction, radius: Array
                    ) -> tuple[Array, Array, Array]:
    """The Newton step in b at st (``_direction_model``), shifted by
    max(0, -1.1 h_min) + 1e-12 |H| for h_min the least eigenvalue of the 2x2 Hessian H, and
    shortened to at most radius (K,): the new unit b (3, K), |t|^2 and the decrease of g/2 the
    model predicts (K,), t the step's tangent coordinates (NaN where the shifted H is
    singular)."""
    E, (g0, g1), (h00, h01, h11) = _direction_model(T, B, st)
    b = st.b
    half = (h00 + h11) / 2
    least = half - np.sqrt(np.maximum(half * half - (h00 * h11 - h01 * h01), 0.0))
    shift = np.maximum(0.0, -1.1 * least) + 1e-12 * (np.abs(h00) + np.abs(h11))
    s00, s11 = h00 + shift, h11 + shift
    det = s00 * s11 - h01 * h01
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (h01 * g1 - s11 * g0) / det
        t1 = (h01 * g0 - s00 * g1) / det
        cut = np.minimum(1.0, radius / np.sqrt(t0 * t0 + t1 * t1))
    t0 *= cut
    t1 *= cut
    pred = -(g0 * t0 + g1 * t1) - 0.5 * (t0 * (h00 * t0 + h01 * t1) + t1 * (h01 * t0 + h11 * t1))
    bn = b + t0 * E[0] + t1 * E[1]
    bn /= np.sqrt(np.einsum("uk,uk->k", bn, bn))
    return bn, t0 * t0 + t1 * t1, pred


def _direction_newton(T: Array, b: Array, max_iter: int, deadline: float | None,
                      hand_off: int = HAND_OFF) -> _Ends:
    """Damped Newton in b alone (``_Direction``) for tensors T (K, 3, 3, 3) from unit b (K, 3).

    A step is taken when g falls or its predicted decrease is negligible (then the item has
    converged); the steps are at most MAX_TURN long, and after a step not taken at most a
    quarter of its length, until one shorter than 1e-12 ends the item unconverged. As in
    ``_levenberg_marquardt``, once at most ``hand_off`` items iterate (and a batch this small
    from the start) each goes on from its state in the same loop on Python floats
    (``_direction_newton_one``), whose iterations cost a fifth of these over few items.
    Returns a, b, f, converged, iterations and the residual R (K, 3, 3, 3) at (a, b),
    f = |R|^2 from R, like ``_levenberg_marquardt``.
    """
    K = T.shape[0]
    if K <= hand_off:
        ends = [_direction_newton_one(t, v, max_iter, deadline) for t, v in zip(T, b.tolist(),
                                                                                strict=True)]
        return _ends_at(T, np.array([e[0] for e in ends]).reshape((K, 2, 3)),
                        np.array([e[1] for e in ends], dtype=bool),
                        np.array([e[2] for e in ends], dtype=np.int64))
    T = T_all = np.ascontiguousarray(np.moveaxis(T, 0, -1))      # (3, 3, 3, K)
    A = np.einsum("nuvk,nwvk->uwk", T, T)
    A6 = np.array([A[u, v] for u, v in _PAIRS])
    B = np.einsum("nuvk,nuwk->vwk", T, T)
    T2 = _sum_squares_items(T)
    st = _Direction(T, A6, T2, np.ascontiguousarray(b.T))
    a_out, b_out = st.a.copy(), st.b.copy()
    conv_out = np.zeros(K, dtype=bool)
    its_out = np.full(K, max_iter, dtype=np.int64)
    idx: Array = np.arange(K)
    radius = np.full(K, MAX_TURN)
    for it in range(max_iter):
        if idx.size <= hand_off:
            for j, i in enumerate(idx.tolist()):
                xj, conv_out[i], its_out[i] = _direction_newton_one(
                    T[..., j], st.b[:, j].tolist(), max_iter, deadline, float(radius[j]), it)
                a_out[:, i], b_out[:, i] = xj[:3], xj[3:]
            break
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("the distance computation ran past the request deadline")
        bn, step2, pred = _direction_step(T, B, st, radius)
        final = _negligible(step2, pred, st.g)
        sane = np.isfinite(pred)
        nxt = _Direction(T, A6, T2, np.where(sane, bn, st.b))
        take = sane & ((nxt.g < st.g) | final)
        st.merge(take, nxt)
        radius = np.where(take, MAX_TURN, np.where(sane, np.sqrt(step2), radius) / 4)
        done = final | (radius < 1e-12)
        if np.any(done):
            di = idx[done]
            a_out[:, di], b_out[:, di] = st.a[:, done], st.b[:, done]
            conv_out[di], its_out[di] = final[done], it + 1
            keep = ~done
            if not keep.any():
                break
            idx, T, T2, A6, B, radius = (_compress(keep, v)
                                         for v in (idx, T, T2, A6, B, radius))
            st.take(keep)
    else:
        a_out[:, idx], b_out[:, idx] = st.a, st.b
    return _ends_at(np.moveaxis(T_all, -1, 0), np.stack([a_out.T, b_out.T], axis=1), conv_out,
                    its_out)


def _ends_at(T: Array, x: Array, conv: Array, its: Array) -> _Ends:
    """The ends a, b, f, conv, its, R of tensors T (K, 3, 3, 3) at x = (a, b) (K, 2, 3), with
    f = |R|^2 from the residual R (K, 3, 3, 3) (``_Point.residual``, items last)."""
    X = np.ascontiguousarray(np.moveaxis(T, 0, -1))
    xs = np.ascontiguousarray(np.moveaxis(x, 0, -1))               # (2, 3, K)
    Z, c = _contractions(X, xs)
    R = np.moveaxis(_residual_items(X, xs, Z, c), -1, 0)
    return x[:, 0], x[:, 1], _sum_squares(R), conv, its, R


def _best_of(runs: _Ends, starts: int) -> _Ends:
    """The ends of the best of each item's runs (``starts`` consecutive runs per item)."""
    f = runs[2]
    pick = np.arange(f.size // starts) * starts + np.argmin(f.reshape(-1, starts), axis=1)
    a, b, f, conv, its, R = (v[pick] for v in runs)
    return a, b, f, conv, its, R


def _keep_better(ends: _Ends, items: Array, other: _Ends) -> None:
    """Replace the ends of the items by other's (one per item) where other's f is lower;
    the iterations add up."""
    a, b, f, conv, its, R = ends
    oa, ob, of, oc, oi, oR = other
    better = of < f[items]
    take = items[better]
    a[take], b[take], f[take] = oa[better], ob[better], of[better]
    conv[take], its[take] = oc[better], its[take] + oi[better]
    R[take] = oR[better]


def _from_grid(flat: Array, max_iter: int, deadline: float | None) -> _Ends:
    """The best ends of the tensors flat (K, 3, 3, 3) from their two ``_grid_starts``."""
    vb = _grid_directions(flat)
    return _best_of(_direction_newton(np.repeat(flat, vb.shape[1], axis=0), vb.reshape(-1, 3),
                                      max_iter, deadline), vb.shape[1])


def _restart(flat: Array, ends: _Ends, late: Array, max_iter: int,
             deadline: float | None) -> None:
    """Restart the items ``late`` of ``ends`` (a, b, f, conv, its, R of the tensors flat)
    from the grid's starts, keeping the best end of each."""
    if late.size:
        _keep_better(ends, late, _from_grid(flat[late], max_iter, deadline))


def _objective_at(flat: Array, a: Array, b: Array) -> Array:
    """f = |Q_a T Q_b|^2 (K,) of tensors flat (K, 3, 3, 3) at unit a, b (K, 3), by
    ``_closed_form`` over the items as the last axis: its absolute error, of order eps |T|^2,
    does not matter against EARLY_RESTART^2 (the residual itself, by 3x3 products over items
    first, took 17% of the optimiser's time on near tensors)."""
    T = np.ascontiguousarray(np.moveaxis(flat, 0, -1))            # (3, 3, 3, K)
    Z, c = _contractions(T, np.ascontiguousarray(np.stack([a.T, b.T])))   # items last
    return _closed_form(_sum_squares_items(T), Z, c)


def _runs(flat: Array, a0: Array, b0: Array, max_iter: int, deadline: float | None,
          restart_above: float, far: Array) -> _Ends:
    """The optimiser's ends for the tensors flat (K, 3, 3, 3) from the starts a0, b0, with
    the restarts of those left farther than restart_above; far (K,) marks tensors known to be
    farther than EARLY_RESTART from the manifold (their a0, b0 are not read)."""
    K = flat.shape[0]
    # a tensor this far from the manifold at its start runs from the grid's starts instead
    # (``_grid_starts``), by Newton in b alone (``_direction_newton``)
    early = far | (_objective_at(flat, a0, b0) > EARLY_RESTART ** 2)
    if not early.any():
        ends = _levenberg_marquardt(flat, a0, b0, max_iter, deadline)
    else:
        rest, away = np.flatnonzero(~early), np.flatnonzero(early)
        parts = [(away, _from_grid(flat[away], max_iter, deadline))]
        if rest.size:
            parts.append((rest, _levenberg_marquardt(flat[rest], a0[rest], b0[rest], max_iter,
                                                     deadline)))
        a, b, f, conv, its, R = (np.empty((K,) + v.shape[1:], dtype=v.dtype)
                                 for v in parts[0][1])
        ends = a, b, f, conv, its, R
        for items, part in parts:
            for out, v in zip(ends, part, strict=True):
                out[items] = v
    late = np.flatnonzero(~early & (ends[2] > restart_above ** 2))
    _restart(flat, ends, late, max_iter, deadline)
    return ends


def nearest_trifocal(T: Array, *, max_iter: int = MAX_ITERATIONS,
                     deadline: float | None = None, nl: NullLines | None = None,
                     restart_above: float = RESTART_ABOVE, witnesses: bool = True
                     ) -> Projection:
    """The trifocal tensor nearest to each unit tensor T (..., 3, 3, 3), with its distance.

    ``distance = min |T - T*|_F`` over trifocal T* of any scale and sign (T of unit norm), in
    [0, 1]. The optimiser starts from the decomposition's epipoles; a tensor left farther than
    ``restart_above`` from the manifold is restarted from the two starts of ``_grid_starts``
    (by ``_direction_newton``) and the best end kept, and one farther than EARLY_RESTART at
    its start runs from those two alone. Without ``witnesses`` the
    cameras are not computed (None). Raises DeadlineExceeded when ``time.monotonic()``
    passes ``deadline``.
    """
    batch = T.shape[:-3]
    flat = T.reshape((-1, 3, 3, 3))
    start = (common_points_one(nl) if flat.shape[0] == 1 and nl is not None
             and not some(nl.rank_one) else None)
    # tensors whose slices are farther from rank 2 than EARLY_RESTART are at least as far from
    # the manifold: they run from the grid's starts without the epipoles
    far = np.zeros(flat.shape[0], dtype=bool)
    if start is None and nl is None:
        e21, e31 = epipoles_from_tensor(flat)
    elif start is None and nl is not None:
        if flat.shape[0] > 1:
            items, bound = nl.off_rank_two()
            far[items[bound > EARLY_RESTART ** 2]] = True
        e21, e31 = epipoles_from_null_lines(T, nl, np.flatnonzero(far))
    if flat.shape[0] == 1:
        x0 = start if start is not None else e21.reshape(3).tolist() + e31.reshape(3).tolist()
        x1, f1, c1, i1, R1, cams_one = _levenberg_marquardt_one(
            flat[0], x0, max_iter, deadline, far_above=EARLY_RESTART ** 2)
        if f1 > EARLY_RESTART ** 2:         # far at its start: from the grid's starts alone
            a, b, f, conv, its, R = _from_grid(flat, max_iter, deadline)
        elif f1 <= restart_above ** 2:
            R1a = np.array(R1).reshape(3, 3, 3)
            shape = batch + (3,)
            return Projection(distance=np.array(math.sqrt(min(f1, 1.0))).reshape(batch),
                              nearest=(flat[0] - R1a).reshape(T.shape),
                              cameras=(np.array(cams_one).reshape(batch + (3, 3, 4))
                                       if witnesses else None),
                              epipoles=(np.array(x1[:3]).reshape(shape),
                                        np.array(x1[3:]).reshape(shape)),
                              converged=np.array(c1).reshape(batch),
                              iterations=np.array(i1, dtype=np.int64).reshape(batch))
        else:
            # far: the restarts below compare their f with this one, both summed by einsum
            a, b, R = np.array([x1[:3]]), np.array([x1[3:]]), np.array(R1).reshape(1, 3, 3, 3)
            f, conv, its = _sum_squares(R), np.array([c1]), np.array([i1], dtype=np.int64)
            _restart(flat, (a, b, f, conv, its, R), np.array([0]), max_iter, deadline)
    else:
        a0, b0 = e21.reshape(-1, 3), e31.reshape(-1, 3)
        K = flat.shape[0]
        # in blocks of at most DISTANCE_BLOCK: the loop's arrays over 100,000 tensors and their
        # restarts no longer fit in any cache (0.63-0.84x the time over 65,000-100,000)
        parts = max(1, -(-K // DISTANCE_BLOCK))
        cuts = [K * i // parts for i in range(parts + 1)]
        blocks = [_runs(flat[i:j], a0[i:j], b0[i:j], max_iter, deadline, restart_above,
                        far[i:j]) for i, j in zip(cuts[:-1], cuts[1:], strict=True)]
        a, b, f, conv, its, R = (blocks[0][v] if parts == 1
                                 else np.concatenate([e[v] for e in blocks]) for v in range(6))
    dist = np.sqrt(np.minimum(f, 1.0))
    nearest = flat - R
    cameras = canonical_cameras(nearest, a, b).reshape(batch + (3, 3, 4)) if witnesses else None
    return Projection(distance=dist.reshape(batch), nearest=nearest.reshape(batch + (3, 3, 3)),
                      cameras=cameras,
                      epipoles=(a.reshape(batch + (3,)), b.reshape(batch + (3,))),
                      converged=conv.reshape(batch), iterations=its.reshape(batch))
