"""The singular values of a camera (3x4) from closed-form invariants, over lanes (one camera
as Python floats, or a block of cameras as arrays; ``_arrays.Lanes``), with a mask ``ok``
False where they might differ from np.linalg.svd's by more than ``AGREEMENT`` (the caller
then asks LAPACK for those).

Inside the server one np.linalg.svd of a request's cameras costs some 25-30 us of CPU, LAPACK's
code being cold in the caches after the HTTP stack ran, against a few us back to back; plain
Python arithmetic costs about 1.3x its micro-benchmark time there (bench/inflation_bench.py).

The squared singular values l1 >= l2 >= l3 of P are the roots of

    f(l) = l^3 - c2 l^2 + c1 l - c0,

c2 = |P|_F^2, c1 the sum of the squares of the 18 2x2 minors of P (Cauchy-Binet on P P^T) and
c0 that of its four 3x3 minors (|C|^2 for the centre C): sums of squares, each as accurate as
its minors. l3 comes from Newton's method started at c0 / c1 (below it: see there), l1 and l2
from the quadratic f(l) / (l - l3), each polished by one Newton step. Their error is bounded, to
first order and with generous constants, by the effect on the roots of the errors of c2, c1,
c0 and of the rounding of f, |delta f(l_i)| / |f'(l_i)|: the bound grows as two singular
values come close (f' small) or as the minors lose digits (C small against the rows). A value
is accepted only where that bound and LAPACK's own error (at most about ``LAPACK_ERROR`` u s1,
so relative to s3 it grows as s1 / s3) keep the two within AGREEMENT; which also keeps
s3 / s1 above 1 / 57, far from any rank tolerance (camera.RANK_TOL is 1e-12). On random
normal cameras about 99% are accepted (the rest: s1 / s3 > 57, or two values within a few %).
The bound depends on the last Newton step and on the roots found, not on where Newton began.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ._arrays import Lanes

U = 2.0 ** -53               # unit roundoff
AGREEMENT = 1e-13            # relative, each singular value against np.linalg.svd's
LAPACK_ERROR = 16.0          # np.linalg.svd within LAPACK_ERROR u s1 (measured: below 9)
# sigma_i may differ from LAPACK's by err_i / 2 + u (err_i that of l_i, u for the sqrt) +
# LAPACK_ERROR u sigma_1 / sigma_i: err_1 <= _E1 keeps sigma_1 within AGREEMENT
_E1 = 2.0 * (AGREEMENT - (1.0 + LAPACK_ERROR) * U)
# Newton's steps on l3 from c0 / c1, at most: 99.0% of random normal cameras settle within 9
# and are accepted (as many as with 12); a lane still moving after these is left to LAPACK
NEWTON_STEPS = 10


def singular_values(p: Sequence[Any], minors: Sequence[tuple[Any, ...]],
                    centre: tuple[Any, Any, Any, Any], lanes: Lanes
                    ) -> tuple[Any, Any, Any, Any]:
    """(s1, s2, s3, ok), largest first, of the flat camera p (12 lanes, rows Gamma, Lambda,
    Theta; conditioned, as ``two_view.conditioned_floats`` gives), from the join minors of its
    three row pairs (``two_view.join_minors_flat``, three sextuples) and its centre (the signed
    3x3 minors, ``two_view.centre_of_flat`` on the minors of its first two rows); ``ok`` is
    False where these might differ from np.linalg.svd's by more than AGREEMENT (relative), and
    there the values are meaningless."""
    sqrt, some = lanes.sqrt, lanes.some
    a0, a1, a2, a3, b0, b1, b2, b3, r0, r1, r2, r3 = p
    n0 = (a0 * a0 + a1 * a1) + (a2 * a2 + a3 * a3)
    n1 = (b0 * b0 + b1 * b1) + (b2 * b2 + b3 * b3)
    n2 = (r0 * r0 + r1 * r1) + (r2 * r2 + r3 * r3)
    c2 = (n0 + n1) + n2
    (x0, x1, x2, x3, x4, x5), (y0, y1, y2, y3, y4, y5), (z0, z1, z2, z3, z4, z5) = minors
    # pairwise sums: rounding at most 6u (c1), 5u (c2), 3u (c0) relative
    c1 = (((((x0 * x0 + x1 * x1) + (x2 * x2 + x3 * x3)) + ((x4 * x4 + x5 * x5)
           + (y0 * y0 + y1 * y1))) + (((y2 * y2 + y3 * y3) + (y4 * y4 + y5 * y5))
           + ((z0 * z0 + z1 * z1) + (z2 * z2 + z3 * z3)))) + (z4 * z4 + z5 * z5))
    w0, w1, w2, w3 = centre
    c0 = (w0 * w0 + w1 * w1) + (w2 * w2 + w3 * w3)
    # Each test below clears ``ok`` in the lanes it fails, and the computation stops as soon
    # as no lane is left: what follows a test divides by, or takes the square root of, what
    # that test found positive, which holds in every lane still ok (the others may turn inf
    # or NaN, silently on arrays; on floats none is left to).
    # s3 < 1e-15 s1, rank < 3, or three (nearly) equal singular values: LAPACK's
    q = c2 / 3.0
    h = q * q - c1 / 3.0                            # sum (l_i - l_j)^2 / 18
    ok = (c0 > 1e-30 * c2 * c2 * c2) & (c1 > 0.0) & (h > 1e-16 * q * q)
    one = c2 * 0.0 + 1.0                            # what a lane not ok gets (c2 is finite)
    if not some(ok):
        return one, one, one, ok
    # l3: c0 / c1 = l3 l1 l2 / (l1 l2 + l1 l3 + l2 l3) lies in [l3 / 3, l3], and f is
    # increasing and concave on [0, l3] (f'' = 6 l - 2 c2 < 0 below the mean c2 / 3 of the
    # roots), so Newton's iterates from there rise to l3. Newton starts one step of the fixed
    # point l3 = c0 / (l1 l2) = c0 / g(l3), g(l) = c1 - l (c2 - l), further: g decreases
    # below c2 / 2, so x = c0 / c1 <= l3 gives c0 / g(x) in [x, l3] (and g(x) >= l1 l2 >=
    # c1 / 3 > 0), 0.6 Newton steps fewer on average on random cameras. Each lane stops at
    # its own step whose square bounds Newton's error after it (max|f''| step^2 / (2 f') <=
    # c2 step^2 / d) below 1e-17 l3 (a fraction of u, which the bound below holds many times
    # over)
    l3 = c0 / c1
    l3 = c0 / (c1 - l3 * (c2 - l3))
    c2x2 = 2.0 * c2                                 # exact
    live, settled = ok, ok & False                  # live: ok, not settled
    for _ in range(NEWTON_STEPS):
        d = (3.0 * l3 - c2x2) * l3 + c1
        live = live & (d > 0.0)                     # d <= 0: not ok
        if not some(live):
            break
        step = (((l3 - c2) * l3 + c1) * l3 - c0) / d
        l3 = l3 - step * live            # l3 - step, or l3 exactly (l3 - 0) in the other lanes
        now = live & (step * step * c2 <= 1e-17 * d * l3)
        settled = settled | now
        live = live & (now ^ True)
    ok = settled
    # l1, l2: the roots of l^2 - s l + t, f(l) = (l - l3) (l^2 - s l + t), each polished by
    # one Newton step on f (so that only the rounding of f's residual stays in the bound)
    s = c2 - l3
    t = c1 - l3 * s
    disc = s * s - 4.0 * t
    ok = ok & (disc > 0.0) & (s > 0.0) & (l3 > 0.0)
    if not some(ok):
        return one, one, one, ok
    l1 = 0.5 * (s + sqrt(disc))
    l2 = t / l1
    d1 = (3.0 * l1 - c2x2) * l1 + c1
    d2 = (3.0 * l2 - c2x2) * l2 + c1
    ok = ok & (d1 > 0.0) & (d2 < 0.0)  # else l3 was not the smallest root (two nearly equal)
    if not some(ok):
        return one, one, one, ok
    step1 = (((l1 - c2) * l1 + c1) * l1 - c0) / d1
    step2 = (((l2 - c2) * l2 + c1) * l2 - c0) / d2
    l1 = l1 - step1
    l2 = l2 - step2
    d12, d13, d23 = l1 - l2, l1 - l3, l2 - l3
    ok = ok & (d12 > 0.0) & (d23 > 0.0)
    if not some(ok):
        return one, one, one, ok
    # Relative errors of c2, c1, c0: rounding, and for c1, c0 that of the minors. A 2x2 minor
    # errs by at most 2u (|a_i b_j| + |a_j b_i|), which over a row pair (a, b) is at most
    # 2 sqrt(2) u |a| |b|; C = r ^ s (third row, minors s of the first two) by at most
    # sqrt(2) |r| (|delta s| + 3u |s|) <= 7.7u |a| |b| |r|. Doubled for the squares.
    e2 = 6.0 * U
    e1 = 10.0 * U + 3.0 * U * sqrt((n0 * n1 + n1 * n2 + n2 * n0) / c1)
    e0 = 4.0 * U + 16.0 * U * sqrt(n0 * n1 * n2 / c0)
    k2, k1, k0 = e2 * c2, e1 * c1, e0 * c0
    # A bound on the relative error of l_i is |delta f(l_i)| / (l_i |f'(l_i)|), with
    # |delta f(l)| <= e2 c2 l^2 + e1 c1 l + e0 c0 + 6u g(l), g(l) = l^3 + c2 l^2 + c1 l + c0,
    # 6u g for the rounding of Newton's residual (at most 5u g), and Newton's own error
    # after the step, at most max|f''| step^2 / (2 |f'|) <= 2 c2 step^2 / |f'|
    g1 = ((l1 + c2) * l1 + c1) * l1 + c0
    g2 = ((l2 + c2) * l2 + c1) * l2 + c0
    g3 = ((l3 + c2) * l3 + c1) * l3 + c0
    r = 6.0 * U
    err1 = (((k2 * l1 + k1) * l1 + k0 + r * g1) / (d12 * d13)
            + 2.0 * c2 * step1 * step1 / d1) / l1
    err2 = (((k2 * l2 + k1) * l2 + k0 + r * g2) / (d12 * d23)
            - 2.0 * c2 * step2 * step2 / d2) / l2
    err3 = ((k2 * l3 + k1) * l3 + k0 + r * g3) / (l3 * d13 * d23) + 0.1 * U
    s1, s2, s3 = sqrt(l1), sqrt(l2), sqrt(l3)
    ok = ok & ((err1 <= _E1) & (err2 <= _E1 - 2.0 * LAPACK_ERROR * U * (s1 / s2 - 1.0))
               & (err3 <= _E1 - 2.0 * LAPACK_ERROR * U * (s1 / s3 - 1.0)))
    return s1, s2, s3, ok
