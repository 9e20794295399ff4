"""The gold-standard (maximum-likelihood) fit of three cameras to point and segment triplets
(Hartley & Zisserman, alg. 16.3, with segments), by sparse Levenberg-Marquardt.

**Objective.** With cameras P_1 = [I|0], P_2, P_3, 3D points X_i and 3D lines L_j,

    f = sum_i sum_v |pi(P_v X_i) - x_iv|^2  +  sum_j sum_v sum_e d(e_jve, image of L_j in v)^2,

every distance in pixels: under isotropic Gaussian noise on the image coordinates (and on the
segments' end points, measured orthogonally to the line) this is minus twice the
log-likelihood, so its minimiser is the maximum-likelihood estimate (docs/conventions.md §4). The
reported ``rms`` is ``sqrt(f / (3 N + 6 M))``, the RMS over all image points and end points.

**Conditioning.** The work is done in Hartley's normalised coordinates (``_normalise``): view v
moved by the similarity ``H_v`` (scale s_v), the cameras to ``H_v P_v`` and the world to a
canonical frame of the start (``_canonical_frame``: P_1 = [I|0], P_2 = [A|a] with a^T A = 0,
so the fit does not depend on the frame the start came in). A similarity multiplies
distances by s_v, so each residual is computed in normalised coordinates and divided by s_v:
f is exactly the pixel objective above (a weighted objective in normalised coordinates),
while every number the optimiser touches is of order one. At the end the cameras go back by
``H_v^-1 P'_v G`` (``Normalisation.cameras_to_pixels``, which keeps P_1 = [I|0]), points by
G^-1, lines by ``G^-1 M G^-T`` on their antisymmetric matrices.

**Parameters and gauge.** P_2, P_3 are 24 numbers; points are unit 4-vectors, lines are
Bartoli & Sturm's orthonormal representations (4 parameters, ``measures``). The objective does
not change along 6 + N directions of these: the scale of each camera, the scale of each point,
and the 4-dimensional group of world changes ``G = [[I, 0], [v^T, lam]]`` that keep
``P_1 = [I|0]`` (P_j -> P_j G, X -> G^-1 X, L likewise), whose tangent at the identity moves
column c of both cameras by their last column a_j: ``dP_j = [a_j v^T | lam a_j]`` (with
``dX = -dG X`` for the points). For each such direction, J vanishes on it and the gradient
is orthogonal to it; after the structure is eliminated (below) its camera part n is a null
vector of the reduced camera matrix S (the points' part is what eliminating them chooses), so
adding ``tau n n^T`` (tau > 0, n orthonormal) to S, and ``tau X X^T`` to each point's block,
leaves the Gauss-Newton step unchanged in exact arithmetic and makes the matrices positive
definite: the step is the one of a minimal
local parametrisation (22 camera parameters less the 4 of the gauge, 3 per point), with no
coordinate chosen and no singular chart. The points' scale is handled per point
(``measures``: ``V + D + tau X X^T``). For the 6 camera directions (2 scales, 4 of the
gauge) any positive semi-definite term whose range is exactly their span will do (S
vanishes on that span and the right-hand side has no part in it), so they are only scaled
to unit length, not orthonormalised. Steps retract by normalising the cameras and points
and by rotating the lines (Cayley).

**Jacobians** (closed form; r = residual in pixels, w = P_v X, a = 1 / (s_v w_2), pi = w_k/w_2):

- point, with respect to X: ``a [P_v[k] - pi_k P_v[2]]`` (k = 0, 1);
- point, with respect to P_v (row q, column c): ``a X_c (delta_qk - pi_k delta_q2)``, i.e. the
  outer product of q_k = e_k - pi_k e_2 with a X;
- end point e of a segment, with respect to its image line l: ``g = (e - d n) / rho`` with
  rho = |(l_0, l_1)|, n = (l_0, l_1, 0) / rho; with respect to the line's 4 parameters
  ``g^T R_v dL/dp`` (R_v the 2x2 row minors of P_v, ``l = R_v L``); with respect to P_v
  ``[g]_x P_v M`` (M the line's antisymmetric matrix).

**Schur complement.** The normal matrix is ``[[U, W], [W^T, V]]`` with U the 24x24 camera
block, V block-diagonal (4x4 per point and per line) and W the 24x4 coupling of each point
and line with the cameras (only views 2 and 3 carry camera parameters). With the damping
D (below) and ``V_D = V + D (+ tau X X^T)``:

    (U + D_c + tau N N^T - sum W V_D^-1 W^T) dc = -g_c + sum W V_D^-1 g_x,
    dx = -V_D^-1 (g_x + W^T dc).

The V_D^-1 [W^T, g_x] come from one batched Cholesky over all points (lines) at once
(``lanes4.spd_solve``: arithmetic over lanes, no Python loop over points); the sums are
tensor contractions (BLAS); the 24x24 system is one LAPACK solve.

**Damping.** One dimensionless mu, scaled per block: the cameras by their mean diagonal
entry, each point by its own (a multiple of I, so X stays an eigenvector and the scale
augmentation stays exact), each line parameter by its own diagonal entry (Marquardt: the
four angles of a line are constrained very differently). The gain ratio
rho = (f - f_new) / pred, with the model's predicted decrease ``pred = -g.d + d^T D d``,
drives Nielsen's rule: a step is taken when f decreases, and then
``mu *= max(1/3, 1 - (2 rho - 1)^3)``, nu = 2; otherwise ``mu *= nu``, ``nu *= 2``; from
``mu = MU_START``: the start (the algebraic solution, its DLT points after one Gauss-Newton
step of their own -- it saves a joint iteration, more steps cost more than they save -- and
its lines triangulated optimally) is close.

*Lines between steps.* A line seen from three views near its epipolar planes is weakly held
along some of its four directions, and there the joint quadratic model is poor (steps of
tenths of a radian, refused again and again on Model-House). After each joint step every
line is therefore re-fitted to the new cameras by ``LINE_STEPS`` Gauss-Newton steps of its
own (``measures.fit_lines_lanes``, batched over lines): the objective is then the cameras'
one with the lines (nearly) eliminated exactly, as in variable projection, and the steps
are taken (Model-House segments: 17 steps, none refused, against 37 with 12 refused).

**Stopping.** Converged when the predicted decrease of the next step is at most
``REL_TOL f`` while mu <= 1 (the gradient is small in the metric of J^T J: no step can lower
f by more), or a step taken lowered f by at most ``REL_TOL f``, or two Gauss-Newton steps
(mu <= ``GN_MU``) taken in a row lowered it by d_1 > d_2 (relative) and the decreases still
to come, extrapolated as the geometric series of their ratio q = d_2 / d_1
(``d_2 q / (1 - q)``), are at most ``REL_TOL``: near the minimum the steps converge at least
linearly (Julià's scene: d = 2.5e-2, 5.8e-7, then 1.2e-11 where the series says 1.3e-11), so
the last step, which would only confirm it, is not computed; or f is rounding (``FLOOR_RMS``:
noise-free data). Not converged when ``max_iterations`` steps were computed
or mu passed ``MU_MAX``. The deadline (``time.monotonic()`` value) is checked before every
iteration.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._arrays import Array, as_array
from ..camera import validate_cameras
from ..errors import DeadlineExceeded, DegenerateConfigurationError, InvalidInputError
from ..lines import centre_of_rows
from . import measures as _m
from . import plucker as _pl
from ._normalise import Normalisation, normalisation
from .lanes4 import spd_solve

MAX_ITERATIONS = 100
REL_TOL = 1e-10
MU_START = 1e-6
# Gauss-Newton steps re-fitting every line to the cameras after each joint step (docstring)
LINE_STEPS = 5
# an RMS below this (px) is rounding: noise-free data, nothing left to fit
FLOOR_RMS = 1e-10
# problems with fewer equations (4 per point, 2 per segment) restart from leaving each one
# out (``restarts``), with that many iterations for the fit of the others; a restart replaces
# the fit when it is lower by this fraction
RESTART_BELOW = 40
RESTART_ITERATIONS = 30
RESTART_GAIN = 1e-9
# mu (relative to the blocks' diagonals) beyond this: steps no longer move anything; at most
# GN_MU the steps are Gauss-Newton's to within 0.1% (the stopping rule's extrapolation)
MU_MAX, GN_MU = 1e16, 1e-3


@dataclass(frozen=True)
class GoldStandard:
    """The maximum-likelihood cameras and structure, in pixels."""

    cameras: Array            # (3, 3, 4), P_1 = [I|0]
    points3d: Array           # (N, 4), unit, in the frame of ``cameras``
    lines3d: Array            # (M, 6), unit Plücker (the order of docs/conventions.md §1)
    rms: float                # px, over the 3N image points and 6M end points
    start_rms: float          # the same at the start (the DLT points after one GN step)
    point_residuals: Array    # (N,) px, RMS over the three views
    segment_residuals: Array  # (M,) px, RMS of the six end-point distances
    iterations: int
    converged: bool


@dataclass
class _Data:
    x: Array     # (3, 2, N) normalised points
    e: Array     # (3, 2, 3, M) normalised homogeneous end points
    wv: Array    # (3, 1): 1 / s_v


@dataclass
class _State:
    P: Array     # (3, 3, 4), P[0] = [I|0], P[1], P[2] unit
    X: Array     # (4, N)
    U: Array     # (3, 3, M)
    w: Array     # (2, M)


class _Points:
    """The points' residuals and blocks at one state (module docstring), with the coupling
    kept in its product form: the camera block of point i's Jacobian in view v is
    ``q_k (x) a X_i`` (q_k = e_k - pi_k e_2), so ``W_i = X_i (x) B_i`` with the 6x4
    ``B_i[v] = a^2 Q P_v`` (Q = sum_k q_k q_k^T), and the reduced matrix's correction
    ``sum_i W_i V_i^-1 W_i^T`` is ``sum_i (B_i V_i^-1 B_i^T) (x) X_i X_i^T``: one product of a
    36 x N by an N x 16 matrix, no 24 x 4 block per point."""

    def __init__(self, P: Array, X: Array, d: _Data) -> None:
        self.r, self.JX, self.a, self.proj = _m.point_terms(P[..., None], X, d.x, d.wv)
        self.X = X
        self.f = float(np.einsum("vkn,vkn->", self.r, self.r))

    def normal(self) -> None:
        """The blocks of the normal equations (only for a state a step starts from: the
        trial that ends the fit needs its residuals alone)."""
        r, JX, a, proj, X = self.r, self.JX, self.a, self.proj, self.X
        N = X.shape[1]
        pr, J2, a2 = proj[1:], JX[1:], a[1:, None]                # views 2, 3
        B = np.empty((2, 3, 4, N))
        B[:, :2] = a2[:, None] * J2
        B[:, 2] = -(pr[:, 0, None] * B[:, 0] + pr[:, 1, None] * B[:, 1])
        self.B = B
        self.XX = (X[:, None] * X[None]).reshape(16, N)
        # U_v = sum_i a^2 Q_i (x) X_i X_i^T, g_c[v] = sum_i (sum_k r_k q_k) (x) a X_i
        aa = a[1:] * a[1:]
        Q = np.empty((2, 3, 3, N))
        Q[:, 0, 0] = Q[:, 1, 1] = aa
        Q[:, 0, 1] = Q[:, 1, 0] = 0.0
        Q[:, 0, 2] = Q[:, 2, 0] = -aa * pr[:, 0]
        Q[:, 1, 2] = Q[:, 2, 1] = -aa * pr[:, 1]
        Q[:, 2, 2] = aa * (pr[:, 0] * pr[:, 0] + pr[:, 1] * pr[:, 1])
        UQ = (Q.reshape(18, N) @ self.XX.T).reshape(2, 3, 3, 4, 4)
        self.Uc = np.zeros((24, 24))
        for v in range(2):
            self.Uc[12 * v:12 * v + 12, 12 * v:12 * v + 12] = UQ[v].transpose(0, 2, 1, 3
                                                                              ).reshape(12, 12)
        rr = r[1:]
        rho = np.stack([rr[:, 0], rr[:, 1], -(rr[:, 0] * pr[:, 0] + rr[:, 1] * pr[:, 1])], 1)
        self.gc = ((rho * a2).reshape(6, N) @ X.T).reshape(24)
        self.V = np.einsum("vkpn,vkqn->pqn", JX, JX)
        self.g = np.einsum("vkpn,vkn->pn", JX, r)

    def reduce(self, mu: float) -> tuple[Array, Array]:
        """The correction of the reduced matrix and right-hand side for damping mu (times
        each point's mean diagonal: X stays an eigenvector of the damping)."""
        N = self.X.shape[1]
        tau = np.einsum("ppn->n", self.V)
        self.D = (mu * 0.25) * tau
        A = self.V + self.D * _EYE4 + tau * self.XX.reshape(4, 4, N)
        B = self.B.reshape(6, 4, N)
        # [V^-1 B^T | V^-1 g] from one solve with seven right-hand sides
        Y = spd_solve(A, np.concatenate([B.transpose(1, 0, 2), self.g[:, None]], 1))
        self.Y = Y
        K = np.einsum("rdn,dsn->rsn", B, Y[:, :6]).reshape(36, N)
        S = (K @ self.XX.T).reshape(2, 3, 2, 3, 4, 4)
        S = S.transpose(0, 1, 4, 2, 3, 5).reshape(24, 24)
        Cg = np.einsum("rdn,dn->rn", B, Y[:, 6])
        rhs = (Cg @ self.X.T).reshape(24)
        return S, rhs

    def back(self, dc: Array, P: Array) -> Array:
        """dx = -V^-1 (g + W^T dc), with W^T dc = sum_(v,r) B[v, r] (dP_v X)[r]."""
        y = np.einsum("vrc,cn->vrn", dc.reshape(2, 3, 4), self.X).reshape(6, -1)
        out: Array = -(self.Y[:, 6] + np.einsum("drn,rn->dn", self.Y[:, :6], y))
        return out


def _structure_step(P: Array, X: Array, d: _Data, mu: float) -> Array:
    """The damped Gauss-Newton step (4, N) of the points alone, the cameras fixed: V and g of
    the points' blocks (``_Points``), damped as there."""
    r, JX, _, _ = _m.point_terms(P[..., None], X, d.x, d.wv)
    V = np.einsum("vkpn,vkqn->pqn", JX, JX)
    tau = np.einsum("ppn->n", V)
    A = V + ((mu * 0.25) * tau) * _EYE4 + tau * (X[:, None] * X[None])
    out: Array = -spd_solve(A, np.einsum("vkpn,vkn->pn", JX, r))
    return out


class _Lines:
    """The segments' residuals and blocks at one state, with the 24x4 coupling W of each line
    formed explicitly (the camera Jacobian ``[g]_x P M`` has no product form)."""

    def __init__(self, P: Array, U: Array, w: Array, d: _Data) -> None:
        M = U.shape[2]
        R = _m.line_projections(P[..., None])                               # (3, 3, 6, 1)
        L = _pl.plucker(U, w)
        r, G, _ = _m.line_terms(R, L, d.e, d.wv)
        RT = np.einsum("vnj...,jp...->vnp...", R, _pl.plucker_tangent(U, w))  # (3, 3, 4, M)
        JL = np.einsum("venm,vnpm->vepm", G, RT)                            # (3, 2, 4, M)
        PM = np.einsum("vrc,cdm->vrdm", P[1:], _pl.line_matrix_lanes(L))     # (2, 3, 4, M)
        g0, g1, g2 = (G[1:, :, i, None] for i in range(3))                   # (2, 2, 1, M)
        y0, y1, y2 = (PM[:, None, i] for i in range(3))                      # (2, 1, 4, M)
        Jc = np.stack([g1 * y2 - g2 * y1, g2 * y0 - g0 * y2, g0 * y1 - g1 * y0],
                      axis=2).reshape(2, 2, 12, M)                           # [g]_x P M
        self.Uc = np.zeros((24, 24))
        for v in range(2):
            self.Uc[12 * v:12 * v + 12, 12 * v:12 * v + 12] = np.tensordot(
                Jc[v], Jc[v], ([0, 2], [0, 2]))
        self.gc = np.einsum("vejm,vem->vj", Jc, r[1:]).reshape(24)
        self.W = np.einsum("vejm,vepm->vjpm", Jc, JL[1:]).reshape(24, 4, M)
        self.V = np.einsum("vepm,veqm->pqm", JL, JL)
        self.g = np.einsum("vepm,vem->pm", JL, r)
        self.r = r
        self.f = float(np.einsum("vkm,vkm->", r, r))

    def normal(self) -> None:
        """The blocks are formed with the residuals (the lines' refit needs them anyway)."""

    def reduce(self, mu: float) -> tuple[Array, Array]:
        """As the points', with mu times each line's own diagonal (Marquardt's scaling: the
        four angles of a line are constrained very differently)."""
        diag = np.einsum("ppm->pm", self.V)
        self.D = mu * np.maximum(diag, 1e-12 * diag.max(axis=0))
        A = self.V + self.D * _EYE4
        Y = spd_solve(A, np.concatenate([self.W.transpose(1, 0, 2), self.g[:, None]], 1))
        self.Y = Y
        return (np.tensordot(self.W, Y[:, :24], ([1, 2], [0, 2])),
                np.tensordot(self.W, Y[:, 24], ([1, 2], [0, 1])))

    def back(self, dc: Array, P: Array) -> Array:
        out: Array = -(self.Y[:, 24] + np.einsum("pjk,j->pk", self.Y[:, :24], dc))
        return out


_EYE4 = np.eye(4)[..., None]
_EYE24 = np.eye(24)
_COLUMNS = np.arange(4)


@dataclass
class _Blocks:
    """Residuals at one state, and the normal-equation blocks once ``normal`` formed them."""

    f: float
    points: _Points | None
    lines: _Lines | None
    Uc: Array | None = None    # (24, 24)
    gc: Array | None = None    # (24,)

    @property
    def parts(self) -> list[_Points | _Lines]:
        return [p for p in (self.points, self.lines) if p is not None]

    def normal(self) -> tuple[Array, Array]:
        """Uc and gc, the parts' blocks formed on the first call."""
        if self.Uc is None or self.gc is None:
            for p in self.parts:
                p.normal()
            self.Uc = sum((p.Uc for p in self.parts), np.zeros((24, 24)))
            self.gc = sum((p.gc for p in self.parts), np.zeros(24))
        return self.Uc, self.gc


def _blocks(s: _State, d: _Data) -> _Blocks:
    pts = _Points(s.P, s.X, d) if s.X.shape[1] else None
    lns = _Lines(s.P, s.U, s.w, d) if s.U.shape[2] else None
    return _Blocks(sum(p.f for p in (pts, lns) if p is not None), pts, lns)


def _null_directions(P: Array) -> Array:
    """The camera directions (24, 6) along which f is constant, each of unit length: the
    scales of P_2, P_3 and the 4 world changes that keep P_1 = [I|0]."""
    n = np.zeros((6, 2, 3, 4))
    n[0, 0] = P[1]
    n[1, 1] = P[2]
    n[2 + _COLUMNS, :, :, _COLUMNS] = P[1:, :, 3]        # column c of both moved by a_j
    q = n.reshape(6, 24)
    out: Array = (q / np.sqrt(np.einsum("kj,kj->k", q, q))[:, None]).T
    return out


def _step(b: _Blocks, s: _State, mu: float) -> tuple[Array, list[Array], float]:
    """The damped Gauss-Newton step (camera part (24,), the parts of points and lines) and
    its predicted decrease (module docstring)."""
    Uc, gc = b.normal()
    camera_damping = mu * Uc.trace() / 24.0
    S = Uc + camera_damping * _EYE24
    rhs = -gc
    for part in b.parts:
        dS, drhs = part.reduce(mu)
        S -= dS
        rhs += drhs
    tau = S.trace() / 24.0
    n = _null_directions(s.P)
    S += tau * (n @ n.T)
    dc = np.linalg.solve(S, rhs)
    dxs = [part.back(dc, s.P) for part in b.parts]
    pred = float(dc @ (camera_damping * dc - gc))
    for dx, part in zip(dxs, b.parts, strict=True):
        pred += float(np.einsum("pk,pk->", dx, part.D * dx - part.g))
    return dc, dxs, pred


def _moved(s: _State, dc: Array, dxs: list[Array], d: _Data) -> _State:
    P = s.P.copy()
    for v in range(2):
        Q = s.P[v + 1] + dc[12 * v:12 * v + 12].reshape(3, 4)
        P[v + 1] = Q / np.sqrt(np.sum(Q * Q))
    X, U, w = s.X, s.U, s.w
    i = 0
    if X.shape[1]:
        X = _pl.unit_lanes(X + dxs[0])
        i = 1
    if U.shape[2]:
        U, w = _pl.rotate_line(U, w, dxs[i])
        if LINE_STEPS:
            L = _m.fit_lines_lanes(P[..., None], d.e, d.wv, LINE_STEPS, (U, w))[0]
            U, w = _pl.orthonormal(L)
    return _State(P, X, U, w)


def _canonical_frame(Pn: Array) -> Array:
    """The cameras (3, 3, 4) in the world frame where P_1 = [I|0] and P_2 = [A | a] with
    ``a^T A = 0`` and ``|a| = |A| / sqrt(3)``, P_2 and P_3 of unit norm.

    The first change is the inverse of [P_1; C_1^T]. The changes that keep P_1 = [I|0] are
    ``[[I, 0], [v^T, lam]]``: ``A -> A + a v^T``, ``a -> lam a``; v = -A^T a / |a|^2 makes the
    columns of A orthogonal to a (Hartley & Zisserman's [e']_x F | e' form) and lam balances
    the two parts. So the frame the fit starts in depends on the start's geometry only, not
    on the frame it came in: the answer is the same for any projective change of the start,
    and its conditioning is that of the cameras."""
    # No camera's scale changes the frame (out is normalised below), so each is first brought
    # to unit magnitude by a power of two (exact): a start at the edges of the doubles (pixels
    # near 1e-300, conditioned by ~1e300) would overflow C's minors, cubes of P_1's entries,
    # and a @ a. C's own scale and sign change nothing either.
    Pn = np.ldexp(Pn, -np.frexp(np.max(np.abs(Pn), axis=(1, 2)))[1][:, None, None])
    C = centre_of_rows(Pn[0])
    Q = Pn @ np.linalg.inv(np.vstack([Pn[0], C[None]]))
    A, a = Q[1, :, :3], Q[1, :, 3]
    aa = float(a @ a)
    if not aa > 1e-24 * float(np.sum(A * A)):
        raise DegenerateConfigurationError(
            "the start's first two optical centres coincide: no epipolar geometry to refine",
            field="cameras0")
    G = np.eye(4)
    G[3, :3] = -(A.T @ a) / aa
    A2 = A + np.outer(a, G[3, :3])
    flat = A2.ravel()
    G[3, 3] = math.sqrt(float(flat.dot(flat))) / math.sqrt(3.0 * aa)   # np.linalg.norm's
    out: Array = Q @ G
    out[0] = np.eye(3, 4)
    out[1:] /= np.sqrt(np.add.reduce(out[1:] * out[1:], axis=(1, 2), keepdims=True))
    return out


def _validated(cameras0: Any, points: Any, segments: Any
               ) -> tuple[Array, Array, Array]:
    P = validate_cameras(as_array(cameras0, (3, 3, 4), "cameras0"), "cameras0")
    if P.shape != (3, 3, 4):
        raise InvalidInputError(f"cameras0 must have shape (3, 3, 4); got {P.shape}",
                                field="cameras0")
    out = []
    for value, core, name in ((points, (3, 2), "points"), (segments, (3, 4), "segments")):
        if value is None:
            out.append(np.zeros((0,) + core))
            continue
        a = as_array(value, core, name)
        if a.ndim != 3:
            raise InvalidInputError(f"{name} must have shape (K, {core[0]}, {core[1]}); got "
                                    f"{a.shape}", field=name)
        out.append(a)
    if out[0].shape[0] == 0 and out[1].shape[0] == 0:
        raise InvalidInputError("the gold standard needs points or segments", field="points")
    return P, out[0], out[1]


def _to_pixels(nz: Normalisation, s: _State) -> tuple[Array, Array, Array]:
    """Cameras (3, 3, 4), points (N, 4) and lines (M, 6) of the pixels' frame."""
    cams = nz.cameras_to_pixels(s.P)
    cams[0] = np.eye(3, 4)                                       # exactly (it is to rounding)
    Gi = np.zeros((4, 4))                                          # G^-1 = diag(H_1^-1, 1)
    Gi[:3, :3] = nz.H_inv[0]
    Gi[3, 3] = 1.0
    X = _pl.unit_lanes(Gi @ s.X).T
    if s.U.shape[2] == 0:
        return cams, X, np.zeros((0, 6))
    Mn = _pl.line_matrix_lanes(_pl.plucker(s.U, s.w))                # (4, 4, M)
    Mp = np.einsum("ab,bcm,dc->adm", Gi, Mn, Gi)
    L = np.stack([Mp[i, j] for i, j in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))], -1)
    L /= np.linalg.norm(L, axis=1, keepdims=True)
    return cams, X, L


def gold_standard(cameras0: Any, points: Any = None, segments: Any = None, *,
                  deadline: float | None = None, max_iterations: int = MAX_ITERATIONS,
                  conditioning: Normalisation | None = None, checked: bool = False
                  ) -> GoldStandard:
    """The maximum-likelihood cameras, points and lines (module docstring), with the
    restarts of a barely constrained problem (``restarts``).

    Parameters
    ----------
    cameras0 : array_like, shape (3, 3, 4)
        Starting cameras in pixels, any projective frame (P_1 of rank 3).
    points : array_like, shape (N, 3, 2), optional
        Point triplets, pixels.
    segments : array_like, shape (M, 3, 4), optional
        Segment triplets, end points (x, y, x', y') in pixels.
    deadline : float, optional
        A ``time.monotonic()`` value; DeadlineExceeded is raised past it (between iterations).
    conditioning : Normalisation, optional
        Hartley's normalisation of these points and segments when the caller has it (the
        answer is the same; it is not computed again).
    checked : bool
        The caller (``estimate_trifocal``) has validated them: cameras0 a finite (3, 3, 4)
        array of its own fit, points (N, 3, 2) and segments (M, 3, 4) finite arrays (either
        may be empty, not both); they are used as they are.
    """
    P0, pts, segs = ((np.asarray(cameras0), np.asarray(points), np.asarray(segments))
                     if checked else _validated(cameras0, points, segments))
    fit = _gold_standard(P0, pts, segs, deadline, max_iterations, conditioning)
    equations = 4 * len(fit.point_residuals) + 2 * len(fit.segment_residuals)
    if equations < RESTART_BELOW and fit.rms > FLOOR_RMS:
        fit = restarts(fit, pts, segs, deadline, max_iterations)
    return fit


def restarts(fit: GoldStandard, pts: Array, segs: Array, deadline: float | None,
             max_iterations: int) -> GoldStandard:
    """The best of ``fit`` and the fits restarted from leaving each correspondence out.

    With few correspondences (7 points give 42 residuals for 39 parameters) the objective has
    other minima near the one the algebraic start leads to (Julià's scene, N = 7: about one
    trial in a hundred ends 40% above the optimum). Leaving one correspondence out and fitting
    the rest from the first answer moves the cameras to where the others alone pull them; the
    fit of all correspondences from there reaches the other basins. Each restart costs two
    short fits (at most ``RESTART_ITERATIONS`` each), and the best one, when it is better, is
continued to convergence; only problems below ``RESTART_BELOW`` equations take them."""
    best = fit
    total = fit.iterations
    for i in range(len(pts) + len(segs)):
        keep_p = np.arange(len(pts)) != i
        keep_s = np.arange(len(segs)) != i - len(pts)
        try:
            sub = _gold_standard(fit.cameras, pts[keep_p], segs[keep_s], deadline,
                                 RESTART_ITERATIONS)
            again = _gold_standard(sub.cameras, pts, segs, deadline, RESTART_ITERATIONS)
        except DegenerateConfigurationError:
            continue                 # that subset is degenerate: no restart from it
        total += sub.iterations + again.iterations
        if again.rms < best.rms * (1 - RESTART_GAIN):
            best = again
    if best is not fit and not best.converged:
        best = _gold_standard(best.cameras, pts, segs, deadline, max_iterations)
        total += best.iterations
    return GoldStandard(best.cameras, best.points3d, best.lines3d, best.rms, fit.start_rms,
                        best.point_residuals, best.segment_residuals, total, best.converged)


def _gold_standard(P0: Array, pts: Array, segs: Array, deadline: float | None,
                   max_iterations: int, nz: Normalisation | None = None) -> GoldStandard:
    """The fit from validated cameras (3, 3, 4), points (N, 3, 2) and segments (M, 3, 4)."""
    if nz is None:
        nz = normalisation(points=pts if len(pts) else None,
                           segments=segs if len(segs) else None)
    Pn = _canonical_frame(np.einsum("vij,vjk->vik", nz.H, P0))
    d = _Data(x=np.ascontiguousarray(nz.points(pts).transpose(1, 2, 0)),
              e=(_m.segment_points(np.ascontiguousarray(nz.segments(segs).transpose(1, 2, 0)))
                 if len(segs) else np.zeros((3, 2, 3, 0))),
              wv=(1.0 / nz.scale)[:, None])
    lanes = Pn[..., None]
    X0 = _m.dlt_lanes(lanes, d.x) if len(pts) else np.zeros((4, 0))
    if len(segs):
        U0, w0 = _pl.orthonormal(_m.fit_lines_lanes(lanes, d.e, d.wv, _m.MAX_ITERATIONS)[0])
    else:
        U0, w0 = np.zeros((3, 3, 0)), np.zeros((2, 0))
    s = _State(Pn, X0, U0, w0)
    count = 3 * len(pts) + 6 * len(segs)
    if len(pts):
        # the DLT points refined by one Gauss-Newton step of their own, the cameras fixed
        s = _State(Pn, _pl.unit_lanes(X0 + _structure_step(Pn, X0, d, MU_START)), U0, w0)
    b = _blocks(s, d)
    f_start = b.f
    mu = -1.0
    nu = 2.0
    converged = False
    iterations = 0
    floor = count * FLOOR_RMS * FLOOR_RMS
    previous = math.inf              # the relative decrease of the step taken just before
    while iterations < max_iterations:
        if b.f <= floor:
            converged = True
            break
        if deadline is not None and time.monotonic() > deadline:
            raise DeadlineExceeded("the gold-standard fit ran past the deadline")
        if mu < 0:
            mu = MU_START
        if mu > MU_MAX:
            break
        iterations += 1
        dc, dxs, pred = _step(b, s, mu)
        if not math.isfinite(pred):
            raise DegenerateConfigurationError(
                "the gold-standard fit met a degenerate configuration (its normal equations "
                "are singular)", field="points")
        if pred <= REL_TOL * b.f and mu <= 1.0:
            converged = True
            break
        # the trial's residuals; its normal equations only if a step starts from it
        trial = _moved(s, dc, dxs, d)
        tb = _blocks(trial, d)
        if tb.f < b.f:
            decrease = b.f - tb.f
            rho = decrease / pred if pred > 0 else 0.0
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            s, b = trial, tb
            relative = decrease / (b.f + decrease)
            # the extrapolation only for Gauss-Newton's steps (mu small): a damped step's
            # small decrease says nothing of the steps to come
            q = relative / previous if previous < math.inf and mu <= GN_MU else 1.0
            if relative <= REL_TOL or (q < 1.0 and relative * q <= REL_TOL * (1.0 - q)):
                converged = True
                break
            previous = relative
        else:
            mu *= nu
            nu *= 2.0
            previous = math.inf
    cams, X, L = _to_pixels(nz, s)
    rp = b.points.r if b.points is not None else np.zeros((3, 2, 0))
    rl = b.lines.r if b.lines is not None else np.zeros((3, 2, 0))
    return GoldStandard(
        cameras=cams, points3d=X, lines3d=L,
        rms=math.sqrt(b.f / count), start_rms=math.sqrt(f_start / count),
        point_residuals=np.sqrt(np.einsum("vkn,vkn->n", rp, rp) / 3.0),
        segment_residuals=np.sqrt(np.einsum("vkm,vkm->m", rl, rl) / 6.0),
        iterations=iterations, converged=converged)
