"""The Levenberg-Marquardt / Newton loop over (a, b), for one tensor and for many, on lanes.

Far from a minimum the steps are Levenberg-Marquardt (Gauss-Newton, as the optimiser always
was, so that it settles in the same minima); once a step is shorter than ``SWITCH`` (or from
the start when ``f <= NEAR``, a distance below 1e-3) they are Newton steps, which converge
quadratically. A Newton step too short for the cubic remainder of the model to undo
its predicted decrease is taken without evaluating f, and so is the last step, whose
predicted decrease is negligible (against f, or against what the gradient's rounding alone
predicts: ``objective.negligible``): from the decomposition's epipoles a tensor with noise
1e-6 takes two iterations, and one on the manifold to rounding at most two. After a step
taken unevaluated an item goes on with that step's factored matrix (a chord) while the
chord's steps stay as short.

The loop is written once over lanes (``objective``: Python floats for one tensor, arrays (K,)
over the items of a batch; masks for the choices an item makes). Each step's system
P (M + D) P + XX is solved in the 4-dimensional tangent space it acts on: with
E = blockdiag([p q], [r s]) orthonormal tangent bases at a and b, P = E E^T and the inverse is
E H^-1 E^T + XX, H = E^T (M + D) E (``Step``). Over a batch, the items that part ways with
the others (a chord that still holds, or one that no longer does) go on in a loop of their own,
and once at most ``HAND_OFF`` items iterate each goes on in floats: the same loop, the same
operations, so the hand-off changes no bit of the result.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..errors import DeadlineExceeded
from . import lanes as ln
from .objective import (
    F_FLOOR,
    Lanes,
    Tensor,
    closed_form,
    negligible,
    point,
    residual_lanes,
    retract,
    squares,
    tangent_basis,
)
from .solve import factor4, solve4

# Newton steps from the start for f <= NEAR, otherwise after a Gauss-Newton step shorter than
# SWITCH (larger values reach other, sometimes poorer, minima from far starts).
NEAR = 1e-6
SWITCH = 1e-2
NEWTON_MU = 1e-12
# Along a step d the remainder of the quadratic model of f is below about 6 |d|^3 for a unit
# tensor (f is a trigonometric polynomial of degree 4 along great circles, with values in
# [0, 1]); a Newton step with CUBIC |d|^3 <= its predicted decrease is taken unevaluated.
CUBIC = 100.0
# f is evaluated from its closed form when it is over this for every item (its absolute
# error, of order eps |T|^2, is then at most 1e-12 f), otherwise from the residual, which
# keeps the relative accuracy of a small f.
CLOSED_FORM_ABOVE = 1e-3
# Once at most this many items iterate (and no chord step is pending) each goes on in floats:
# an iteration over arrays of a few items costs a few hundred numpy calls of about 1 us, one
# over floats 8-30 us. The same operations run, so the results do not depend on it (a test
# sets it to 0 and to 10^9). Newton in b alone (``direction``) hands off at the same count.
# Realistic batches of 100, 1,000 and 10,000 took the same time at 6, 16, 32 and 64 in this
# loop (37.9-39.1, 8.3-10.6 and 3.6-3.8 us per tensor); with both loops, 100 tensors took
# 54-58 us each at 6 and 12, 67-68 at 24 (ten far tensors' 20 runs in b go on floats).
# Handing off at the core's SMALL (24) instead, re-measured in turns: 100 tensors 65.4 us each
# against 54.8, 1,000 the same (10.1 against 10.6): an iteration over arrays of a few items
# costs the same at any count, so this loop's break-even lies lower than the constructions'.
HAND_OFF = 6


def objective(ten: Tensor, x: Lanes, pt: Lanes, closed: Any = None) -> Any:
    """f = |R|^2 at pt: from the closed form (or ``closed``, its value already computed) when
    it is over CLOSED_FORM_ABOVE for every item, otherwise from the residual."""
    f = closed_form(ten, pt) if closed is None else closed
    if ln.count(f > CLOSED_FORM_ABOVE) == ln.size(f):
        return f
    return squares(residual_lanes(ten, x, pt))


class Step:
    """The 4x4 matrix H = E^T (M + diag(s + damp)) E of a step in the tangent space at x,
    factored (``solve.factor4``; LAPACK where that fails). newton picks the Newton matrix
    ``N + sum_n (Z_n Z_n^T + c_n S_n)``, otherwise Gauss-Newton's ``N + sum_n Z_n Z_n^T``
    with its diagonal blocks negated; da, db are s + damp for each sphere."""

    __slots__ = ("E", "H", "ok", "r", "x")

    def __init__(self, ten: Tensor, x: Lanes, pt: Lanes, newton: Any, da: Any, db: Any
                 ) -> None:
        E = tangent_basis(*x[:3]) + tangent_basis(*x[3:])
        p0, p1, p2, q0, q1, q2, r0, r1, r2, s0, s1, s2 = E
        (z0, z1, z2, z3, z4, z5, z6, z7, z8, y0, y1, y2, y3, y4, y5, y6, y7, y8, c0, c1,
         c2) = pt[:21]
        # the tangent coordinates of the Z_n = (T_n b, T_n^T a)
        zp0, zp1, zp2 = z0 * p0 + z1 * p1 + z2 * p2, z3 * p0 + z4 * p1 + z5 * p2, \
            z6 * p0 + z7 * p1 + z8 * p2
        zq0, zq1, zq2 = z0 * q0 + z1 * q1 + z2 * q2, z3 * q0 + z4 * q1 + z5 * q2, \
            z6 * q0 + z7 * q1 + z8 * q2
        zr0, zr1, zr2 = y0 * r0 + y1 * r1 + y2 * r2, y3 * r0 + y4 * r1 + y5 * r2, \
            y6 * r0 + y7 * r1 + y8 * r2
        zs0, zs1, zs2 = y0 * s0 + y1 * s1 + y2 * s2, y3 * s0 + y4 * s1 + y5 * s2, \
            y6 * s0 + y7 * s1 + y8 * s2
        # N = -blockdiag(A, B) in the bases: the forms u^T A v = u . (A v)
        A00, A01, A02, A11, A12, A22 = ten.A
        Ap0, Ap1, Ap2 = A00 * p0 + A01 * p1 + A02 * p2, A01 * p0 + A11 * p1 + A12 * p2, \
            A02 * p0 + A12 * p1 + A22 * p2
        Aq0, Aq1, Aq2 = A00 * q0 + A01 * q1 + A02 * q2, A01 * q0 + A11 * q1 + A12 * q2, \
            A02 * q0 + A12 * q1 + A22 * q2
        B00, B01, B02, B11, B12, B22 = ten.B
        Br0, Br1, Br2 = B00 * r0 + B01 * r1 + B02 * r2, B01 * r0 + B11 * r1 + B12 * r2, \
            B02 * r0 + B12 * r1 + B22 * r2
        Bs0, Bs1, Bs2 = B00 * s0 + B01 * s1 + B02 * s2, B01 * s0 + B11 * s1 + B12 * s2, \
            B02 * s0 + B12 * s1 + B22 * s2
        sign = ln.where(newton, 1.0, -1.0)
        # beside sum_n Z_n Z_n^T; the Gauss-Newton matrix has its diagonal blocks negated
        hpp = (zp0 * zp0 + zp1 * zp1 + zp2 * zp2 - (p0 * Ap0 + p1 * Ap1 + p2 * Ap2)) * sign
        hpq = (zp0 * zq0 + zp1 * zq1 + zp2 * zq2 - (p0 * Aq0 + p1 * Aq1 + p2 * Aq2)) * sign
        hqq = (zq0 * zq0 + zq1 * zq1 + zq2 * zq2 - (q0 * Aq0 + q1 * Aq1 + q2 * Aq2)) * sign
        hrr = (zr0 * zr0 + zr1 * zr1 + zr2 * zr2 - (r0 * Br0 + r1 * Br1 + r2 * Br2)) * sign
        hrs = (zr0 * zs0 + zr1 * zs1 + zr2 * zs2 - (r0 * Bs0 + r1 * Bs1 + r2 * Bs2)) * sign
        hss = (zs0 * zs0 + zs1 * zs1 + zs2 * zs2 - (s0 * Bs0 + s1 * Bs1 + s2 * Bs2)) * sign
        hpr = zp0 * zr0 + zp1 * zr1 + zp2 * zr2
        hps = zp0 * zs0 + zp1 * zs1 + zp2 * zs2
        hqr = zq0 * zr0 + zq1 * zr1 + zq2 * zr2
        hqs = zq0 * zs0 + zq1 * zs1 + zq2 * zs2
        if ln.count(newton):        # S_n's block C = sum_n c_n T_n, in the bases
            t = ten.t
            C = [c0 * t[i] + c1 * t[9 + i] + c2 * t[18 + i] for i in range(9)]
            Cr0, Cr1, Cr2 = (C[0] * r0 + C[1] * r1 + C[2] * r2, C[3] * r0 + C[4] * r1 + C[5] * r2,
                             C[6] * r0 + C[7] * r1 + C[8] * r2)
            Cs0, Cs1, Cs2 = (C[0] * s0 + C[1] * s1 + C[2] * s2, C[3] * s0 + C[4] * s1 + C[5] * s2,
                             C[6] * s0 + C[7] * s1 + C[8] * s2)
            hpr = hpr + (p0 * Cr0 + p1 * Cr1 + p2 * Cr2) * newton
            hps = hps + (p0 * Cs0 + p1 * Cs1 + p2 * Cs2) * newton
            hqr = hqr + (q0 * Cr0 + q1 * Cr1 + q2 * Cr2) * newton
            hqs = hqs + (q0 * Cs0 + q1 * Cs1 + q2 * Cs2) * newton
        H = (hpp + da, hpq, hpr, hps, hpq, hqq + da, hqr, hqs,
             hpr, hqr, hrr + db, hrs, hps, hqs, hrs, hss + db)
        rows = (H[0:4], H[4:8], H[8:12], H[12:16])
        if ln.floats(da):
            try:
                self.r, self.ok = factor4(rows)
            except ZeroDivisionError:
                self.r, self.ok = (), False
        else:
            with np.errstate(divide="ignore", invalid="ignore"):   # where not ok: LAPACK's
                self.r, self.ok = factor4(rows)
        self.x, self.E, self.H = x, E, H

    def take(self, keep: Any) -> Step:
        """A step of the items where keep (K,) holds (arrays)."""
        out = object.__new__(Step)
        n = len(self.r)
        kept = ln.take(keep, self.x + self.E + self.H + self.r + (self.ok,))
        out.x, out.E, out.H, out.r = kept[:6], kept[6:18], kept[18:34], kept[34:34 + n]
        out.ok = kept[34 + n].astype(bool)
        return out

    def _solve(self, rhs: Lanes) -> Lanes:
        """H^-1 rhs (4 lanes): from the factors, by LAPACK where they are not ok."""
        ok = self.ok
        if ln.floats(ok):
            if ok:
                return solve4(self.r, rhs)
            y: Lanes = tuple(np.linalg.solve(np.reshape(self.H, (4, 4)), np.array(rhs)).tolist())
            return y
        with np.errstate(divide="ignore", invalid="ignore"):
            y = solve4(self.r, rhs)
        bad = np.flatnonzero(~ok)
        if bad.size:
            Y = np.stack(y)
            H = np.stack(self.H)[:, bad].T.reshape(-1, 4, 4)
            Y[:, bad] = np.linalg.solve(H, np.stack(rhs)[:, bad].T[..., None])[..., 0].T
            y = tuple(Y)
        return y

    def step(self, g6: Lanes) -> tuple[Lanes, Any, Any]:
        """At its own x: d = -E H^-1 E^T g6 (6 lanes) (E^T g6 = E^T P g6), |d|^2 and P g6 . d,
        the last two from the tangent coordinates y = -H^-1 E^T g6 (E orthonormal)."""
        p0, p1, p2, q0, q1, q2, r0, r1, r2, s0, s1, s2 = self.E
        ga0, ga1, ga2, gb0, gb1, gb2 = g6
        rhs = (p0 * ga0 + p1 * ga1 + p2 * ga2, q0 * ga0 + q1 * ga1 + q2 * ga2,
               r0 * gb0 + r1 * gb1 + r2 * gb2, s0 * gb0 + s1 * gb1 + s2 * gb2)
        y0, y1, y2, y3 = self._solve(rhs)
        d = (-(y0 * p0 + y1 * q0), -(y0 * p1 + y1 * q1), -(y0 * p2 + y1 * q2),
             -(y2 * r0 + y3 * s0), -(y2 * r1 + y3 * s1), -(y2 * r2 + y3 * s2))
        return (d, y0 * y0 + y1 * y1 + y2 * y2 + y3 * y3,
                -(rhs[0] * y0 + rhs[1] * y1 + rhs[2] * y2 + rhs[3] * y3))

    def chord(self, g: Lanes) -> tuple[Lanes, Any, Any]:
        """d = -(E H^-1 E^T + XX) g (6 lanes) for any g, |d|^2 and g . d: the chord, this
        step's matrix at a later point."""
        p0, p1, p2, q0, q1, q2, r0, r1, r2, s0, s1, s2 = self.E
        a0, a1, a2, b0, b1, b2 = self.x
        ga0, ga1, ga2, gb0, gb1, gb2 = g
        y0, y1, y2, y3 = self._solve((p0 * ga0 + p1 * ga1 + p2 * ga2,
                                      q0 * ga0 + q1 * ga1 + q2 * ga2,
                                      r0 * gb0 + r1 * gb1 + r2 * gb2,
                                      s0 * gb0 + s1 * gb1 + s2 * gb2))
        ka, kb = a0 * ga0 + a1 * ga1 + a2 * ga2, b0 * gb0 + b1 * gb1 + b2 * gb2
        d0, d1, d2 = (-(y0 * p0 + y1 * q0 + ka * a0), -(y0 * p1 + y1 * q1 + ka * a1),
                      -(y0 * p2 + y1 * q2 + ka * a2))
        d3, d4, d5 = (-(y2 * r0 + y3 * s0 + kb * b0), -(y2 * r1 + y3 * s1 + kb * b1),
                      -(y2 * r2 + y3 * s2 + kb * b2))
        return ((d0, d1, d2, d3, d4, d5),
                d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3 + d4 * d4 + d5 * d5,
                ga0 * d0 + ga1 * d1 + ga2 * d2 + (gb0 * d3 + gb1 * d4 + gb2 * d5))


class _Run:
    """The loop's items and their state, lanes all: where they are in the outputs (idx, an
    array, or an int for one item on floats), the tensors, x, its point pt, f, the damping
    (mu, newton, radius), done, and the chord (the factored matrix of the last step, taken
    unevaluated) with the length of the steps since it was made (reach)."""

    __slots__ = ("chord", "done", "f", "idx", "mu", "newton", "pt", "radius", "reach", "ten",
                 "x")

    def __init__(self, idx: Any, ten: Tensor, x: Lanes, pt: Lanes, f: Any, mu: Any,
                 newton: Any, radius: Any, done: Any, chord: Step | None, reach: Any) -> None:
        self.idx, self.ten, self.x, self.pt, self.f = idx, ten, x, pt, f
        self.mu, self.newton, self.radius, self.done = mu, newton, radius, done
        self.chord, self.reach = chord, reach

    def part(self, keep: Any, chord: bool = True, at: tuple[Lanes, Lanes] | None = None
             ) -> _Run:
        """A run of the items where keep (K,) holds (arrays), with their chord, or with none
        (and no reach) if not chord; ``at`` (x and its point, lanes of all the items) in place
        of the run's own x and point, which are then not gathered."""
        ten = self.ten
        x, pt = (self.x, self.pt) if at is None else at
        v = ln.take(keep, ten.t + ten.A + ten.B + (ten.T2,) + x + pt
                    + (self.f, self.mu, self.newton, self.radius, self.done, self.reach))
        return _Run(self.idx[keep], Tensor(v[:27], v[27:33], v[33:39], v[39]), v[40:46],
                    v[46:73], v[73], v[74], v[75].astype(bool), v[76], v[77].astype(bool),
                    None if self.chord is None or not chord else self.chord.take(keep),
                    v[78] if chord else 0.0 * v[78])

    def items(self) -> list[_Run]:
        """Each item (no chord pending) as a run on floats (one conversion for all)."""
        ten = self.ten
        rows = np.array(ten.t + ten.A + ten.B + (ten.T2,) + self.x + self.pt
                        + (self.f, self.mu, self.radius, self.newton, self.idx)).T.tolist()
        return [_Run(int(v[77]), Tensor(tuple(v[:27]), tuple(v[27:33]), tuple(v[33:39]), v[39]),
                     tuple(v[40:46]), tuple(v[46:73]), v[73], v[74], bool(v[76]), v[75], False,
                     None, 0.0) for v in rows]


Out = tuple[Any, Any, Any]          # x (6, K), converged (K,), iterations (K,)


def _write(out: Out, idx: Any, x: Lanes, conv: Any, its: int) -> None:
    if isinstance(out[0], list):             # one tensor's run
        out[0][0], out[1][0], out[2][0] = x, conv, its
        return
    out[0][:, idx] = x if ln.floats(x[0]) else np.stack(x)
    out[1][idx], out[2][idx] = conv, its


def _loop(run: _Run, start: int, out: Out, max_iter: int, deadline: float | None) -> None:
    """The iterations from ``start`` for the items of run, each written to out as it ends."""
    for it in range(start, max_iter + 1):
        k = ln.size(run.f)
        ndone = ln.count(run.done)
        if ndone == k:
            _write(out, run.idx, run.x, True, it)
            return
        if ndone:
            done = run.done
            _write(out, run.idx[done], ln.take(done, run.x), True, it)
            run = run.part(~done)
            k -= ndone
        if it == max_iter:
            _write(out, run.idx, run.x, False, it)
            return
        if k <= HAND_OFF and run.chord is None and not ln.floats(run.f):
            for one in run.items():
                _loop(one, it, out, max_iter, deadline)
            return
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("the distance computation ran past the request deadline")
        ten, x, pt, f = run.ten, run.x, run.pt, run.f
        g6 = pt[21:27]
        a0, a1, a2, b0, b1, b2 = x
        ga0, ga1, ga2, gb0, gb1, gb2 = g6
        sa, sb = -(ga0 * a0 + ga1 * a1 + ga2 * a2), -(gb0 * b0 + gb1 * b1 + gb2 * b2)
        chord = run.chord
        if chord is not None:
            # the last step was a short Newton step taken unevaluated: the Hessian has hardly
            # changed. The chord's matrix is that of a point ``reach`` away: along the steps
            # since, the Hessian moved by at most about 32 reach (the bound on the third
            # derivative behind CUBIC), and the chord's step is taken unevaluated too where
            # that error and the cubic remainder cannot undo its predicted decrease
            d, step2, gd = chord.chord((ga0 + sa * a0, ga1 + sa * a1, ga2 + sa * a2,
                                        gb0 + sb * b0, gb1 + sb * b1, gb2 + sb * b2))  # P g6
            pred = 0.5 * (NEWTON_MU * step2 - gd)
            final = negligible(step2, pred, f, run.ten.T2)
            length = ln.sqrt(step2)
            go = final | (CUBIC * step2 * (length + run.reach) <= pred)
            ngo = ln.count(go)
            if ngo == 0:
                run.chord = None            # a new matrix, in this iteration
            else:
                if ngo < k:
                    # the others make a new matrix, in this iteration, in a loop of their own
                    rest = ~go
                    _loop(run.part(rest, chord=False), it, out, max_iter, deadline)
                    run = run.part(go)
                    d, final, length = ln.take(go, d), final[go], length[go]
                    x = run.x
                xn = retract(x, d)
                if ln.count(final) == ngo:
                    run.x, run.done = xn, final
                else:
                    run.x, run.pt, run.done = xn, point(run.ten, xn), final
                    run.reach = run.reach + length
                continue
        newton, mu, radius = run.newton, run.mu, run.radius
        # mu times trace(J^T J) / 4 = (s_a + s_b + f) / 2, as the optimiser always did
        damp = ln.where(newton, NEWTON_MU, mu * ((sa + sb + f) / 2))
        step = Step(ten, x, pt, newton, sa + damp, sb + damp)
        d, step2, gd = step.step(g6)
        # the decrease of f/2 the model predicts: -(g.d + d^T H d / 2), H d = -g - damp d
        pred = 0.5 * (damp * step2 - gd)
        final = negligible(step2, pred, f, run.ten.T2)
        xn = retract(x, d)
        if ln.count(final) == k:
            run.x, run.done = xn, final
            continue
        length = ln.sqrt(step2)
        blind = final | (newton & (CUBIC * step2 * length <= pred))
        ptn = point(ten, xn)
        nblind = ln.count(blind)
        if nblind == k:
            run.x, run.pt, run.done, run.chord, run.reach = xn, ptn, final, step, length
            continue
        if nblind:
            ride = blind & ~final
            if ride.any():
                # taken unevaluated: these go on with this step's matrix, in a loop of their
                # own
                sub = run.part(ride, at=(xn, ptn))
                sub.chord = step.take(ride)
                sub.reach = length[ride]
                _loop(sub, it + 1, out, max_iter, deadline)
                keep = ~ride
                run = run.part(keep)
                ten, x, pt, f = run.ten, run.x, run.pt, run.f
                newton, mu, radius = run.newton, run.mu, run.radius
                xn, ptn = ln.take(keep, xn), ln.take(keep, ptn)
                step2, final, blind = step2[keep], final[keep], blind[keep]
        fn = objective(ten, xn, ptn)
        better = fn < f
        take = better | blind
        if ln.count(take) == k:
            run.x, run.pt, run.f = xn, ptn, fn
        elif not ln.floats(f):
            run.x, run.pt = ln.pick(take, xn, x), ln.pick(take, ptn, pt)
            run.f = np.where(take, fn, f)
        run.mu = ln.where(newton, mu, ln.where(better, ln.maximum(mu / 3, 1e-12), mu * 4))
        # a Newton step that failed: back to Gauss-Newton until the steps are 10x shorter
        run.radius = ln.where(newton & ln.negate(take), radius * 1e-2, radius)
        run.newton = take & (newton | (step2 <= radius))
        run.done = final | (run.f <= F_FLOOR * ten.T2) | (run.mu > 1e12)
        run.chord = None


def levenberg_marquardt(ten: Tensor, x: Lanes, pt: Lanes, f: Any, max_iter: int,
                        deadline: float | None) -> tuple[Lanes, Any, Any]:
    """Damped Newton over (a, b) on S^2 x S^2 for the tensors of lanes ten, from unit x (with
    its point pt and f there). Returns x, converged and iterations, lanes of the kind of f."""
    if ln.floats(f):
        out: Out = ([x], [False], [0])
        run = _Run(0, ten, x, pt, f, 1e-3, f <= NEAR, SWITCH ** 2, f <= F_FLOOR * ten.T2, None,
                   0.0)
        _loop(run, 0, out, max_iter, deadline)
        return out[0][0], out[1][0], out[2][0]
    K = f.size
    out = (np.empty((6, K)), np.zeros(K, dtype=bool), np.zeros(K, dtype=np.int64))
    # mu: Levenberg-Marquardt damping of Gauss-Newton steps; newton: the next step is a
    # Newton step; radius: the squared Gauss-Newton step that switches to Newton
    run = _Run(np.arange(K), ten, x, pt, f, np.full(K, 1e-3), f <= NEAR,
               np.full(K, SWITCH ** 2), f <= F_FLOOR * ten.T2, None, np.zeros(K))
    _loop(run, 0, out, max_iter, deadline)
    return tuple(out[0]), out[1], out[2]
