"""Null vectors of the 3x3 matrices of ONE tensor, on Python floats.

``_kernels.Nulls`` reads the null vectors of 3x3 matrices off their cofactors, with half power
steps, and flags for LAPACK the items where that would not be as accurate (see the module
docstring of ``_kernels``). This is the same algorithm, the same criteria and the same number
of steps, for one matrix held as nine Python floats: a request's tensor has three slices and
two triples of null lines, and inside the server each numpy call on such tiny arrays costs
several times its micro-benchmark time, a LAPACK call most of all (the SVD and eigh of the
epipoles cost ``lines_transfer`` about 110 us of its 240 in a 1-worker server under load, some
20 us back to back; bench/inflation_bench.py), while plain Python costs about 1.3x. Where the
kernel's criteria send an item to LAPACK, these functions return None and the caller keeps
its numpy path, so the answers are LAPACK's to rounding either way
(tests/geometry/test_nulls_one.py).
"""

from __future__ import annotations

import math

from ._kernels import COMMON_SEPARATION, MAX_STEPS, RHO_MAX, SEPARATION, STEP_TARGET, TINY

Vec = list[float]

_SQRT3 = math.sqrt(3.0)


def _unit(x: float, y: float, z: float) -> Vec:
    n = math.sqrt(x * x + y * y + z * z)
    if n > 0:
        return [x / n, y / n, z / n]
    return [x, y, z]


def _right_step(c: Vec, u: Vec) -> Vec:
    """The half step v = cof^T u / |.| (c: cof row-major)."""
    return _unit(c[0] * u[0] + c[3] * u[1] + c[6] * u[2], c[1] * u[0] + c[4] * u[1] + c[7] * u[2],
                 c[2] * u[0] + c[5] * u[1] + c[8] * u[2])


def _left_step(c: Vec, v: Vec) -> Vec:
    """The half step u = cof v / |.|."""
    return _unit(c[0] * v[0] + c[1] * v[1] + c[2] * v[2], c[3] * v[0] + c[4] * v[1] + c[5] * v[2],
                 c[6] * v[0] + c[7] * v[1] + c[8] * v[2])


def left_right_nulls(A: Vec, separation: float = SEPARATION) -> tuple[Vec, Vec] | None:
    """(u3, v3), the unit left and right null vectors of the 3x3 matrix A (row-major, nine
    floats, of norm at most about 1 as the kernels' are: a slice of a unit tensor, three unit
    lines) read off its cofactors as ``_kernels.Nulls`` does; None where Nulls would flag
    the matrix for the SVD (``ok`` False)."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    # cof[i][j] = A[i+1][j+1] A[i+2][j+2] - A[i+1][j+2] A[i+2][j+1] (indices mod 3)
    c0 = a4 * a8 - a5 * a7
    c1 = a5 * a6 - a3 * a8
    c2 = a3 * a7 - a4 * a6
    c3 = a7 * a2 - a8 * a1
    c4 = a8 * a0 - a6 * a2
    c5 = a6 * a1 - a7 * a0
    c6 = a1 * a5 - a2 * a4
    c7 = a2 * a3 - a0 * a5
    c8 = a0 * a4 - a1 * a3
    n0 = c0 * c0 + c3 * c3 + c6 * c6           # squared norms of the columns
    n1 = c1 * c1 + c4 * c4 + c7 * c7
    n2 = c2 * c2 + c5 * c5 + c8 * c8
    cof2 = n0 + n1 + n2
    frob2 = (a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3 + a4 * a4 + a5 * a5 + a6 * a6 + a7 * a7
             + a8 * a8)
    adet = abs(a0 * c0 + a1 * c1 + a2 * c2)
    p = math.sqrt(cof2)
    if not (frob2 > TINY and p > separation * frob2):
        return None                 # the refined p below is at most this one: not ok
    s3 = adet / p
    p = math.sqrt(max(cof2 - s3 * s3 * (frob2 - s3 * s3), 0.0))
    if not p > separation * frob2:
        return None
    s3 = adet / p
    rest = frob2 - s3 * s3
    if rest < 0:
        return None                 # Nulls: rho is NaN there, not ok
    rho = s3 * math.sqrt(rest) / p
    if not rho <= RHO_MAX:
        return None
    # the column of cof of largest norm (the first of equal ones), then two half steps
    if n2 > max(n0, n1):
        u = [c2, c5, c8]
    elif n1 > n0:
        u = [c1, c4, c7]
    else:
        u = [c0, c3, c6]
    c = [c0, c1, c2, c3, c4, c5, c6, c7, c8]
    v = _right_step(c, u)
    u = _left_step(c, v)
    if rho > 0 and _SQRT3 * rho * rho > STEP_TARGET:
        need = math.ceil(math.log(STEP_TARGET / _SQRT3) / math.log(rho))
        for step in range(2, min(need, MAX_STEPS)):
            if step % 2:
                u = _left_step(c, v)
            else:
                v = _right_step(c, u)
    return u, v


def slice_null_lines(T: Vec) -> tuple[list[Vec], list[Vec]] | None:
    """The left and right null lines of the three slices of one tensor (27 floats, [n][u][v]),
    rows n, as ``null_lines`` gives them (up to sign); None when a slice is not ok."""
    left, right = [], []
    for n in range(3):
        r = left_right_nulls(T[9 * n:9 * n + 9])
        if r is None:
            return None
        left.append(r[0])
        right.append(r[1])
    return left, right


def common_point(lines: list[Vec]) -> Vec | None:
    """The unit point on three lines (rows), as ``_kernels.common_points`` reads it (the
    smallest eigenvector of sum l l^T to rounding, up to sign); None where it is not ok."""
    r = left_right_nulls([x for line in lines for x in line], COMMON_SEPARATION)
    return None if r is None else r[1]
