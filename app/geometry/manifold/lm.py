"""The Levenberg-Marquardt / Newton loop over (a, b) for many tensors at once.

The batched loop keeps the items on the last axis of every array (T as (3, 3, 3, K), the
point x = (a, b) as (2, 3, K)), so that each numpy call runs over K contiguous items and the
3-vectors and 3x3 blocks are its leading axes (with the items first, numpy's inner loops ran
over 3 or 6 entries, and an iteration cost 2.4 us per item at K = 10,000, against 0.6 us
now). It computes the quantities of the one-tensor loop below, and solves each step's
system P (M + D) P + XX in the 4-dimensional tangent space it acts on, as that loop does:
with E = blockdiag([p q], [r s]) orthonormal tangent bases at a and b, P = E E^T and the
inverse is E H^-1 E^T + XX, H = E^T (M + D) E (``_Step``).
"""

from __future__ import annotations

import time

import numpy as np

from .._arrays import Array
from ..errors import DeadlineExceeded
from .lm_one import CUBIC, HAND_OFF, NEAR, NEWTON_MU, SWITCH, _levenberg_marquardt_one
from .objective import (
    Ends,
    _closed_form,
    _compress,
    _contractions,
    _negligible,
    _residual_items,
    _retract,
    _sum_squares,
    _sum_squares_items,
    _tangent_bases,
)
from .solve import factor4, solve4

# The batched loop evaluates f from its closed form when f is over this for every item.
CLOSED_FORM_ABOVE = 1e-3


class _Point:
    """The state at x (2, 3, K): Z (2, 3, 3, K) with Z[0, n] = T_n b and Z[1, n] = T_n^T a
    (the a and b parts of Z_n), c (3, K) with c_n = a . T_n b, and half the gradient
    g6 (2, 3, K) = N x + sum_n c_n Z_n, by sphere."""

    __slots__ = ("Z", "c", "g6", "x")

    def __init__(self, T: Array, AB: Array, x: Array) -> None:
        Z, c = _contractions(T, x)
        self.g6: Array = np.einsum("nk,snuk->suk", c, Z) - np.einsum("suwk,swk->suk", AB, x)
        self.x, self.Z, self.c = x, Z, c

    def residual(self, T: Array) -> Array:
        """``Q_a T_n Q_b`` (3, 3, 3, K) (``_residual_items``)."""
        return _residual_items(T, self.x, self.Z, self.c)

    def objective(self, T: Array, T2: Array) -> Array:
        """f = |R|^2 (K,), for T2 = |T|^2: from the closed form
        ``|T|^2 - sum_n (|T_n b|^2 + |T_n^T a|^2 - c_n^2)`` when it is over CLOSED_FORM_ABOVE
        for every item (its absolute error, of order eps |T|^2, is then at most 1e-12 f),
        otherwise from the residual, which keeps the relative accuracy of a small f."""
        f = _closed_form(T2, self.Z, self.c)
        if np.all(f > CLOSED_FORM_ABOVE):
            return f
        return _sum_squares_items(self.residual(T))

    def take(self, keep: Array) -> None:
        self.x, self.Z, self.c, self.g6 = (_compress(keep, v) for v in (self.x, self.Z,
                                                                        self.c, self.g6))

    def subset(self, keep: Array) -> _Point:
        """A new point of the items where keep (K,) is true."""
        out = object.__new__(_Point)
        out.x, out.Z, out.c, out.g6 = (_compress(keep, v) for v in (self.x, self.Z, self.c,
                                                                     self.g6))
        return out

    def merge(self, take: Array, other: _Point) -> None:
        """This point where take is false, other's where it is true."""
        self.x, self.Z, self.c, self.g6 = (np.where(take, u, v) for u, v in zip(
            (other.x, other.Z, other.c, other.g6), (self.x, self.Z, self.c, self.g6),
            strict=True))


class _Step:
    """The 4x4 matrix H = E^T (M + diag(s + damp)) E of each item's step in the tangent
    space at x (``_StepOne``), factored. newton (K,) picks the Newton matrix
    ``N + sum_n (Z_n Z_n^T + c_n S_n)``, otherwise Gauss-Newton's ``N + sum_n Z_n Z_n^T``
    with its diagonal blocks negated; diag (2, K) is s + damp for each sphere."""

    __slots__ = ("E", "H", "ok", "r", "x")

    def __init__(self, pt: _Point, T: Array, AB: Array, newton: Array, diag: Array) -> None:
        x = pt.x
        E = _tangent_bases(x)
        K = x.shape[-1]
        # the tangent coordinates of the Z_n, z (4, 3, K), and their Gram matrix
        z = np.einsum("snuk,siuk->sink", pt.Z, E).reshape((4, 3, K))
        H = np.einsum("ink,jnk->ijk", z, z)
        # N = -blockdiag(A, B) in the bases: the forms E[s]^T AB[s] E[s] (2, 2, 2, K)
        F = np.einsum("siuk,suwk,sjwk->sijk", E, AB, E, optimize=False)
        sign = np.where(newton, 1.0, -1.0)
        H[:2, :2] -= F[0]
        H[2:, 2:] -= F[1]
        H[:2, :2] *= sign
        H[2:, 2:] *= sign
        if newton.any():            # S_n's block sum_n c_n T_n, in the bases
            C = np.einsum("nk,nuvk->uvk", pt.c, T)
            FC = np.einsum("iuk,uvk,jvk->ijk", E[0], C, E[1], optimize=False)
            FC *= newton
            H[:2, 2:] += FC
            H[2:, :2] += FC.swapaxes(0, 1)
        flat = H.reshape((16, K))
        flat[0:6:5] += diag[0]
        flat[10:16:5] += diag[1]
        with np.errstate(divide="ignore", invalid="ignore"):   # where not ok: LAPACK's
            r, ok = factor4(H)
        self.r: Array = np.array(r)
        self.ok: Array = ok
        self.x, self.E, self.H = x, E, H

    def take(self, keep: Array) -> None:
        """Only the items where keep (K,) is true, as ``_Point.take``."""
        self.x, self.E, self.H, self.r, self.ok = self._kept(keep)

    def subset(self, keep: Array) -> _Step:
        """A new step of the items where keep (K,) is true."""
        out = object.__new__(_Step)
        out.x, out.E, out.H, out.r, out.ok = self._kept(keep)
        return out

    def _kept(self, keep: Array) -> tuple[Array, ...]:
        return tuple(_compress(keep, v) for v in (self.x, self.E, self.H, self.r, self.ok))

    def _solve(self, rhs: Array) -> Array:
        """H^-1 rhs (4, K): from the factors, by LAPACK where they are not ok."""
        with np.errstate(divide="ignore", invalid="ignore"):
            y = np.stack(solve4(self.r, rhs))
        bad = np.flatnonzero(~self.ok)
        if bad.size:
            y[:, bad] = np.linalg.solve(np.take(self.H, bad, axis=-1).transpose(2, 0, 1),
                                        rhs[:, bad].T[..., None])[..., 0].T
        return y

    def step(self, g6: Array) -> tuple[Array, Array, Array]:
        """At its own x: d = -E H^-1 E^T g6 (2, 3, K) (E^T g6 = E^T P g6), |d|^2 and P g6 . d
        (K,), the last two from the tangent coordinates y = -H^-1 E^T g6 (E orthonormal)."""
        K = g6.shape[-1]
        rhs = np.einsum("siuk,suk->sik", self.E, g6).reshape((4, K))
        y = self._solve(rhs)
        d = np.einsum("sik,siuk->suk", y.reshape((2, 2, K)), self.E)
        np.negative(d, out=d)
        return d, np.einsum("ik,ik->k", y, y), -np.einsum("ik,ik->k", rhs, y)

    def solve(self, g: Array) -> tuple[Array, Array, Array]:
        """d = -(E H^-1 E^T + XX) g (2, 3, K) for any g (2, 3, K), |d|^2 and g . d (K,): the
        chord, this step's matrix at the next point."""
        x, E = self.x, self.E
        K = x.shape[-1]
        y = self._solve(np.einsum("siuk,suk->sik", E, g).reshape((4, K)))
        d = np.einsum("sik,siuk->suk", y.reshape((2, 2, K)), E)
        d += np.einsum("suk,suk->sk", x, g)[:, None] * x
        np.negative(d, out=d)
        dd = d.reshape((6, K))
        return d, np.einsum("ik,ik->k", dd, dd), np.einsum("ik,ik->k", g.reshape((6, K)), dd)


def _levenberg_marquardt_few(T: Array, a: Array, b: Array, max_iter: int,
                             deadline: float | None
                             ) -> Ends:
    """``_levenberg_marquardt`` of a few items, each by the one-tensor loop."""
    ends = [_levenberg_marquardt_one(t, [*u, *v], max_iter, deadline)
            for t, u, v in zip(T, a.tolist(), b.tolist(), strict=True)]
    x = np.array([e[0] for e in ends]).reshape((-1, 2, 3))
    R = np.array([e[4] for e in ends]).reshape((-1, 3, 3, 3))
    return Ends(x[:, 0], x[:, 1], _sum_squares(R), np.array([e[2] for e in ends], dtype=bool),
                np.array([e[3] for e in ends], dtype=np.int64), R)


class _Run:
    """The batched loop's items and their state: indices idx into the outputs, the tensors T
    (3, 3, 3, K), |T|^2, AB, f, the damping (mu, newton, radius), the point pt, done, and the
    chord (the factored matrix of the last step, taken unevaluated) with the length of the
    steps since it was made (reach)."""

    __slots__ = ("AB", "T", "T2", "chord", "done", "f", "idx", "mu", "newton", "pt", "radius",
                 "reach")

    def __init__(self, idx: Array, T: Array, T2: Array, AB: Array, f: Array, mu: Array,
                 newton: Array, radius: Array, pt: _Point, done: Array,
                 chord: _Step | None, reach: Array) -> None:
        self.idx, self.T, self.T2, self.AB, self.f = idx, T, T2, AB, f
        self.mu, self.newton, self.radius, self.pt, self.done = mu, newton, radius, pt, done
        self.chord, self.reach = chord, reach

    def keep(self, keep: Array) -> None:
        """Only the items where keep (K,) is true from now on."""
        self.idx, self.T, self.T2, self.AB, self.f, self.mu, self.newton, self.radius, \
            self.done, self.reach = (_compress(keep, v) for v in (
                self.idx, self.T, self.T2, self.AB, self.f, self.mu, self.newton, self.radius,
                self.done, self.reach))
        self.pt.take(keep)
        if self.chord is not None:
            self.chord.take(keep)

    def split(self, part: Array, pt: _Point, done: Array, chord: _Step | None,
              reach: Array) -> _Run:
        """A run of the items where part (K,) is true, at pt, done, chord and reach given for
        those items; this run keeps the others."""
        idx, T, T2, AB, f, mu, newton, radius = (
            _compress(part, v) for v in (self.idx, self.T, self.T2, self.AB, self.f, self.mu,
                                         self.newton, self.radius))
        sub = _Run(idx, T, T2, AB, f, mu, newton, radius, pt, done, chord, reach)
        self.keep(~part)
        return sub


def _lm_loop(run: _Run, start: int, out: tuple[Array, Array, Array], max_iter: int,
             deadline: float | None, hand_off: int) -> None:
    """The iterations of ``_levenberg_marquardt`` from ``start`` for the items of run, each
    written to out = (x, converged, iterations) as it ends.

    As in the one-tensor loop, an item whose Newton step was taken unevaluated goes on with
    that step's matrix (a chord) while the chord's steps stay short enough, and makes a new
    one in the iteration where they do not: the items that part ways with the others go on in
    a loop of their own (near the manifold one matrix then serves most tensors to the end,
    where a batch that had to agree made two or three)."""
    x_out, conv_out, its_out = out
    for it in range(start, max_iter + 1):
        pt, done = run.pt, run.done
        ndone = np.count_nonzero(done)
        if ndone == run.idx.size:
            x_out[..., run.idx], conv_out[run.idx], its_out[run.idx] = pt.x, True, it
            return
        if ndone:
            di = run.idx[done]
            x_out[..., di], conv_out[di], its_out[di] = pt.x[..., done], True, it
            run.keep(~done)
            pt = run.pt
        idx, T, T2, AB, f = run.idx, run.T, run.T2, run.AB, run.f
        mu, newton, radius = run.mu, run.newton, run.radius
        if it == max_iter:
            x_out[..., idx], its_out[idx] = pt.x, it
            return
        if idx.size <= hand_off and run.chord is None:
            for j, i in enumerate(idx.tolist()):
                xj, _, conv_out[i], its_out[i], _, _ = _levenberg_marquardt_one(
                    T[..., j], pt.x[..., j].ravel().tolist(), max_iter, deadline,
                    (float(mu[j]), bool(newton[j]), float(radius[j])), it)
                x_out[..., i] = np.reshape(xj, (2, 3))
            return
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("the distance computation ran past the request deadline")
        k = idx.size
        s = -np.einsum("suk,suk->sk", pt.g6, pt.x)          # (s_a, s_b)
        chord = run.chord
        if chord is not None:
            # the last step was a short Newton step taken unevaluated: the Hessian has hardly
            # changed. The chord's step is taken unevaluated too where the Hessian's change
            # along the steps since (about 32 reach) and the cubic remainder cannot undo its
            # predicted decrease, as in the one-tensor loop
            d, step2, gd = chord.solve(pt.g6 + s[:, None] * pt.x)     # P g6
            pred = 0.5 * (NEWTON_MU * step2 - gd)
            final = _negligible(step2, pred, f)
            length = np.sqrt(step2)
            go = final | (CUBIC * step2 * (length + run.reach) <= pred)
            ngo = np.count_nonzero(go)
            if ngo < k:
                # the others make a new matrix, in this iteration, in a loop of their own
                rest = ~go
                sub = run.split(rest, run.pt.subset(rest), np.zeros(k - ngo, dtype=bool), None,
                                np.zeros(k - ngo))
                _lm_loop(sub, it, out, max_iter, deadline, hand_off)
                if not ngo:
                    return
                d, final, length = _compress(go, d), final[go], length[go]
                pt = run.pt
            xn = _retract(pt.x, d)
            if np.count_nonzero(final) == ngo:
                pt.x, run.done = xn, final
            else:
                run.pt, run.done, run.reach = _Point(run.T, run.AB, xn), final, run.reach + length
            continue
        # mu times trace(J^T J) / 4 = (s_a + s_b + f) / 2, as the optimiser always did
        damp = np.where(newton, NEWTON_MU, mu * ((s[0] + s[1] + f) / 2))
        step = _Step(pt, T, AB, newton, s + damp)
        d, step2, gd = step.step(pt.g6)
        # the decrease of f/2 the model predicts: -(g.d + d^T H d / 2), H d = -g - damp d
        pred = 0.5 * (damp * step2 - gd)
        final = _negligible(step2, pred, f)
        xn = _retract(pt.x, d)
        nfinal = np.count_nonzero(final)
        if nfinal == k:
            pt.x, run.done = xn, final
            continue
        blind = final | (newton & (CUBIC * step2 * np.sqrt(step2) <= pred))
        ptn = _Point(T, AB, xn)
        nblind = np.count_nonzero(blind)
        if nblind == k:
            run.pt, run.done = ptn, final
            run.chord, run.reach = step, np.sqrt(step2)
            continue
        ride = blind & ~final
        if ride.any():
            # taken unevaluated: these go on with this step's matrix, in a loop of their own
            sub = run.split(ride, ptn.subset(ride), np.zeros(np.count_nonzero(ride), bool),
                            step.subset(ride), np.sqrt(step2[ride]))
            _lm_loop(sub, it + 1, out, max_iter, deadline, hand_off)
            keep = ~ride
            ptn.take(keep)
            step2, final, blind = step2[keep], final[keep], blind[keep]
            idx, T, T2, AB, f = run.idx, run.T, run.T2, run.AB, run.f
            mu, newton, radius, pt = run.mu, run.newton, run.radius, run.pt
        fn = ptn.objective(T, T2)
        better = fn < f
        take = better | blind
        if np.all(take):
            run.pt, run.f = ptn, fn
        else:
            pt.merge(take, ptn)
            run.f = np.where(take, fn, f)
        run.mu = np.where(newton, mu, np.where(better, np.maximum(mu / 3, 1e-12), mu * 4))
        # a Newton step that failed: back to Gauss-Newton until the steps are 10x shorter
        run.radius = np.where(newton & ~take, radius * 1e-2, radius)
        run.newton = take & (newton | (step2 <= radius))
        run.done = final | (run.f <= 1e-30) | (run.mu > 1e12)


def _levenberg_marquardt(T: Array, a: Array, b: Array, max_iter: int, deadline: float | None,
                         hand_off: int = HAND_OFF
                         ) -> Ends:
    """Batched damped Newton over (a, b) on S^2 x S^2. T (K, 3, 3, 3); a, b (K, 3).

    Once at most ``hand_off`` items iterate (and no chord step is pending) each goes on in
    the one-tensor loop from its state (``_lm_loop``). Returns a, b, f, converged, iterations
    and the residual R (K, 3, 3, 3) at (a, b), with ``f = |R|^2``.
    """
    K = T.shape[0]
    if K <= hand_off:
        return _levenberg_marquardt_few(T, a, b, max_iter, deadline)
    T = np.ascontiguousarray(np.moveaxis(T, 0, -1))      # (3, 3, 3, K)
    # A = sum_n T_n T_n^T and B = sum_n T_n^T T_n, (2, 3, 3, K)
    AB = np.stack([np.einsum("nuvk,nwvk->uwk", T, T), np.einsum("nuvk,nuwk->vwk", T, T)])
    x_out = np.stack([a.T, b.T])                                  # (2, 3, K)
    out = (x_out, np.zeros(K, dtype=bool), np.zeros(K, dtype=np.int64))
    pt = _Point(T, AB, x_out.copy())
    T2 = _sum_squares_items(T)
    f = pt.objective(T, T2)
    # mu: Levenberg-Marquardt damping of Gauss-Newton steps; newton: the next step is a
    # Newton step; radius: the squared Gauss-Newton step that switches to Newton
    run = _Run(np.arange(K), T, T2, AB, f, np.full(K, 1e-3), f <= NEAR, np.full(K, SWITCH ** 2),
               pt, f <= 1e-30, None, np.zeros(K))
    _lm_loop(run, 0, out, max_iter, deadline, hand_off)
    R = np.moveaxis(_residual_items(T, x_out, *_contractions(T, x_out)), -1, 0)
    return Ends(x_out[0].T, x_out[1].T, _sum_squares(R), out[1], out[2], R)
