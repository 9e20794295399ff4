"""Null vectors of the 3x3 matrices of ONE tensor, on Python floats.

``_kernels.null_vectors`` reads the null vectors of 3x3 matrices off their cofactors, with
half power steps, and flags for LAPACK the items where that would not be as accurate (see the
module docstring of ``_kernels``); it is one lanes formula, and these functions run it on
Python floats for a request's tensor: three slices and two triples of null lines, where inside
the server each numpy call on such tiny arrays costs several times its micro-benchmark time, a
LAPACK call most of all (the SVD and eigh of the epipoles cost ``lines_transfer`` about 110 us
of its 240 in a 1-worker server under load, some 20 us back to back;
bench/inflation_bench.py). Where the formula's criteria send an item to LAPACK, these
functions return None and the caller keeps its numpy path, so the answers are LAPACK's to
rounding either way, and a batch's bit for bit (tests/geometry/test_nulls_one.py).
"""

from __future__ import annotations

from ._kernels import COMMON_SEPARATION, null_vectors

Vec = list[float]


def slice_null_lines(T: Vec) -> tuple[list[Vec], list[Vec]] | None:
    """The left and right null lines of the three slices of one tensor (27 floats, [n][u][v]),
    rows n, as ``null_lines`` gives them (up to sign); None when a slice is not ok."""
    left, right = [], []
    for n in range(3):
        r = null_vectors(T[9 * n:9 * n + 9])
        if not r[2]:             # not ok
            return None
        left.append(list(r[0]))
        right.append(list(r[1]))
    return left, right


def common_point(lines: list[Vec]) -> Vec | None:
    """The unit point on three lines (rows), as ``_kernels.common_points`` reads it (the
    smallest eigenvector of sum l l^T to rounding, up to sign); None where it is not ok."""
    (a0, a1, a2), (a3, a4, a5), (a6, a7, a8) = lines
    r = null_vectors((a0, a1, a2, a3, a4, a5, a6, a7, a8), separation=COMMON_SEPARATION)
    return list(r[1]) if r[2] else None
