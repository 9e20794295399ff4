"""The 4x4 solves of the optimiser's tangent steps, one formula for one item and for many.

The matrices H of the steps (``lm.Step``) are Gauss-Newton matrices
plus a damping, or Newton matrices near a minimum: positive definite in all but a few cases.
``factor4`` eliminates without row exchanges, in straight-line arithmetic on lanes (the 16
entries as Python floats for one matrix, or as arrays over the items for many), and reports
where every pivot is positive: then H is positive definite (its pivots are ratios of its
leading minors) and elimination without pivoting is stable. The other matrices are solved by
LAPACK (``solve4``'s caller passes them on), which raises LinAlgError on a singular one.
"""

from __future__ import annotations

from typing import Any

# The factors of ``factor4``: the 16 entries, row by row, with the multipliers below the
# diagonal, and ``ok`` (every pivot positive), as floats or as arrays over the items.
Factors = tuple[tuple[Any, ...], Any]


def factor4(H: Any) -> Factors:
    """LU factors of the 4x4 matrix H (rows of lanes) without row exchanges, and ``ok``.

    For floats a zero pivot raises ZeroDivisionError (the caller then leaves H to LAPACK);
    for arrays it gives inf or NaN where ``ok`` is False (call under np.errstate)."""
    (a00, a01, a02, a03), (a10, a11, a12, a13), (a20, a21, a22, a23), \
        (a30, a31, a32, a33) = H
    m10, m20, m30 = a10 / a00, a20 / a00, a30 / a00
    a11, a12, a13 = a11 - m10 * a01, a12 - m10 * a02, a13 - m10 * a03
    a21, a22, a23 = a21 - m20 * a01, a22 - m20 * a02, a23 - m20 * a03
    a31, a32, a33 = a31 - m30 * a01, a32 - m30 * a02, a33 - m30 * a03
    m21, m31 = a21 / a11, a31 / a11
    a22, a23 = a22 - m21 * a12, a23 - m21 * a13
    a32, a33 = a32 - m31 * a12, a33 - m31 * a13
    m32 = a32 / a22
    a33 = a33 - m32 * a23
    ok = (a00 > 0) & (a11 > 0) & (a22 > 0) & (a33 > 0)          # False for NaN
    return (a00, a01, a02, a03, m10, a11, a12, a13, m20, m21, a22, a23, m30, m31, m32,
            a33), ok


def solve4(r: Any, y: Any) -> tuple[Any, Any, Any, Any]:
    """x with H x = y from the entries r of ``factor4(H)`` (where ok), y four lanes."""
    r00, r01, r02, r03, r10, r11, r12, r13, r20, r21, r22, r23, r30, r31, r32, r33 = r
    y0, y1, y2, y3 = y
    y1 = y1 - r10 * y0
    y2 = y2 - (r20 * y0 + r21 * y1)
    y3 = (y3 - (r30 * y0 + r31 * y1 + r32 * y2)) / r33
    y2 = (y2 - r23 * y3) / r22
    y1 = (y1 - r12 * y2 - r13 * y3) / r11
    y0 = (y0 - r01 * y1 - r02 * y2 - r03 * y3) / r00
    return y0, y1, y2, y3
