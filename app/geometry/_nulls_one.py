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

from collections.abc import Sequence

from ._kernels import COMMON_SEPARATION, null_vectors

Vec = Sequence[float]


def slice_null_lines(T: Sequence[float]) -> tuple[list[Vec], list[Vec]] | None:
    """The left and right null lines of the three slices of one tensor (27 floats, [n][u][v]),
    rows n, as ``null_lines`` gives them (up to sign), each a tuple of three floats; None when
    a slice is not ok."""
    r0, r1, r2 = null_vectors(T[0:9]), null_vectors(T[9:18]), null_vectors(T[18:27])
    if not (r0[2] and r1[2] and r2[2]):
        return None
    return [r0[0], r1[0], r2[0]], [r0[1], r1[1], r2[1]]


def common_point(lines: Sequence[Vec]) -> Vec | None:
    """The unit point on three lines (rows), as ``_kernels.common_points`` reads it (the
    smallest eigenvector of sum l l^T to rounding, up to sign), a tuple of three floats;
    None where it is not ok."""
    (a0, a1, a2), (a3, a4, a5), (a6, a7, a8) = lines
    r = null_vectors((a0, a1, a2, a3, a4, a5, a6, a7, a8), separation=COMMON_SEPARATION,
                     left=False)
    return r[1] if r[2] else None
