"""Validation at the entry, exact power-of-two conditioning, and small shared helpers."""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Iterable, Sequence
from operator import mul
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError, ZeroVectorError

# numpy arrays of floats or booleans; shapes are stated in each docstring.
Array = NDArray[Any]


def _index_of_first(mask: Any) -> tuple[int, ...] | None:
    hits = np.argwhere(mask)
    return tuple(int(i) for i in hits[0]) if hits.size else None


def _where(name: str, index: tuple[int, ...] | None) -> str:
    if not index:
        return name
    return name + "".join(f"[{i}]" for i in index)


def as_array(x: Any, core: tuple[int, ...], name: str) -> Array:
    """Return ``x`` as a float64 array whose trailing dimensions are ``core``.

    Raises InvalidInputError when the shape is wrong or an entry is not finite.
    """
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be an array of numbers of shape (..., "
                                f"{', '.join(map(str, core))})", field=name) from exc
    if a.ndim < len(core) or a.shape[a.ndim - len(core):] != core:
        raise InvalidInputError(
            f"{name} must have shape (..., {', '.join(map(str, core))}); got {a.shape}",
            field=name)
    # one sum decides when it is finite (a non-finite entry makes it inf or NaN); only when it
    # is not are the entries looked at one by one; a sum of finite entries may overflow,
    # which is only a reason to look closer, not a warning for the log
    with np.errstate(over="ignore", invalid="ignore"):
        total = np.add.reduce(a, axis=None)
    if math.isfinite(total):
        return a
    bad = ~np.isfinite(a)
    if bad.any():
        item = bad.reshape(a.shape[:a.ndim - len(core)] + (-1,)).any(axis=-1)
        index = _index_of_first(item)
        raise InvalidInputError(f"{_where(name, index)} has a non-finite entry", field=name,
                                index=index)
    return a


def condition(a: Array, ncore: int, name: str, *, allow_zero: bool = False) -> Array:
    """Scale each item by a power of two so that its largest entry lies in [0.5, 1).

    The scaling is exact in binary floating point, so the result of any homogeneous formula
    on the conditioned item is the same, up to a positive factor, as on the original, and
    entries of 1e+-300 neither overflow nor underflow in later products.
    """
    axes = tuple(range(a.ndim - ncore, a.ndim))
    # np.maximum.reduce is what np.max calls, without the wrapper's cost on tiny arrays
    m = np.maximum.reduce(np.abs(a), axis=axes, keepdims=True) if a.size else np.zeros(a.shape)
    if not allow_zero:
        zero = m == 0
        if zero.any():
            index = _index_of_first(np.asarray(zero.reshape(a.shape[:a.ndim - ncore])))
            raise ZeroVectorError(f"{_where(name, index)} is zero, which represents no "
                                  "geometric object", field=name, index=index)
    # a zero item gets the exponent 0 and stays zero, as with any other exponent
    _, e = np.frexp(m)
    out: Array = np.ldexp(a, -e)
    return out


# The direct paths divide by the norm straight from the input where that is the careful path's
# quotient: no square overflows below _DIRECT_MAX, and no squared norm above _DIRECT_MIN_SQUARE
# has lost bits to underflow (a NaN fails both comparisons).
_DIRECT_MAX = 1e140
_DIRECT_MIN_SQUARE = 1e-280
_DIRECT_MAX_SQUARE = _DIRECT_MAX * _DIRECT_MAX


# The one size threshold between a request's few items and a batch. Under SMALL items the
# lanes formulas run item by item on Python floats (the camera constructions) and the rest of
# the core keeps its trailing-axis code (few numpy calls over tiny arrays); from SMALL on the
# lanes run on arrays, and the items-last kernels of ``_kernels`` (long loops over the items)
# and the one-pass path of ``validated_unit`` take over. Measured for the three views
# (bench/core_ab.py, in turns, one process per tree): a block of triples as arrays, about 1,350
# numpy calls since the cameras' formulas run once per group, took 1.05 ms at 24 triples and
# 1.24 ms at 100, 10 triples as floats 0.55 ms (55 us a triple): the two cost the same near
# 20 triples. The SVDs of the slices of fewer than SMALL tensors are LAPACK's, of more
# ``_sym3.svd3``'s (``decompose._svd``, measured there).
SMALL = 24


def validated_unit(x: Any, core: tuple[int, ...], name: str) -> Array:
    """``unit(condition(as_array(x, core, name), len(core), name), len(core))``: finite,
    non-zero items of shape ``core``, each divided by its Frobenius norm.

    Over large batches whose squared norms are all finite and far from underflow (the usual
    case) the norms come from one fused pass and the power-of-two conditioning is skipped: it
    cancels in the quotient, so the result is the same to rounding. Anything else (a
    non-finite entry, a zero item, magnitudes near the ends of the exponent range) takes the
    careful path, which also raises the errors.
    """
    if not isinstance(x, np.ndarray) or x.size < SMALL * math.prod(core):
        return _validated_unit_direct(x, core, name)
    a = np.asarray(x, dtype=np.float64)
    k = math.prod(core)
    if a.ndim >= len(core) and a.shape[a.ndim - len(core):] == core:
        flat = a.reshape((-1, k))
        n2 = np.einsum("ij,ij->i", flat, flat)
        if bool(np.all((n2 > _DIRECT_MIN_SQUARE) & (n2 < 1e280))):   # False for NaN, inf
            return _divide_rows(flat, np.sqrt(n2)).reshape(a.shape)
    return unit(condition(as_array(x, core, name), len(core), name), len(core))


def _divide_rows(flat: Array, s: Array) -> Array:
    """flat[i] / s[i] for every row i of a 2D array. (Dividing wide rows CHUNK at a time by a
    repeated divisor, once 1.6x faster for tensors, now took 0.81-0.87x the time of this at
    24-100 tensors and 1.01-1.04x at 10,000-100,000: within noise, in turns.)"""
    out: Array = flat / s[:, None]
    return out


def _direct_unit(a: Array, ncore: int) -> Array | None:
    """Each item of a (non-empty) over its last ``ncore`` axes divided by its norm, or None
    where the careful path is needed."""
    if np.maximum.reduce(np.abs(a), axis=None) < _DIRECT_MAX:
        n2 = np.add.reduce(a * a, axis=tuple(range(a.ndim - ncore, a.ndim)), keepdims=True)
        if _DIRECT_MIN_SQUARE < np.minimum.reduce(n2, axis=None):
            out: Array = a / np.sqrt(n2)
            return out
    return None


def _validated_unit_direct(x: Any, core: tuple[int, ...], name: str) -> Array:
    """``validated_unit`` on a few items (a request's one tensor or line): where every squared
    norm lies far from the ends of the exponent range, ``a / |a|`` straight from the input.
    That is the careful path's quotient bit for bit: its power-of-two scaling is exact, so it
    scales the squares, their sum and the square root exactly and cancels in the quotient.
    Anything else takes the careful path, which also raises the errors."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        a = None
    if (a is not None and a.size and a.ndim >= len(core)
            and a.shape[a.ndim - len(core):] == core):
        out = _direct_unit(a, len(core))
        if out is not None:
            return out
    return unit(condition(as_array(x, core, name), len(core), name), len(core))


def unit_floats_of_tensor(x: Any) -> list[float] | None:
    """``unit_tensor_of_floats`` as the 27 Python floats of the unit tensor ([n][u][v])."""
    flat = _tensor_floats(x)
    if flat is None:
        return None
    # every entry is finite and below _DIRECT_MAX where the sum of the squares is below its
    # square (a NaN or an inf fails the test, and fsum raises where the sum overflows); the
    # rare tensors of entries below it whose sum is not take the careful path
    try:
        n2 = math.fsum([v * v for v in flat])
    except OverflowError:
        return None
    if not _DIRECT_MIN_SQUARE < n2 < _DIRECT_MAX_SQUARE:
        return None
    s = math.sqrt(n2)
    return [v / s for v in flat]


def unit_floats_of_vectors(x: Any, most: int) -> list[list[float]] | None:
    """``validated_unit(x, (3,))`` of a list of at most ``most`` 3-vectors given as Python
    floats (a request's few lines or points), or as a float64 array of them (a large body's
    decoding gives arrays: the same few lines then take the same path, so that an answer does
    not depend on how its body was read), as lists of floats: each vector divided by its
    norm, summed in numpy's order (the same quotient bit for bit); None for anything else or
    where the careful path is needed (whose errors the caller's validation then raises)."""
    if (type(x) is np.ndarray and x.dtype == np.float64 and x.ndim == 2
            and x.shape[1] == 3 and len(x) <= most):
        x = x.tolist()
    if type(x) is not list or not 0 < len(x) <= most:
        return None
    out = []
    for v in x:
        if type(v) is not list or len(v) != 3:
            return None
        a, b, c = v
        if not (type(a) is float and type(b) is float and type(c) is float):
            return None
        if not max(abs(a), abs(b), abs(c)) < _DIRECT_MAX:     # False for NaN
            return None
        n2 = a * a + b * b + c * c
        if not n2 > _DIRECT_MIN_SQUARE:
            return None
        n = math.sqrt(n2)
        out.append([a / n, b / n, c / n])
    return out


def _tensor_floats(x: Any) -> list[float] | None:
    """The 27 entries of one tensor given as nested lists of Python floats, in order
    [n][u][v]; None for anything else."""
    if type(x) is not list or len(x) != 3:
        return None
    flat: list[float] = []
    for slab in x:
        if type(slab) is not list or len(slab) != 3:
            return None
        r0, r1, r2 = slab
        if not (type(r0) is list and type(r1) is list and type(r2) is list
                and len(r0) == len(r1) == len(r2) == 3):
            return None
        flat += r0
        flat += r1
        flat += r2
    if set(map(type, flat)) != {float}:
        return None
    return flat


def unit_tensor_of_floats(x: Any) -> Array | None:
    """``validated_unit(x, (3, 3, 3))`` of one tensor given as nested lists of Python floats
    (a request's body), checked and normalised in plain Python with one numpy call; None for
    anything else, or where the careful path is needed (a squared norm of _DIRECT_MAX^2 or
    more, or of _DIRECT_MIN_SQUARE or less), whose errors the caller's validated_unit
    then raises. Inside the server each numpy call on a tiny array costs 2-3x its
    micro-benchmark time (bench/inflation_bench.py). The norm is math.fsum's, correctly
    rounded, so the result may differ from numpy's pairwise sum in the last bit."""
    flat = unit_floats_of_tensor(x)
    if flat is None:
        return None
    out: Array = np.array(flat).reshape(3, 3, 3)
    return out


def validated_unit_pair(a: Any, b: Any, core: tuple[int, ...]) -> tuple[Array, Array] | None:
    """``validated_unit`` of two inputs of one shape (a request's two vectors) in one pass, or
    None when anything is off (different shapes, not numbers, the careful path needed): the
    caller then validates them one by one, which raises the errors. Each item is computed by
    the same operations as ``_validated_unit_direct``, so the result is the same bit for bit.
    A batch too long for it is told by its length, before any copy (over 10,000 lines the
    copy of both cost about 100 us, only to be dropped)."""
    k = math.prod(core)
    for v in (a, b):
        items = v.size if isinstance(v, np.ndarray) else len(v) * k if isinstance(
            v, (list, tuple)) else 0
        if items >= SMALL * k:
            return None
    try:
        x = np.asarray((a, b), dtype=np.float64)
    except (TypeError, ValueError):
        return None
    axes = len(core)
    if (x.ndim < axes + 1 or x.shape[x.ndim - axes:] != core
            or not 0 < x.size < 2 * SMALL * k):
        return None
    out = _direct_unit(x, axes)
    return None if out is None else (out[0], out[1])


def _over_flags(flags: Any, ufunc: np.ufunc, python: Callable[[Iterable[bool]], bool]) -> bool:
    # the flags of a request's few items (fewer than SMALL, at most three flags each: the
    # pairs of a triple) are read as a list: there a ufunc reduction costs several times more
    # (cold in the server's caches: about 22 us against 9)
    if flags.size >= 3 * SMALL:
        return bool(ufunc.reduce(flags, axis=None))
    if flags.ndim == 0:
        return bool(flags)
    return python(flags.tolist() if flags.ndim == 1 else flags.reshape(-1).tolist())


def every(flags: Any) -> bool:
    """np.all of an array of booleans (or a numpy bool) over every axis."""
    return _over_flags(flags, np.logical_and, all)


def some(flags: Any) -> bool:
    """np.any of an array of booleans (or a numpy bool) over every axis."""
    return _over_flags(flags, np.logical_or, any)


def norm(a: Array, ncore: int = 1) -> Array:
    # np.add.reduce is what np.sum calls, without the wrapper's cost on tiny arrays
    axes = tuple(range(a.ndim - ncore, a.ndim))
    out: Array = np.sqrt(np.add.reduce(a * a, axis=axes))
    return out


def unit(a: Array, ncore: int = 1) -> Array:
    """Divide each item by its Frobenius norm (a positive factor); zero items stay zero."""
    n = norm(a, ncore)
    n = n.reshape(n.shape + (1,) * ncore)
    out: Array = a / np.where(n == 0, 1.0, n)
    return out


def cross(a: Array, b: Array) -> Array:
    """Cross product over the last axis (faster than np.cross on small batches)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def skew(v: Array) -> Array:
    """[v]x with [v]x w = v x w, shape (..., 3, 3)."""
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1),
                     np.stack([-y, x, z], -1)], -2)


def det3(m: Array) -> Array:
    """Determinant of (..., 3, 3) by the rule of Sarrus (exact formula, vectorised)."""
    out: Array = (m[..., 0, 0] * (m[..., 1, 1] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 1])
                  - m[..., 0, 1] * (m[..., 1, 0] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 0])
                  + m[..., 0, 2] * (m[..., 1, 0] * m[..., 2, 1] - m[..., 1, 1] * m[..., 2, 0]))
    return out


def det3_cols(a: Array, b: Array, c: Array) -> Array:
    """d(a, b, c): the determinant of the matrix with columns a, b, c (docs/conventions.md §2)."""
    out: Array = np.sum(a * cross(b, c), axis=-1)
    return out


# --- lanes --------------------------------------------------------------------------------
# A per-item formula is written once, as straight-line arithmetic over "lanes": each quantity
# of the item is one Python float (one item) or one numpy array holding it for every item of a
# block (many items). + - * / and sqrt round the same way on both (IEEE 754, correctly
# rounded), so the two give the same bits and a batch equals a loop exactly. Branches are
# masks: comparisons combine with & and |, and ^ True negates (on Python bools as on arrays
# of them); a lane is picked by arithmetic that is exact (x * mask is x or 0, n + (n == 0) is
# n or 1); a loop or a computation stops when no lane needs it (``every``, ``some``). Python
# floats raise where arrays give inf or NaN (a square root below zero, a division by zero),
# so a formula divides by, or takes the square root of, only what it tested in every lane it
# goes on with (the arrays' lanes run under np.errstate for the others).


class Lanes:
    """The operations of a lanes formula that differ between floats and arrays.

    A formula whose item holds a few members of one kind (the three cameras of a triple, the
    three F's) is written for one member and applied to a *group* of them with ``each``:
    floats run it member by member, arrays once, over lanes that hold that quantity of every
    member of every item of the block (as many numpy calls as for one member). A group is,
    for floats, the list of its members (each a structure of tuples and lists of lanes); for
    arrays, one such structure whose lanes are arrays [member, item]. ``members`` lists a
    group's members (arrays: views), ``field`` takes the i-th part of every member, and
    ``rotate`` the members from the s-th on, then the first s, so that the pairs (c, c + s)
    of a group of cameras taken cyclically are two groups of as many members. The same
    operations on every lane, so floats and arrays still give the same bits."""

    __slots__ = ("_each", "combine", "every", "field", "members", "products", "rotate", "some",
                 "sqrt")

    def __init__(self, sqrt: Callable[[Any], Any], every: Callable[[Any], bool],
                 some: Callable[[Any], bool], products: Callable[[Any, Any], Any],
                 combine: Callable[[Any, Any], Any], each: Callable[..., Any],
                 members: Callable[[Any], list[Any]], field: Callable[[Any, int], Any],
                 rotate: Callable[[Any, int], Any]) -> None:
        self.sqrt, self.every, self.some = sqrt, every, some
        # products(u, v): the lanes u[a] v[b] of two 3-vectors, b fastest; combine(A, p): the
        # lanes sum_k A[n][k] p[k] (9 of them) for each row n of A (one matrix for every lane,
        # or, for arrays, one per lane on the last axis). Arrays do the sums in one matrix
        # product, whose order of summation is BLAS's: equal to the floats' to rounding, not
        # bit for bit.
        self.products, self.combine = products, combine
        # each(f, *groups): the group of f(*members, lanes) over the members of the groups
        self._each, self.members, self.field, self.rotate = each, members, field, rotate

    def each(self, f: Callable[..., Any], *groups: Any) -> Any:
        """The group of f(*members, self) over the members of ``groups``."""
        return self._each(f, groups, self)


def _products_floats(u: Sequence[float], v: Sequence[float]) -> list[float]:
    u0, u1, u2 = u
    v0, v1, v2 = v
    return [u0 * v0, u0 * v1, u0 * v2, u1 * v0, u1 * v1, u1 * v2, u2 * v0, u2 * v1, u2 * v2]


def _combine_floats(A: Sequence[Sequence[float]], p: Sequence[float]) -> list[float]:
    p0, p1, p2, p3, p4, p5, p6, p7, p8 = p
    return [a0 * p0 + a1 * p1 + a2 * p2 + a3 * p3 + a4 * p4 + a5 * p5 + a6 * p6 + a7 * p7
            + a8 * p8 for a0, a1, a2, a3, a4, a5, a6, a7, a8 in A]


def _each_floats(f: Callable[..., Any], groups: Sequence[list[Any]], lanes: Lanes
                 ) -> list[Any]:
    if len(groups) == 1:
        return [f(m, lanes) for m in groups[0]]
    return [f(*members, lanes) for members in zip(*groups, strict=True)]


def _members_floats(group: list[Any]) -> list[Any]:
    return group


def _field_floats(group: list[Any], i: int) -> list[Any]:
    return [m[i] for m in group]


def _rotate_floats(group: list[Any], s: int) -> list[Any]:
    return group[s:] + group[:s]


def _products_arrays(u: Array, v: Array) -> Array:
    out: Array = (u[:, None] * v[None, :]).reshape((-1,) + u.shape[1:])
    return out


def _combine_arrays(A: Array, p: Array) -> Array:
    out: Array = A @ p if A.ndim == 2 else np.einsum("nkb,kb->nb", A, p)
    return out


def _each_arrays(f: Callable[..., Any], groups: Sequence[Any], lanes: Lanes) -> Any:
    return f(*groups, lanes)


def _tree(f: Callable[[Array], Any], x: Any) -> Any:
    """f of every array of a structure of lists and tuples (as lists)."""
    return [_tree(f, y) for y in x] if isinstance(x, (list, tuple)) else f(x)


def _first(x: Any) -> Any:
    while isinstance(x, (list, tuple)):
        x = x[0]
    return x


def _members_arrays(group: Any) -> list[Any]:
    return [_tree(operator.itemgetter(c), group) for c in range(_first(group).shape[0])]


def _field_arrays(group: Any, i: int) -> Any:
    return group[i]


def _rotate_arrays(group: Any, s: int) -> Any:
    return _tree(lambda a: np.concatenate((a[s:], a[:s])), group)


FLOATS = Lanes(math.sqrt, bool, bool, _products_floats, _combine_floats, _each_floats,
               _members_floats, _field_floats, _rotate_floats)
ARRAYS = Lanes(np.sqrt, lambda c: bool(np.all(c)), lambda c: bool(np.any(c)),
               _products_arrays, _combine_arrays, _each_arrays, _members_arrays, _field_arrays,
               _rotate_arrays)


def unit_lanes(v: Sequence[Any], lanes: Lanes) -> list[Any]:
    """v / |v| over lanes, the squares summed in the order of v; zero stays zero."""
    n = lanes.sqrt(sum(map(mul, v, v)))
    s = n + (n == 0.0)                              # 1 for zero, n itself (exactly) otherwise
    return [x / s for x in v]


def unit3_lanes(v: Sequence[Any], lanes: Lanes) -> list[Any]:
    """``unit_lanes`` of three lanes, written out (the same operations: 0 + x0^2 = x0^2)."""
    a, b, c = v
    n = lanes.sqrt((a * a + b * b) + c * c)
    s = n + (n == 0.0)
    return [a / s, b / s, c / s]


def unit4_lanes(v: Sequence[Any], lanes: Lanes) -> list[Any]:
    """``unit_lanes`` of four lanes, written out."""
    a, b, c, d = v
    n = lanes.sqrt(((a * a + b * b) + c * c) + d * d)
    s = n + (n == 0.0)
    return [a / s, b / s, c / s, d / s]


# The one memory block size of the core: the items-last code (the lanes over arrays, the
# kernels of ``_kernels``) walks a batch CHUNK items at a time.
# Larger blocks mean fewer numpy calls per item, smaller ones keep a block's temporaries in the L2
# cache. On an Intel Xeon with 2 MB of L2, in-process A/B, calls alternating, with malloc as the
# service sets it (app/runtime/allocator.py): against 2048, 4096 took 0.93-0.98x the time at N =
# 100,000 (the 42 constraints 0.958, construction 0.978, epipoles and F's 0.930) and 0.93-1.03x at
# 3,000-10,000 (construction at 10,000 1.027); against 8192, 2048 had been about 10% faster for the
# constraints and 20% for the construction. With glibc's default thresholds 4096 was 5-40% slower at
# 10,000: its blocks were faulted in again each time. On an AMD EPYC with 512 KB of L2 (N = 100,000,
# best of 5 in two runs, 4096 against the others): 2048 took 1.08-1.29x the time, 1024 1.34-1.62x,
# and 8192 was 0.88-1.03x for the construction, 0.72-0.97x for the constraints (0.72 against a slow
# turn of 4096) and 0.90-0.93x for the epipoles and F's: CHUNK stays 4096, within about 10% of the
# best on both hosts, where 8192 was 10-20% behind on the Intel one.
CHUNK = 4096
