"""Lines in space as the optimiser moves them (``measures``, ``gold``), over lanes.

A 3D line is its Plücker vector L (6 numbers, the order of docs/conventions.md §1), or its
antisymmetric 4x4 matrix M with ``M_ij = L_ij`` (M = A B^T - B A^T for L the join of A, B).

*Parametrisation* (Bartoli & Sturm's orthonormal representation). L = (m, d) with the moment
m = (L23, -L13, L12) and the direction d = (L14, L24, L34) (for points (a, 1), (b, 1):
m = a x b, d = a - b); ``[m d] = U diag(w1, w2)`` up to scale with U in SO(3) and
(w1, w2) unit. The update ``U <- U R(theta)``, ``(w1, w2) <- R(phi) (w1, w2)`` has exactly
the 4 degrees of freedom of a line and no singular configuration. At theta = phi = 0:

    dm = w1 (theta_3 u2 - theta_2 u3) - w2 phi u1,    dd = w2 (theta_1 u3 - theta_3 u1) + w1 phi u2.

Rotations are applied by Cayley's formula (exactly orthogonal, no trigonometry); its first
order is the above.
"""

from __future__ import annotations

import numpy as np

from .._arrays import Array


def unit_lanes(v: Array) -> Array:
    """v (k, *lanes) divided by its norm over the first axis."""
    out: Array = v / np.sqrt(np.einsum("k...,k...->...", v, v))
    return out


def cross_lanes(a: Array, b: Array) -> Array:
    """The cross product of 3-vectors (3, *lanes)."""
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def plucker(U: Array, w: Array) -> Array:
    """The Plücker vector (6, *lanes), the order of docs/conventions.md §1, of the orthonormal
    representation U (3, 3, *lanes) (columns u1, u2, u3), w (2, *lanes): m = w1 u1, d = w2 u2."""
    m, d = w[0] * U[:, 0], w[1] * U[:, 1]
    return np.stack([m[2], -m[1], d[0], m[0], d[1], d[2]])


def line_matrix_lanes(L: Array) -> Array:
    """The antisymmetric M (4, 4, *lanes) with M_ij = L_ij of Plücker vectors L (6, *lanes)."""
    z = np.zeros_like(L[0])
    l01, l02, l03, l12, l13, l23 = L
    return np.stack([np.stack([z, l01, l02, l03]), np.stack([-l01, z, l12, l13]),
                     np.stack([-l02, -l12, z, l23]), np.stack([-l03, -l13, -l23, z])])


def plucker_tangent(U: Array, w: Array) -> Array:
    """dL/d(theta_1, theta_2, theta_3, phi) (6, 4, *lanes), the order of docs/conventions.md §1
    (module docstring)."""
    u1, u2, u3 = U[:, 0], U[:, 1], U[:, 2]
    w1, w2 = w
    z = np.zeros_like(u1)
    dm = np.stack([z, -w1 * u3, w1 * u2, -w2 * u1], axis=1)      # (3, 4, *lanes)
    dd = np.stack([w2 * u3, z, -w2 * u1, w1 * u2], axis=1)
    return np.stack([dm[2], -dm[1], dd[0], dm[0], dd[1], dd[2]])


def cayley(t: Array) -> Array:
    """The rotation (3, 3, *lanes) of Cayley's formula for t (3, *lanes): first order
    I + [t]_x, exactly orthogonal: I + 2 ([h]_x + [h]_x^2) / (1 + |h|^2), h = t / 2."""
    h = t * 0.5
    K = _skew(h)
    K2 = np.einsum("ij...,jk...->ik...", K, K)
    c = 2.0 / (1.0 + np.einsum("i...,i...->...", h, h))
    out: Array = np.eye(3).reshape((3, 3) + (1,) * (t.ndim - 1)) + c * (K + K2)
    return out


def _skew(v: Array) -> Array:
    z = np.zeros_like(v[0])
    return np.stack([np.stack([z, -v[2], v[1]]), np.stack([v[2], z, -v[0]]),
                     np.stack([-v[1], v[0], z])])


def rotate_line(U: Array, w: Array, step: Array) -> tuple[Array, Array]:
    """The orthonormal representation moved by step (4, *lanes) = (theta, phi)."""
    Un = np.einsum("ij...,jk...->ik...", U, cayley(step[:3]))
    t = step[3] * 0.5
    c, s = (1.0 - t * t) / (1.0 + t * t), 2.0 * t / (1.0 + t * t)
    wn = np.stack([c * w[0] - s * w[1], s * w[0] + c * w[1]])
    return Un, wn


def _perpendicular(u: Array) -> Array:
    """A unit vector (3, *lanes) orthogonal to each unit u (3, *lanes)."""
    axes = np.eye(3).reshape((3, 3) + (1,) * (u.ndim - 1))
    cand = np.stack([cross_lanes(u, np.broadcast_to(axes[i], u.shape)) for i in range(3)])
    n2 = np.einsum("ci...,ci...->c...", cand, cand)
    best = np.argmax(n2, axis=0)
    v = np.take_along_axis(cand, best[None, None], axis=0)[0]
    return unit_lanes(v)


def orthonormal(L: Array) -> tuple[Array, Array]:
    """The orthonormal representation (U (3, 3, *lanes), w (2, *lanes)) of lines L (6, *lanes):
    the QR factors of [m d], with any completion where m or d vanishes."""
    m = np.stack([L[3], -L[1], L[0]])
    d = np.stack([L[2], L[4], L[5]])
    nm, nd = np.sqrt(np.einsum("i...,i...->...", m, m)), np.sqrt(np.einsum("i...,i...->...", d, d))
    big = np.where(nd >= nm, nd, nm)
    first = np.where(nd >= nm, d, m) / big                 # the longer of the two, unit
    other = np.where(nd >= nm, m, d)
    other = other - np.einsum("i...,i...->...", other, first) * first
    no = np.sqrt(np.einsum("i...,i...->...", other, other))
    second = np.where(no > 1e-12 * big, other / np.where(no > 0, no, 1.0), _perpendicular(first))
    u1 = np.where(nd >= nm, second, first)
    u2 = np.where(nd >= nm, first, second)
    # w1 u1 = m and w2 u2 = d (m, d orthogonal for a line): signs kept positive
    w = unit_lanes(np.stack([np.einsum("i...,i...->...", m, u1),
                             np.einsum("i...,i...->...", d, u2)]))
    U = np.stack([u1, u2, cross_lanes(u1, u2)], axis=1)
    return U, w
