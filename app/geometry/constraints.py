"""The algebraic equations of the manifold of trifocal tensors (paper 5.4-5.5;
docs/conventions.md §2).

Every family is evaluated on T / ||T||_F, and reported as absolute values, so that a verdict
does not change when T is multiplied by any non-zero number (the degree-3 families change
sign with T; the null vectors of the epipolar family have no sign of their own).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from . import _constraint_kernels as _ck
from . import _kernels as _k
from ._arrays import ARRAYS, FLOATS, Array, condition, cross, det3, every, norm, some, unit
from .decompose import NullLines, _line_blocks, null_lines

UNORDERED = ((0, 1), (0, 2), (1, 2))
FAMILIES = ("rank", "epipolar", "vertical", "row", "column", "extended_rank")
FAMILY_SIZES = {"rank": 3, "epipolar": 2, "vertical": 9, "row": 9, "column": 9,
                "extended_rank": 10}
# Monomials of det(l1 T[0] + l2 T[1] + l3 T[2]) in the order of the extended rank residuals:
# the three cubes (the rank constraints), then eqs. 29-35.
EXTENDED_MONOMIALS = ((0, 0, 0), (1, 1, 1), (2, 2, 2), (0, 0, 1), (0, 0, 2), (1, 1, 0),
                      (1, 1, 2), (2, 2, 0), (2, 2, 1), (0, 1, 2))
# A slice or a triple of null lines has rank exactly 2 when its second singular value exceeds
# this fraction of its first (the hypotheses of Theorems 4 and 5).
HYPOTHESIS_TOL = 1e-6
DEFAULT_TOLERANCE = 1e-8


def _settle_rank_one(last: Array, second: Array, rank_one: Array) -> Array:
    """Null lines, with those of rank-1 slices (a 2D null space) chosen through the point
    where the other two null lines meet, the only choice under which a trifocal tensor's
    lines concur (Remark 1)."""
    lines = last.copy()
    for n in range(3):
        if not bool(np.any(rank_one[..., n])):
            continue
        a, b = last[..., (n + 1) % 3, :], last[..., (n + 2) % 3, :]
        p = cross(a, b)
        v = (np.sum(p * second[..., n, :], -1)[..., None] * last[..., n, :]
             - np.sum(p * last[..., n, :], -1)[..., None] * second[..., n, :])
        ok = rank_one[..., n] & (norm(v) > 1e-12 * np.maximum(norm(p), 1e-300))
        lines[..., n, :] = np.where(ok[..., None], unit(v), last[..., n, :])
    return lines


def epipolar_residuals(T: Array, nl: NullLines | None = None) -> Array:
    """d of the three unit left null vectors, then of the three right ones (Prop. 21)."""
    nl = null_lines(T) if nl is None else nl
    left = _settle_rank_one(nl.left, nl.left2, nl.rank_one)
    right = _settle_rank_one(nl.right, nl.right2, nl.rank_one)
    return np.stack([det3(left), det3(right)], axis=-1)


def _q_indices(fixed_axis: int) -> tuple[Array, ...]:
    """Flat indices into T (27 entries) of the four vectors of each of the nine Q expressions
    of a family. ``fixed_axis`` is the tensor axis that runs along the vectors (0 vertical,
    1 row, 2 column); the pairs run over the other two axes, first pair outer."""
    others = [a for a in range(3) if a != fixed_axis]
    idx = np.empty((4, 9, 3), dtype=np.intp)
    for c, ((k, l_), (k2, l2)) in enumerate((p, q) for p in UNORDERED for q in UNORDERED):
        for slot, (x, y) in enumerate(((k, k2), (l_, k2), (k, l2), (l_, l2))):
            for r in range(3):
                pos = [0, 0, 0]
                pos[fixed_axis], pos[others[0]], pos[others[1]] = r, x, y
                idx[slot, c, r] = pos[0] * 9 + pos[1] * 3 + pos[2]
    return tuple(idx)


# vertical: Q(T[:,k2,k3], T[:,l2,k3], T[:,k2,l3], T[:,l2,l3]); row: Q(T[k1,:,k3], ...);
# column: Q(T[k1,k2,:], T[l1,k2,:], T[k1,l2,:], T[l1,l2,:]) (docs/conventions.md §2), all 27
# gathered at once.
_Q_INDEX = tuple(np.concatenate(parts) for parts in zip(*(_q_indices(a) for a in range(3)),
                                                         strict=True))


# Q = d(l1,l3,l4) d(l1,l2,l4) - d(l2,l3,l4) d(l1,l2,l3): the entries of T that make the
# columns of each of the four 3x3 matrices, for all 27 expressions, as one gather
# [det, expression, row, column].
_Q_MATRICES = np.transpose(np.stack(_Q_INDEX)[[[0, 2, 3], [0, 1, 3], [1, 2, 3], [0, 1, 2]]],
                           (0, 2, 3, 1))


def _extended_matrix() -> Array:
    """(10, 27): row m sums D[a, b, c] over the distinct orderings of monomial m's factors."""
    m = np.zeros((10, 27))
    for row, mono in enumerate(EXTENDED_MONOMIALS):
        for p in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
            a, b, c = mono[p[0]], mono[p[1]], mono[p[2]]
            m[row, a * 9 + b * 3 + c] = 1.0
    return m


_EXTENDED = _extended_matrix()


def constraint_residuals(T: Array, nl: NullLines | None = None) -> dict[str, Array]:
    """All 42 residuals, by family, as absolute values on a unit tensor (..., 3, 3, 3).

    They equal the formulas of docs/conventions.md (tests/reference.py) to rounding; small batches
    read every determinant off one gather (``_small_residuals``), large ones go block by
    block (``_fast_residuals``)."""
    nl = null_lines(T) if nl is None else nl
    return _residuals(np.asarray(T, dtype=np.float64), nl, summary=False)[0]


@dataclass(frozen=True)
class Theorem:
    satisfied: Array        # its equations hold within the tolerance
    hypotheses_hold: Array  # each T[n] of rank exactly 2, each triple of null lines too
    certified: Array        # satisfied and hypotheses_hold: the theorem proves T trifocal


@dataclass(frozen=True)
class AlgebraicCheck:
    residuals: dict[str, Array]   # family -> (..., count)
    max: dict[str, Array]         # family -> (...)
    satisfied: dict[str, Array]   # family -> (...)
    slice_rank_two: Array         # (..., 3): T[n] has rank >= 2
    null_lines_rank_two: Array    # (..., 2): left, right triples have rank >= 2
    theorem4: Theorem
    theorem5: Theorem
    tolerance: float


def _second_ratio(M: Array) -> Array:
    """s2 / s1 of each 3x3 matrix M (..., 3, 3) (0 for a zero matrix)."""
    s = np.linalg.svd(M, compute_uv=False)
    out: Array = s[..., 1] / np.where(s[..., 0] == 0, 1.0, s[..., 0])
    return out


def _ratios(nl: NullLines) -> Array:
    """Second-to-first singular value of the left and right null-line triples, (..., 2)."""
    return _second_ratio(np.stack([nl.left, nl.right], axis=-3))


def _rank_two(nl: NullLines) -> Array:
    """(2, K): whether the left and the right triple of null lines of each item of a
    trailing-axis NullLines (K, 3, 3) have rank 2 (s2 > HYPOTHESIS_TOL s1), as ``_ratios``
    says: from the bounds of ``_ck.lines_rank_two`` where they decide, which costs a few
    products, and from the singular values elsewhere."""
    out = np.empty((2,) + nl.left.shape[:-2], dtype=bool)
    for side, lines in enumerate((nl.left, nl.right)):
        yes, no = _ck.lines_rank_two(lines.transpose(2, 1, 0), HYPOTHESIS_TOL)
        out[side] = yes
        undecided = np.flatnonzero(~(yes | no))
        if undecided.size:
            out[side, undecided] = _second_ratio(lines[undecided]) > HYPOTHESIS_TOL
    return out


def check_algebraic(T: Array, tolerance: float = DEFAULT_TOLERANCE,
                    nl: NullLines | None = None, *, unit_norm: bool = False) -> AlgebraicCheck:
    """Residuals, verdicts per family, and Theorems 4 and 5 with their hypotheses checked.

    T (..., 3, 3, 3) at any scale: the families are evaluated on T / ||T||_F, each tensor
    conditioned by a power of two first (``_arrays.condition``: exact, so that entries of
    1e+-300 neither overflow nor underflow), and on T itself where every tensor already has
    unit norm (to 1e-12; then ``nl`` computed for T still serves in the same pass). With
    ``unit_norm`` the caller says so (``check_tensors``' validated tensors): not looked at.
    """
    T = np.asarray(T, dtype=np.float64)
    if not unit_norm:
        T = _at_unit_norm(T)
    nl = null_lines(T) if nl is None else nl
    residuals, mx, lines_two = _residuals(T, nl)
    ok = {k: v <= tolerance for k, v in mx.items()}
    slice_two = nl.slice_rank_two(HYPOTHESIS_TOL)
    if slice_two.ndim == 1:         # one tensor: its five flags as lists
        hyp = np.asarray(every(slice_two) and every(lines_two))
    else:
        hyp = np.asarray(np.logical_and.reduce(slice_two, axis=-1)
                         & np.logical_and.reduce(lines_two, axis=-1))
    eq4 = ok["rank"] & ok["epipolar"] & ok["vertical"]
    eq5 = ok["extended_rank"] & ok["epipolar"]
    return AlgebraicCheck(residuals=residuals, max=mx, satisfied=ok, slice_rank_two=slice_two,
                          null_lines_rank_two=lines_two,
                          theorem4=Theorem(eq4, hyp, eq4 & hyp),
                          theorem5=Theorem(eq5, hyp, eq5 & hyp), tolerance=tolerance)


def _at_unit_norm(T: Array) -> Array:
    """T itself if each tensor has unit norm to 1e-12, otherwise each tensor conditioned by a
    power of two and divided by its norm (zero tensors stay zero)."""
    flat = T.reshape((-1, 27))
    n2 = np.einsum("ij,ij->i", flat, flat)
    if every(np.abs(n2 - 1.0) <= 1e-12):
        return T
    return unit(condition(T, 3, "tensor", allow_zero=True), 3)


def _residuals(T: Array, nl: NullLines, summary: bool = True
               ) -> tuple[dict[str, Array], dict[str, Array], Array]:
    """The residuals by family, their maxima by family, and the null lines' rank-2 test
    (..., 2): block by block over large batches, from one gather over small ones. Without
    ``summary`` the large batches skip the maxima and the test (``_fast_residuals``); the
    gather gives them at no extra cost."""
    if math.prod(T.shape[:-3]) >= _k.SMALL:
        return _fast_residuals(T, nl, summary)
    return _small_residuals(T, nl)


# --- small batches: every determinant of the 42 residuals from one gather ------------------
#
# Over a few tensors each numpy call costs more than its arithmetic, so the determinants are
# written out as signed sums of six products of three entries and all taken at once from a
# source holding T (27 entries, [n][u][v]), the left and the right null lines (9 each, row n
# = line n), 1 and 0.

_ONE, _ZERO = 45, 46


def _det_terms(x: list[int], y: list[int], z: list[int]) -> list[tuple[int, int, int]]:
    """d(x, y, z) as the products of its six terms, signs (+, +, +, -, -, -)."""
    return [(x[0], y[1], z[2]), (x[1], y[2], z[0]), (x[2], y[0], z[1]),
            (x[0], y[2], z[1]), (x[1], y[0], z[2]), (x[2], y[1], z[0])]


def _dot_terms(x: list[int], y: list[int]) -> list[tuple[int, int, int]]:
    """x . y in the same form (its last three terms vanish)."""
    return [(x[0], y[0], _ONE), (x[1], y[1], _ONE), (x[2], y[2], _ONE)] + [(_ZERO,) * 3] * 3


def _gather_table() -> Array:
    """Indices into the source, (3 factors, 6 terms, 143): in order d of the left and of the
    right null lines (2); the four determinants of the 27 degree-six residuals in blocks of
    27, d(l1,l3,l4), d(l1,l2,l4), d(l2,l3,l4), d(l1,l2,l3) (as ``_Q_MATRICES``);
    D[a, b, c] = d(T[a][:, 0], T[b][:, 1], T[c][:, 2]) (27, as in tests/reference.py);
    and l_i . l_j (i < j) of the left, then the right null lines (6)."""
    def line(side: int, n: int) -> list[int]:
        return [27 + 9 * side + 3 * n + i for i in range(3)]

    def column(a: int, v: int) -> list[int]:
        return [9 * a + 3 * u + v for u in range(3)]

    rows = [_det_terms(line(0, 0), line(0, 1), line(0, 2)),
            _det_terms(line(1, 0), line(1, 1), line(1, 2))]
    for a, b, c in ((0, 2, 3), (0, 1, 3), (1, 2, 3), (0, 1, 2)):
        rows += [_det_terms(*(list(_Q_INDEX[slot][e]) for slot in (a, b, c)))
                 for e in range(27)]
    rows += [_det_terms(column(a, 0), column(b, 1), column(c, 2))
             for a in range(3) for b in range(3) for c in range(3)]
    rows += [_dot_terms(line(side, i), line(side, j))
             for side in (0, 1) for i, j in ((0, 1), (0, 2), (1, 2))]
    out: Array = np.array(rows, dtype=np.intp).transpose(2, 1, 0)
    return out


_GATHER = _gather_table()
_GATHER_FLAT = _GATHER.reshape(-1)
_TERMS = _GATHER.shape[1] * _GATHER.shape[2]
_TERM_SIGNS = np.array([1.0, 1.0, 1.0, -1.0, -1.0, -1.0])
_SOURCE_TAIL = np.array([[1.0, 0.0]])
_SOURCE_TAIL_ONE = _SOURCE_TAIL[0]


def _small_residuals(T: Array, nl: NullLines) -> tuple[dict[str, Array], dict[str, Array],
                                                         Array]:
    """constraint_residuals, their maxima and the null lines' rank-2 test for a few tensors:
    one gather of every factor, two products, one signed sum. One tensor (no batch
    dimensions: a request's) keeps its arrays without a leading axis of one, and reads its
    six dots as floats: no reshape of the results (each numpy call there costs more than its
    arithmetic)."""
    batch = T.shape[:-3]
    one = not batch
    m = math.prod(batch)
    left, right = nl.left, nl.right
    rank_one = some(nl.rank_one)
    if rank_one:
        left = _settle_rank_one(left, nl.left2, nl.rank_one)
        right = _settle_rank_one(right, nl.right2, nl.rank_one)
    lead = () if one else (m,)
    tail = (_SOURCE_TAIL_ONE if one else _SOURCE_TAIL if m == 1
            else np.broadcast_to(_SOURCE_TAIL, (m, 2)))
    src = np.concatenate([T.reshape(lead + (27,)), left.reshape(lead + (9,)),
                          right.reshape(lead + (9,)), tail], axis=-1)
    # the three factors of every term, (..., 3, 6 x 143), multiplied (g0 g1) g2 in that order
    # (two products over contiguous rows: about 1 us less than a reduction over the factors'
    # axis, or a gather by the table's own shape, for one tensor)
    g = src.take(_GATHER_FLAT, axis=-1).reshape(lead + (3, _TERMS))
    products = g[..., 0, :] * g[..., 1, :]
    products *= g[..., 2, :]
    d = _TERM_SIGNS @ products.reshape(lead + _GATHER.shape[1:])       # (..., 143)
    six = d[..., 2:29] * d[..., 29:56]                           # eq. 24-25
    six -= d[..., 56:83] * d[..., 83:110]
    ext = d[..., 110:137] @ _EXTENDED_T
    # rank: the cubes of the extended rank family, D[n, n, n] = det T[n]
    R = np.concatenate([ext[..., :3], d[..., :2], six, ext], axis=-1)
    np.abs(R, out=R)
    mx = np.maximum.reduceat(R, _STARTS, axis=-1)
    if rank_one:     # the rank-2 test is on the lines as found, not as settled
        lines_two = (_ratios(nl).reshape((m, 2)) > HYPOTHESIS_TOL).reshape(batch + (2,))
    else:
        # the sums of the squared l_i . l_j of each triple, as lanes: the six dots' floats for
        # one tensor (a request's: two numpy calls fewer than six), their columns for a few
        lanes = FLOATS if one else ARRAYS
        l0, l1, l2, r0, r1, r2 = d[137:].tolist() if one else d[:, 137:].T
        yl, nol = _ck.rank_two_bounds(l0 * l0 + l1 * l1 + l2 * l2, HYPOTHESIS_TOL)
        yr, nor = _ck.rank_two_bounds(r0 * r0 + r1 * r1 + r2 * r2, HYPOTHESIS_TOL)
        if not (lanes.every(yl) and lanes.every(yr)
                or lanes.every(yl | nol) and lanes.every(yr | nor)):   # undecided: the SVD
            lines_two = (_ratios(nl).reshape((m, 2)) > HYPOTHESIS_TOL).reshape(batch + (2,))
        elif one:
            lines_two = np.array((yl, yr))
        else:
            lines_two = np.array([yl, yr]).T.reshape(batch + (2,))
    if one:          # numpy scalars, as np.max over the last axis gives for one tensor
        residuals = {f: R[a:b] for f, a, b in _FAMILY_SLICES}
        return residuals, dict(zip(FAMILIES, mx, strict=True)), lines_two
    R = R.reshape(batch + (42,))
    residuals = {f: R[..., a:b] for f, a, b in _FAMILY_SLICES}
    maxima = {f: v.reshape(batch) for f, v in zip(FAMILIES, mx.T, strict=True)}
    return residuals, maxima, lines_two


# Offsets of each family in the 42 residuals, in FAMILIES order.
_OFFSETS = np.cumsum([0] + [FAMILY_SIZES[f] for f in FAMILIES])
_FAMILY_SLICES = [(f, int(_OFFSETS[i]), int(_OFFSETS[i + 1])) for i, f in enumerate(FAMILIES)]
_STARTS = _OFFSETS[:-1].copy()
_EXTENDED_T = np.ascontiguousarray(_EXTENDED.T)


def _fast_residuals(T: Array, nl: NullLines, summary: bool = True
                    ) -> tuple[dict[str, Array], dict[str, Array], Array]:
    """constraint_residuals, their maxima and the null lines' rank-2 test, block by block
    in the component-major layout (``_kernels``), in the same pass as the null lines when
    they are still to be computed; equal to the trailing-axis code to rounding. Without
    ``summary`` only the residuals are computed (the maxima and the test come back empty)."""
    batch = T.shape[:-3]
    m = math.prod(batch)
    # component-major results: the families are views of R's rows, transposed
    R = np.empty((42, m))
    MX = np.empty((len(FAMILIES), m))
    two = np.empty((2, m), dtype=bool)
    unsure = np.zeros(m, dtype=bool)

    # a block's 42 residuals, computed where they stay in cache, then written into R once
    # (by their absolute value): R's rows are far apart in memory
    scratch = np.empty((42, min(m, _k.CHUNK)))

    def each(start: int, stop: int, X: Array, cofS: Array, Lb: Array, Rb: Array) -> None:
        out = scratch[:, :stop - start]
        poly = _ck.polynomial_residuals(X, cofS, out=out[2:])     # rows 2..41, then
        out[0:3] = poly[0:3]                                       # the rank ones first
        out[3] = _k.det0(Lb[:, 0], Lb[:, 1], Lb[:, 2])
        out[4] = _k.det0(Rb[:, 0], Rb[:, 1], Rb[:, 2])
        out = np.abs(out, out=R[:, start:stop])
        if not summary:
            return
        for i in range(len(FAMILIES)):
            np.max(out[_OFFSETS[i]:_OFFSETS[i + 1]], axis=0, out=MX[i, start:stop])
        for side, lines in enumerate((Lb, Rb)):
            yes, no = _ck.lines_rank_two(lines, HYPOTHESIS_TOL)
            two[side, start:stop] = yes
            unsure[start:stop] |= ~(yes | no)

    fallback = _line_blocks(T, nl, each)
    flat = T.reshape((m, 3, 3, 3))
    # items whose null lines came from the SVD, and the rank-1 slices of Remark 1 (which
    # choose their null lines, _settle_rank_one): their line-dependent parts again
    redo = np.flatnonzero(np.any(nl.rank_one.reshape((m, 3)), axis=-1))
    redo = np.union1d(redo, fallback)
    if redo.size:
        snl = nl.svd_lines(flat, redo)
        epi = np.abs(epipolar_residuals(flat[redo], snl))
        R[_OFFSETS[1]:_OFFSETS[2], redo] = epi.T
        if summary:
            MX[1, redo] = np.max(epi, axis=-1)
            two[:, redo] = _rank_two(snl)
            unsure[redo] = False
    residuals = {f: R[_OFFSETS[i]:_OFFSETS[i + 1]].T.reshape(batch + (FAMILY_SIZES[f],))
                 for i, f in enumerate(FAMILIES)}
    if not summary:
        return residuals, {}, np.zeros(batch + (0,), dtype=bool)
    sure = np.flatnonzero(unsure)
    if sure.size:
        left, right = nl.left.reshape((m, 3, 3)), nl.right.reshape((m, 3, 3))
        two[:, sure] = (_second_ratio(np.stack([left[sure], right[sure]], axis=-3))
                        > HYPOTHESIS_TOL).T
    mxd = {f: MX[i].reshape(batch) for i, f in enumerate(FAMILIES)}
    return residuals, mxd, two.T.reshape(batch + (2,))


def _fmt(x: float) -> str:
    return f"{x:.3g}"


THEOREM_FAMILIES = {4: ("rank", "epipolar", "vertical"), 5: ("extended_rank", "epipolar")}


# The families' and theorems' names as the wording says them, made once.
_SAID = {f: f.replace("_", " ") for f in FAMILIES}
_THEOREM_NAMES = {n: " + ".join(_SAID[f] for f in fams) for n, fams in THEOREM_FAMILIES.items()}


def _detail(number: int, tolerance: float, failing: list[tuple[str, float]],
            slices: list[bool], lines: list[bool], satisfied: bool) -> str:
    problems = []
    if not all(slices):
        problems.append("T[" + "], T[".join(str(n) for n, ok in enumerate(slices) if not ok)
                        + "] of rank below 2")
    if not all(lines):
        sides = [side for side, ok in zip(("left", "right"), lines, strict=True) if not ok]
        problems.append(" and ".join(sides) + " null lines of rank below 2")
    if failing:
        text = (f"Theorem {number} ({_THEOREM_NAMES[number]}): not satisfied; failing: "
                + ", ".join(f"{_SAID[f]} (max {m:.3g})" for f, m in failing))
    else:
        text = (f"Theorem {number} ({_THEOREM_NAMES[number]}): all equations hold within "
                f"{_fmt(tolerance)}")
    if problems:
        text += ("; hypotheses fail (" + "; ".join(problems) + ")"
                 + (", so the theorem does not certify this tensor" if satisfied else ""))
    elif satisfied:
        text += "; hypotheses hold (each T[n] and each triple of null lines of rank 2): trifocal"
    return text


def theorem_detail(check: AlgebraicCheck, number: int, index: tuple[int, ...] = ()) -> str:
    """Plain words for the verdict of Theorem 4 or 5 on one item of a check."""
    thm = check.theorem4 if number == 4 else check.theorem5
    failing = [(f, float(check.max[f][index])) for f in THEOREM_FAMILIES[number]
               if not bool(check.satisfied[f][index])]
    return _words(number, check.tolerance, failing,
                  np.asarray(check.slice_rank_two[index]).tolist(),
                  np.asarray(check.null_lines_rank_two[index]).tolist(),
                  bool(thm.satisfied[index]))


def theorem_summaries(check: AlgebraicCheck) -> tuple[tuple[bool, bool, bool, str], ...]:
    """(satisfied, hypotheses_hold, certified, theorem_detail) of Theorems 4 and 5 for the
    check of one tensor (no batch dimensions): its numpy scalars read once each, and the
    hypotheses' flags once for both, as a request's answer needs them (the same values and
    words as ``theorem_detail``)."""
    slices, lines = check.slice_rank_two.tolist(), check.null_lines_rank_two.tolist()
    out = []
    for number, thm in ((4, check.theorem4), (5, check.theorem5)):
        satisfied = bool(thm.satisfied)
        failing = [(f, float(check.max[f])) for f in THEOREM_FAMILIES[number]
                   if not check.satisfied[f]]
        detail = _words(number, check.tolerance, failing, slices, lines, satisfied)
        out.append((satisfied, bool(thm.hypotheses_hold), bool(thm.certified), detail))
    return tuple(out)


def _words(number: int, tolerance: float, failing: list[tuple[str, float]],
           slices: list[bool], lines: list[bool], satisfied: bool) -> str:
    """``_detail``, cached when no family fails (a few strings, the same for most tensors)."""
    if failing:
        return _detail(number, tolerance, failing, slices, lines, satisfied)
    return _detail_holding(number, tolerance, tuple(slices), tuple(lines), satisfied)


@functools.lru_cache(maxsize=64)
def _detail_holding(number: int, tolerance: float, slices: tuple[bool, ...],
                    lines: tuple[bool, ...], satisfied: bool) -> str:
    return _detail(number, tolerance, [], list(slices), list(lines), satisfied)


def theorem_details(check: AlgebraicCheck, number: int) -> list[str]:
    """theorem_detail for every item of a check, in order (flattened batch). Items with the
    same verdicts and no failing family share one string, so a batch of trifocal tensors
    costs one formatting."""
    thm = check.theorem4 if number == 4 else check.theorem5
    families = THEOREM_FAMILIES[number]
    ok = {f: np.asarray(check.satisfied[f]).reshape(-1).tolist() for f in families}
    mx = {f: np.asarray(check.max[f]).reshape(-1).tolist() for f in families}
    slices = np.asarray(check.slice_rank_two).reshape(-1, 3).tolist()
    lines = np.asarray(check.null_lines_rank_two).reshape(-1, 2).tolist()
    satisfied = np.asarray(thm.satisfied).reshape(-1).tolist()
    out = []
    for i, sat in enumerate(satisfied):
        failing = [(f, mx[f][i]) for f in families if not ok[f][i]]
        out.append(_words(number, check.tolerance, failing, slices[i], lines[i], sat))
    return out
