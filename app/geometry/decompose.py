"""Decomposition of a trifocal tensor (Props. 18-20; docs/conventions.md §1, Hartley & Zisserman
Alg. 15.1).

For the tensor of view i with views (j, k) = (2, 3) when i = 1: the left null vectors of the
T[n] are lines of view j through e_ji = e21, the right null vectors lines of view k through
e_ki = e31.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import _kernels as _k
from ._arrays import Array, norm, skew, some, unit
from ._nulls_one import Vec, common_point, slice_null_lines
from ._sym3 import svd3
from .trifocal import canonical_tensor, tensor_from_cameras

# A T[n] whose second singular value is below this fraction of the first has rank 1 (Remark 1).
RANK_ONE_TOL = 1e-8


# Per block of a large batch: (start, stop, X[n, u, v, b], cofactors of the slices
# cofS[n, i, j, b] (n = 0..4 cyclically, ``_k.slice_cofactors``), left and right null lines
# [component, n, b] read off the cofactors).
BlockFn = Callable[[int, int, Array, Array, Array, Array], None]


class NullLines:
    """Null lines of the slices of a batch of tensors, from ``null_lines``.

    left      (..., 3, 3): row n is the unit left null vector of T[n] (a line of view j)
    right     (..., 3, 3): row n is the unit right null vector of T[n] (view k)
    left2, right2        : second-smallest singular vectors (null too where T[n] has rank 1)
    singular  (..., 3, 3): singular values of each T[n], largest first
    rank_one  (..., 3)   : T[n] has rank 1

    Over large batches (``source`` given) nothing is computed until first use, so that the
    algebraic check and the decomposition can compute the null lines in the same pass over
    the batch as their own work (``pending_for`` and ``run``); left2, right2 and singular,
    which they do not need, are computed only if asked for. The fields are plain attributes
    once known (``__getattr__`` runs only for one not yet computed).
    """

    left: Array
    right: Array
    left2: Array
    right2: Array
    singular: Array
    rank_one: Array

    def __init__(self, left: Array | None = None, right: Array | None = None,
                 left2: Array | None = None, right2: Array | None = None,
                 singular: Array | None = None, rank_one: Array | None = None, *,
                 source: Array | None = None) -> None:
        self._source = source
        self._fallback: Array | None = None        # items handed to LAPACK (block path)
        self._svd: tuple[Array, Array, Array] | None = None
        self._blocks: list[tuple[int, Array, Array]] = []   # lines of each block, until used
        self._batch: tuple[int, ...] = ()
        self._floats: tuple[list[Vec], list[Vec]] | None = None
        if source is None:       # the trailing-axis path: everything is known
            if left is not None and right is not None:
                self.left, self.right = left, right
            if left2 is not None and right2 is not None:
                self.left2, self.right2 = left2, right2
            if singular is not None:
                self.singular = singular
                if rank_one is None:
                    rank_one = singular[..., 1] <= RANK_ONE_TOL * singular[..., 0]
            if rank_one is not None:
                self.rank_one = rank_one

    def __getattr__(self, name: str) -> Array:
        if name in ("left", "right", "rank_one"):
            self._lines()
        elif name in ("left2", "right2", "singular"):
            self._complete()
        else:
            raise AttributeError(name)
        out: Array = self.__dict__[name]
        return out

    # --- the null lines and rank_one ---------------------------------------------------
    def _lines(self) -> None:
        if "rank_one" not in self.__dict__:
            self.run()
        if "left" not in self.__dict__:
            self._assemble()

    def _assemble(self) -> None:
        """The (..., 3, 3) arrays of null lines from the blocks ``run`` kept."""
        m = math.prod(self._batch)
        left, right = np.empty((m, 3, 3)), np.empty((m, 3, 3))
        for start, Lb, Rb in self._blocks:
            # [component, n, b] -> rows n of (b, 3, 3)
            _k.from_cm(left, start, Lb.transpose(1, 0, 2))
            _k.from_cm(right, start, Rb.transpose(1, 0, 2))
        if self._svd is not None:
            u, _, vt = self._svd
            left[self._fallback], right[self._fallback] = u[..., :, :, 2], vt[..., :, 2, :]
        self._blocks = []
        shape = self._batch + (3, 3)
        self.left, self.right = left.reshape(shape), right.reshape(shape)

    @classmethod
    def of_one(cls, source: Array, left: list[Vec], right: list[Vec]
               ) -> NullLines:
        """The null lines of one tensor found on Python floats (``_nulls_one``) where the
        block path's criteria hold, so that no slice has rank 1, kept as floats too (for
        ``common_points_one``); left2, right2 and singular, if asked for, come from the
        block path as for a large batch."""
        nl = cls(source=source)
        nl._batch = batch = source.shape[:-3]
        shape = batch + (3, 3)
        nl.left, nl.right = np.array(left).reshape(shape), np.array(right).reshape(shape)
        nl.rank_one = np.zeros(batch + (3,), dtype=bool)
        nl._floats = (left, right)
        return nl

    def pending_for(self, T: Array) -> bool:
        """True when these null lines are still to be computed, from that very array T."""
        return self._source is T and "rank_one" not in self.__dict__

    def fallback(self) -> Array:
        """Flat indices of the items whose null lines came from the SVD (``_svd``)."""
        if "rank_one" not in self.__dict__:
            self.run()
        return np.zeros(0, dtype=np.intp) if self._fallback is None else self._fallback

    def run(self, each: BlockFn | None = None) -> None:
        """Compute the null lines block by block, calling ``each`` on every block; the lines
        it receives for the fallback items are replaced afterwards by the SVD's."""
        assert self._source is not None
        T = np.asarray(self._source, dtype=np.float64)
        self._batch = batch = T.shape[:-3]
        flat = T.reshape((-1, 3, 3, 3))
        m = flat.shape[0]
        ok = np.empty(m, dtype=bool)
        blocks = []
        for start, stop in _k.chunks(m):
            X = _k.tensors_block(flat, start, stop)
            cof = _k.slice_cofactors(X)
            nulls = _k.Nulls(_k.slices(X), cof=_k.slices(cof[:3]))
            ok[start:stop] = np.all(nulls.ok, axis=0)
            blocks.append((start, nulls.left, nulls.right))
            if each is not None:
                each(start, stop, X, cof, nulls.left, nulls.right)
        fallback = np.flatnonzero(~ok)
        rank_one = np.zeros((3, m), dtype=bool)     # slice-major: see _slice_flags
        if fallback.size:
            _, s, _ = self._svd = _svd(flat[fallback])
            rank_one[:, fallback] = (s[..., 1] <= RANK_ONE_TOL * s[..., 0]).T
        self._fallback, self._blocks = fallback, blocks
        self.rank_one = _slice_flags(rank_one, batch)

    def off_rank_two(self) -> tuple[Array, Array]:
        """The items (flat indices) whose null lines came from the SVD, and for each the sum
        over its slices of sigma_3(T_n)^2: the squared distance from T to the tensors whose
        slices all have rank at most 2, so a lower bound on that to the trifocal ones."""
        fallback = self.fallback()
        if self._svd is None or not fallback.size:
            return fallback, np.zeros(0)
        out: Array = np.einsum("fn,fn->f", self._svd[1][..., 2], self._svd[1][..., 2])
        return fallback, out

    def svd_lines(self, flat: Array, items: Array) -> NullLines:
        """The null lines of the tensors ``flat[items]`` (sorted flat indices) as
        ``_null_lines_svd`` gives them, reusing the SVD ``run`` made of its fallback items
        (every item with a rank-1 slice is one) and calling LAPACK for the others only.
        ``flat`` (M, 3, 3, 3) must be the very array these null lines were computed from for
        anything to be reused; another array's items all go to LAPACK."""
        fallback, svd = self._fallback, self._svd
        if svd is None or fallback is None or not items.size or not self._is_source(flat):
            return _null_lines_svd(flat[items])
        at = np.minimum(np.searchsorted(fallback, items), fallback.size - 1)
        have = fallback[at] == items
        if np.all(have):
            return _lines_of_svd(*(v[at] for v in svd))
        parts = tuple(v[at] for v in svd)          # the rows of the others replaced below
        for part, new in zip(parts, _svd(flat[items[~have]]), strict=True):
            part[~have] = new
        return _lines_of_svd(*parts)

    def _is_source(self, flat: Array) -> bool:
        """Whether ``flat`` is this batch's source array itself, as ``run`` read it (the same
        memory, shape and strides)."""
        if self._source is None:
            return False
        src = np.asarray(self._source, dtype=np.float64).reshape((-1, 3, 3, 3))
        return bool(src.shape == flat.shape and src.strides == flat.strides
                    and src.ctypes.data == flat.ctypes.data)

    # --- what the checks do not need ---------------------------------------------------
    def _complete(self) -> None:
        """Singular values and second vectors over the block path: the same blocks again,
        with the null lines already found."""
        left, right = self.left, self.right
        T = np.asarray(self._source, dtype=np.float64)
        batch = T.shape[:-3]
        flat = T.reshape((-1, 3, 3, 3))
        m = flat.shape[0]
        L, R = left.reshape((m, 3, 3)), right.reshape((m, 3, 3))
        s, l2, r2 = np.empty((m, 3, 3)), np.empty((m, 3, 3)), np.empty((m, 3, 3))
        for start, stop in _k.chunks(m):
            X = _k.tensors_block(flat, start, stop)
            lines = (_k.to_cm(L, start, stop, (3, 3), (1, 0)),
                     _k.to_cm(R, start, stop, (3, 3), (1, 0)))
            nulls = _k.Nulls(_k.slices(X), lines=lines)
            sv, v2, u2 = nulls.singular_and_second()       # [component, n, b]
            _k.from_cm(s, start, sv.transpose(1, 0, 2))
            _k.from_cm(r2, start, v2.transpose(1, 0, 2))
            _k.from_cm(l2, start, u2.transpose(1, 0, 2))
        if self._svd is not None:
            u, sv, vt = self._svd
            s[self._fallback], l2[self._fallback] = sv, u[..., :, :, 1]
            r2[self._fallback] = vt[..., :, 1, :]
        shape = batch + (3, 3)
        self.singular, self.left2, self.right2 = (s.reshape(shape), l2.reshape(shape),
                                                  r2.reshape(shape))

    def slice_rank_two(self, tol: float) -> Array:
        """s2 > tol * s1 for each slice, (..., 3), without the singular values where the block
        path has already shown s2 > SEPARATION * s1."""
        if (self._source is not None and "singular" not in self.__dict__
                and tol <= _k.SEPARATION):
            rank_one = self.rank_one
            out = np.ones((3, math.prod(rank_one.shape[:-1])), dtype=bool)
            if self._svd is not None:
                sv = self._svd[1]
                out[:, self.fallback()] = (sv[..., 1] > tol * sv[..., 0]).T
            return _slice_flags(out, rank_one.shape[:-1])
        s = self.singular
        two: Array = s[..., 1] > tol * s[..., 0]
        return two


def _slice_flags(flags: Array, batch: tuple[int, ...]) -> Array:
    """Flags per slice (3, M) as the (..., 3) array of the batch, a view: reductions over
    the three slices (``.all(-1)``, ``.any(-1)``) then run along the batch, some hundred
    times faster over large batches than over a trailing axis of length 3."""
    out: Array = flags.T.reshape(batch + (3,))
    return out


def _lines_of_svd(u: Array, s: Array, vt: Array) -> NullLines:
    rank_one = s[..., 1] <= RANK_ONE_TOL * s[..., 0]
    return NullLines(left=u[..., :, :, 2], right=vt[..., :, 2, :], left2=u[..., :, :, 1],
                     right2=vt[..., :, 1, :], singular=s, rank_one=rank_one)


def _svd(T: Array) -> tuple[Array, Array, Array]:
    """np.linalg.svd of the slices of tensors T (..., 3, 3, 3): over ``_k.SMALL`` tensors or
    more by ``_sym3.svd3`` (equal to LAPACK's to rounding and up to sign, at a fifth of the
    time and less), over fewer by LAPACK. (in turns, thread CPU, bench/results/thresholds*.json:
    svd3 costs about 230 us at any size up to a hundred matrices, LAPACK about 2.3 us a
    matrix: LAPACK took 0.18x svd3's time at 16 matrices, 0.66x at 72, the slices of SMALL
    tensors, 0.89x at 100; svd3 0.13x LAPACK's at 10,000, 0.25x at 100,000. Again in this
    session, one process, thread CPU: LAPACK 0.16-0.59x at 6-23 tensors, 0.39x at 24,
    1.2x at 35-50. The switch had its own size, 16 matrices (6 tensors), from which svd3
    made 6 to 23 tensors 2-6x slower; at SMALL it costs up to 0.2 ms at 24-30 tensors.)"""
    if T.size < 27 * _k.SMALL:
        u, s, vt = np.linalg.svd(T)
        return u, s, vt
    u, s, vt = svd3(T.reshape((-1, 3, 3)))
    shape = T.shape[:-2]
    return u.reshape(shape + (3, 3)), s.reshape(shape + (3,)), vt.reshape(shape + (3, 3))


def _null_lines_svd(T: Array) -> NullLines:
    return _lines_of_svd(*_svd(T))


def null_lines(T: Array) -> NullLines:
    """Left and right null vectors of each slice T[n] of tensors T (..., 3, 3, 3).

    Equal to the last singular vectors of np.linalg.svd, to rounding and up to sign. Over
    batches of at least ``_k.SMALL`` tensors they are read off the cofactors (``_k.Nulls``),
    on first use, and LAPACK is called only for the tensors where that is not as accurate;
    one tensor alone takes the same algorithm on Python floats (``_nulls_one``).
    """
    a = np.asarray(T, dtype=np.float64)
    if math.prod(a.shape[:-3]) < _k.SMALL:
        if a.size == 27:                       # a request's one tensor: on Python floats
            lines = slice_null_lines(a.reshape(27).tolist())
            if lines is not None:
                return NullLines.of_one(a, *lines)
        return _null_lines_svd(a)
    return NullLines(source=T if isinstance(T, np.ndarray) else a)


def _common_point(last: Array, second: Array, w_last: Array, w_second: Array) -> Array:
    """Unit point on every null line: smallest eigenvector of sum_n w l_n l_n^T."""
    m = (np.einsum("...ni,...nj->...ij", last * w_last[..., None], last)
         + np.einsum("...ni,...nj->...ij", second * w_second[..., None], second))
    _, vecs = np.linalg.eigh(m)
    out: Array = vecs[..., :, 0]
    return out


# what ``_line_blocks`` passes for a block's tensors and cofactors to a callback that reads
# only the lines, when the null lines are already known
_UNREAD = np.empty(0)


def _line_blocks(T: Array, nl: NullLines, each: BlockFn, tensors: bool = True) -> Array:
    """Call ``each`` on every block of T with its null lines, in the same pass as the null
    lines themselves when they are still to be computed; returns the items whose lines
    came from the SVD (the block's lines for them are not the final ones). With ``tensors``
    false ``each`` reads only the lines: when the null lines are known it gets ``_UNREAD``
    for the block's tensors and cofactors, which are not made (1 ms over 10,000 tensors)."""
    if nl.pending_for(T):
        nl.run(each)
        return nl.fallback()
    flat = np.asarray(T, dtype=np.float64).reshape((-1, 3, 3, 3))
    m = flat.shape[0]
    L, R = nl.left.reshape((m, 3, 3)), nl.right.reshape((m, 3, 3))
    for start, stop in _k.chunks(m):
        X = _k.tensors_block(flat, start, stop) if tensors else _UNREAD
        each(start, stop, X, _k.slice_cofactors(X) if tensors else _UNREAD,
             _k.to_cm(L, start, stop, (3, 3), (1, 0)), _k.to_cm(R, start, stop, (3, 3), (1, 0)))
    return nl.fallback()


def _redo(nl: NullLines, m: int, unsure: Array, fallback: Array) -> Array:
    """Items the block path hands to the trailing-axis code: those whose null lines or common
    points the cofactors could not give, and those with a rank-1 slice (Remark 1)."""
    unsure[fallback] = True
    return np.flatnonzero(unsure | np.any(nl.rank_one.reshape((m, 3)), axis=-1))


def _epipoles(T: Array, nl: NullLines, skip: Array | None = None) -> tuple[Array, Array]:
    """(e21, e31) from the null lines (the trailing-axis code below over small batches); the
    items skip (flat indices, over large batches only) get (0, 0, 1) for both."""
    if not isinstance(T, np.ndarray) or T.size < 27 * _k.SMALL:
        return _epipoles_small(T, nl)
    batch = T.shape[:-3]
    m = math.prod(batch)
    e21, e31 = np.empty((m, 3)), np.empty((m, 3))
    unsure = np.zeros(m, dtype=bool)

    def each(start: int, stop: int, X: Array, cof: Array, Lb: Array, Rb: Array) -> None:
        a, b, ok = _k.common_points(Lb, Rb)
        _k.from_cm(e21, start, a)
        _k.from_cm(e31, start, b)
        unsure[start:stop] = ~np.all(ok, axis=0)

    redo = _redo(nl, m, unsure, _line_blocks(T, nl, each, tensors=False))
    if skip is not None and skip.size:
        e21[skip] = e31[skip] = (0.0, 0.0, 1.0)
        redo = np.setdiff1d(redo, skip, assume_unique=True)
    if redo.size:
        flat = np.asarray(T, dtype=np.float64).reshape((m, 3, 3, 3))
        e21[redo], e31[redo] = _epipoles_small(flat[redo], nl.svd_lines(flat, redo))
    return e21.reshape(batch + (3,)), e31.reshape(batch + (3,))


def _epipoles_small(T: Array, nl: NullLines) -> tuple[Array, Array]:
    """(e21, e31) from the null lines, minding the rank-1 slices of Remark 1.

    A rank-1 slice ``x y^T`` arises when X[:, n] ~ e21 (then every left null line passes
    through e21, but its right null lines need not pass through e31) or when Y[:, n] ~ e31
    (the other way round). For such slices both readings are tried and the one whose canonical
    cameras reproduce T best is kept.
    """
    if not some(nl.rank_one):
        if T.size == 27:         # one tensor: the common points on Python floats, if ok
            both = common_points_one(nl)
            if both is not None:
                shape = T.shape[:-3] + (3,)
                return np.array(both[:3]).reshape(shape), np.array(both[3:]).reshape(shape)
        # both sides at once: the smallest eigenvectors of sum_n l_n l_n^T, left and right
        # (..., 2, 3, 3) by concatenate (np.stack's Python layer costs more than the copy on
        # a few tensors)
        lines = np.concatenate((nl.left[..., None, :, :], nl.right[..., None, :, :]), axis=-3)
        _, vecs = np.linalg.eigh(np.einsum("...ni,...nj->...ij", lines, lines))
        return vecs[..., 0, :, 0], vecs[..., 1, :, 0]
    one = nl.rank_one.astype(float)
    ones, zeros = np.ones_like(one), np.zeros_like(one)
    e21 = _common_point(nl.left, nl.left2, ones, zeros)
    e31 = _common_point(nl.right, nl.right2, ones, zeros)
    best = rebuild_error(T, canonical_cameras(T, e21, e31))
    for choice in range(8):
        left_side = np.array([(choice >> n) & 1 for n in range(3)], dtype=float)
        wl = one * left_side                    # rank-1 slices read on the left
        wr = one * (1.0 - left_side)            # rank-1 slices read on the right
        a = _common_point(nl.left, nl.left2, 1.0 - wr, wl)
        b = _common_point(nl.right, nl.right2, 1.0 - wl, wr)
        err = rebuild_error(T, canonical_cameras(T, a, b))
        better = err < best
        e21 = np.where(better[..., None], a, e21)
        e31 = np.where(better[..., None], b, e31)
        best = np.minimum(err, best)
    return e21, e31


def common_points_one(nl: NullLines) -> tuple[float, ...] | None:
    """(e21, e31) of one tensor without rank-1 slices as six floats, read off the cofactors
    of its null lines (``_nulls_one.common_point``); None where eigh must decide."""
    left, right = nl._floats if nl._floats is not None else (
        nl.left.reshape(3, 3).tolist(), nl.right.reshape(3, 3).tolist())
    a = common_point(left)
    b = common_point(right) if a is not None else None
    return None if a is None or b is None else (*a, *b)


def epipoles_from_null_lines(T: Array, nl: NullLines, skip: Array | None = None
                             ) -> tuple[Array, Array]:
    """(e21, e31) from null lines already computed for T; over a large batch, the items skip
    (flat indices) are not computed, and get (0, 0, 1)."""
    return _epipoles(T, nl, skip)


def epipoles_from_tensor(T: Array) -> tuple[Array, Array]:
    """(e21, e31) of unit norm: the common points of the left and of the right null lines."""
    return _epipoles(T, null_lines(T))


def columns(T: Array, v: Array) -> Array:
    """The 3x3 matrix whose column n is T[n] v, (..., 3, 3)."""
    out: Array = np.swapaxes(np.einsum("...nuv,...v->...nu", T, v), -1, -2)
    return out


def columns_t(T: Array, v: Array) -> Array:
    """The 3x3 matrix whose column n is T[n]^T v."""
    out: Array = np.swapaxes(np.einsum("...nuv,...u->...nv", T, v), -1, -2)
    return out


def fundamentals_from_tensor(T: Array, e21: Array, e31: Array) -> tuple[Array, Array]:
    """``F_12 = [e21]x [T[n] e31]_n`` and ``F_13 = [e31]x [T[n]^T e21]_n``, unit norm."""
    T, e21, e31 = np.asarray(T), np.asarray(e21), np.asarray(e31)
    if max(T.size // 27, e21.size // 3, e31.size // 3) < _k.SMALL:
        F12 = skew(e21) @ columns(T, e31)
        F13 = skew(e31) @ columns_t(T, e21)
        return unit(F12, 2), unit(F13, 2)
    batch = np.broadcast_shapes(T.shape[:-3], e21.shape[:-1], e31.shape[:-1])
    m = math.prod(batch)
    flat = np.broadcast_to(T, batch + (3, 3, 3)).reshape((m, 3, 3, 3))
    a = np.broadcast_to(e21, batch + (3,)).reshape((m, 3))
    b = np.broadcast_to(e31, batch + (3,)).reshape((m, 3))
    F12, F13 = np.empty((m, 3, 3)), np.empty((m, 3, 3))
    for start, stop in _k.chunks(m):
        f12, f13, _, _ = _k.fundamentals_block(_k.tensors_block(flat, start, stop),
                                               _k.to_cm(a, start, stop, (3,)),
                                               _k.to_cm(b, start, stop, (3,)))
        _k.from_cm(F12, start, f12)
        _k.from_cm(F13, start, f13)
    return F12.reshape(batch + (3, 3)), F13.reshape(batch + (3, 3))


def canonical_cameras(T: Array, e21: Array, e31: Array) -> Array:
    """P1 = [I|0], P2 = [[T[n] e31] | e21], P3 = [(e31 e31^T - I)[T[n]^T e21] | e31].

    With unit epipoles these reproduce T exactly through eq. 22 (Hartley & Zisserman 15.1).
    Returns (..., 3, 3, 4).
    """
    batch = T.shape[:-3]
    P1 = np.broadcast_to(np.eye(3, 4), batch + (3, 4))
    X = columns(T, e31)
    Y = (e31[..., :, None] * e31[..., None, :] - np.eye(3)) @ columns_t(T, e21)
    P2 = np.concatenate([X, e21[..., :, None]], axis=-1)
    P3 = np.concatenate([Y, e31[..., :, None]], axis=-1)
    return np.stack([P1, P2, P3], axis=-3)


@dataclass(frozen=True)
class Decomposition:
    e21: Array          # (..., 3)
    e31: Array          # (..., 3)
    F12: Array          # (..., 3, 3)
    F13: Array          # (..., 3, 3)
    cameras: Array      # (..., 3, 3, 4): canonical P1, P2, P3
    null: NullLines
    rebuild_error: Array  # (...): |T - T(cameras)| / |T| up to scale and sign


def decompose(T: Array) -> Decomposition:
    """Epipoles, fundamental matrices and canonical cameras of a unit tensor (..., 3, 3, 3)."""
    T = np.asarray(T, dtype=np.float64)
    nl = null_lines(T)
    batch = T.shape[:-3]
    m = math.prod(batch)
    if m < _k.SMALL:
        return _decompose_small(T, nl)
    e21, e31 = np.empty((m, 3)), np.empty((m, 3))
    F12, F13 = np.empty((m, 3, 3)), np.empty((m, 3, 3))
    P, err = np.empty((m, 3, 3, 4)), np.empty(m)
    unsure = np.zeros(m, dtype=bool)

    def each(start: int, stop: int, X: Array, cof: Array, Lb: Array, Rb: Array) -> None:
        a, b, ok = _k.common_points(Lb, Rb)
        f12, f13, Xc, Yt = _k.fundamentals_block(X, a, b)
        cams, Y = _k.cameras_block(a, b, Xc, Yt)
        for out, block in ((e21, a), (e31, b), (F12, f12), (F13, f13), (P, cams)):
            _k.from_cm(out, start, block)
        err[start:stop] = _k.rebuild_block(X, a, b, Xc, Y)
        unsure[start:stop] = ~np.all(ok, axis=0)

    redo = _redo(nl, m, unsure, _line_blocks(T, nl, each))
    if redo.size:
        flat = T.reshape((m, 3, 3, 3))
        d = _decompose_small(flat[redo], nl.svd_lines(flat, redo))
        e21[redo], e31[redo], F12[redo], F13[redo] = d.e21, d.e31, d.F12, d.F13
        P[redo], err[redo] = d.cameras, d.rebuild_error
    return Decomposition(e21=e21.reshape(batch + (3,)), e31=e31.reshape(batch + (3,)),
                         F12=F12.reshape(batch + (3, 3)), F13=F13.reshape(batch + (3, 3)),
                         cameras=P.reshape(batch + (3, 3, 4)), null=nl,
                         rebuild_error=err.reshape(batch))


def _decompose_small(T: Array, nl: NullLines) -> Decomposition:
    e21, e31 = _epipoles_small(T, nl)
    F12, F13 = fundamentals_from_tensor(T, e21, e31)
    P = canonical_cameras(T, e21, e31)
    return Decomposition(e21=e21, e31=e31, F12=F12, F13=F13, cameras=P, null=nl,
                         rebuild_error=rebuild_error(T, P))


def rebuild_error(T: Array, P: Array) -> Array:
    """``min_s |T - s T(P)| / |T|``: how well the cameras P (..., 3, 3, 4) reproduce T."""
    R = tensor_from_cameras(P[..., 0, :, :], P[..., 1, :, :], P[..., 2, :, :])
    t = T / norm(T, 3)[..., None, None, None]
    r = unit(R, 3)
    c = np.sum(t * r, axis=(-1, -2, -3))
    return norm(t - c[..., None, None, None] * r, 3)


def tensors_of_other_views(P: Array) -> tuple[Array, Array]:
    """Unit tensors of views 2 and 3 (orders (2, 3, 1) and (3, 1, 2)) from cameras."""
    P1, P2, P3 = P[..., 0, :, :], P[..., 1, :, :], P[..., 2, :, :]
    return unit(tensor_from_cameras(P2, P3, P1), 3), unit(tensor_from_cameras(P3, P1, P2), 3)


__all__ = ["Decomposition", "NullLines", "canonical_cameras", "canonical_tensor", "decompose",
           "epipoles_from_tensor", "fundamentals_from_tensor", "null_lines", "rebuild_error",
           "tensors_of_other_views"]
