"""The Levenberg-Marquardt / Newton loop over (a, b) for one tensor, on Python floats.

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

import numpy as np

from .._arrays import Array
from ..errors import DeadlineExceeded
from .objective import (
    _dot3,
    _form,
    _Mat,
    _negligible_one,
    _retract_one,
    _sum_squares_floats,
    _tangent_basis,
    _TensorOne,
    _Vec,
)
from .solve import Factors, factor4, solve4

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


class _StepOne:
    """The 4x4 matrix of a step in the tangent space at x, H = E^T (M + diag(s + damp)) E,
    for E = blockdiag([p q], [r s]) orthonormal tangent bases at a and at b, and its LU
    factors, as ``_Step`` for one item. Since P = E E^T, (P (M + D) P + XX)^-1 =
    E H^-1 E^T + XX: the 6x6 system of a step solved in the four dimensions it acts on."""

    __slots__ = ("H", "a", "b", "factors", "p", "q", "r", "s")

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
        try:
            self.factors: Factors | None = factor4(H)
        except ZeroDivisionError:
            self.factors = None
        self.H = H
        self.a, self.b, self.p, self.q, self.r, self.s = a, b, p, q, r, s

    def solve(self, g: _Vec) -> tuple[_Vec, float, float]:
        """d = -(E H^-1 E^T + XX) g (XX g = 0 for g tangent at this x), |d|^2 and g . d."""
        a, b, p, q, r, s = self.a, self.b, self.p, self.q, self.r, self.s
        ga, gb = g[:3], g[3:]
        rhs = [_dot3(p, ga), _dot3(q, ga), _dot3(r, gb), _dot3(s, gb)]
        if self.factors is not None and self.factors[1]:
            y0, y1, y2, y3 = solve4(self.factors[0], rhs)
        else:                       # not positive definite: LAPACK's, as over a batch
            y0, y1, y2, y3 = np.linalg.solve(np.array(self.H), np.array(rhs)).tolist()
        ka, kb = _dot3(a, ga), _dot3(b, gb)
        d = [-(y0 * p[i] + y1 * q[i] + ka * a[i]) for i in range(3)]
        d += [-(y2 * r[i] + y3 * s[i] + kb * b[i]) for i in range(3)]
        return (d, d[0] * d[0] + d[1] * d[1] + d[2] * d[2] + d[3] * d[3] + d[4] * d[4]
                + d[5] * d[5], sum(map(operator.mul, g, d)))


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
