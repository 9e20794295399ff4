"""The distance optimiser's model in R^6, as its batched loop assembled it before it moved to
the tangent space: an independent reference for the derivatives and the steps of
app/geometry/manifold/.

For unit a, b and x = (a, b): ``S_n = [[0, T_n], [T_n^T, 0]]``, ``Z_n = S_n x``,
``c_n = a^T T_n b``, ``N = -blockdiag(A, B)``; half the gradient of f is
``g6 = N x + sum_n c_n Z_n``, half the Hessian ``N + sum_n (Z_n Z_n^T + c_n S_n)``, and the
Gauss-Newton matrix ``N + sum_n Z_n Z_n^T`` with its diagonal blocks negated; on S^2 x S^2
they act through the projector P plus ``diag(s_a I, s_b I)``, ``s = -x . g6`` per sphere.
"""

import numpy as np

BLOCKS = np.kron(np.eye(2), np.ones((3, 3)))                           # the a and b blocks
GAUSS_NEWTON = np.kron(np.array([[-1.0, 1.0], [1.0, -1.0]]), np.ones((3, 3)))


def moments(T):
    """NS (K, 4, 6, 6): NS[:, 0] = N and NS[:, 1 + n] = S_n."""
    NS = np.zeros((T.shape[0], 4, 6, 6))
    NS[:, 1:, :3, 3:] = T
    NS[:, 1:, 3:, :3] = T.swapaxes(-1, -2)
    NS[:, 0, :3, :3] = -np.einsum("knuv,knwv->kuw", T, T)
    NS[:, 0, 3:, 3:] = -np.einsum("knuv,knuw->kvw", T, T)
    return NS


def at(NS, x):
    """W (K, 4, 6) with W[:, 0] = N x and W[:, 1 + n] = Z_n, and cc (K, 4) = (1, c)."""
    W = (NS @ x[:, None, :, None])[..., 0]
    cc = (W[:, :, :3] @ x[:, :3, None])[..., 0]
    cc[:, 0] = 1.0
    return W, cc


def residual_at(T, x, W, cc):
    """``Q_a T_n Q_b = T_n - a (T_n^T a - c_n b)^T - (T_n b) b^T`` from W and cc."""
    a, b = x[:, None, :3], x[:, None, 3:]
    return (T - a[..., :, None] * (W[:, 1:, None, 3:] - cc[:, 1:, None, None] * b[..., None, :])
            - W[:, 1:, :3, None] * b[..., None, :])


def tangent_model(T, x, kind):
    """Half the gradient g6 in R^6, the tangent gradient P g6, the matrix M of the step
    (``"newton"`` or ``"gauss-newton"``, without the s terms) and s6 = (s_a, s_a, s_a, s_b,
    s_b, s_b)."""
    NS = moments(T)
    W, cc = at(NS, x)
    g6 = (cc[:, None, :] @ W)[:, 0]
    Z = W[:, 1:]
    ZZ = Z.swapaxes(1, 2) @ Z
    if kind == "newton":
        k = NS.shape[0]
        M = (cc[:, None, :] @ NS.reshape(k, 4, 36)).reshape(k, 6, 6) + ZZ
    else:
        M = (NS[:, 0] + ZZ) * GAUSS_NEWTON
    s6 = -(g6 * x) @ BLOCKS
    P = np.eye(6) - x[:, :, None] * x[:, None, :] * BLOCKS
    return g6, (P @ g6[..., None])[..., 0], M, s6


def step_system(x, M, s6, damp):
    """The 6x6 system of a step, ``P (M + diag(s6 + damp)) P + XX`` (K, 6, 6)."""
    XX = x[:, :, None] * x[:, None, :] * BLOCKS
    P = np.eye(6) - XX
    D = np.eye(6) * (s6 + np.reshape(damp, (-1, 1)))[:, None, :]
    return P @ (M + D) @ P + XX


def run_lm(T, a, b, max_iter=100):
    """The optimiser's loop over (a, b) (manifold.lm.levenberg_marquardt) for tensors T
    (K, 3, 3, 3) from unit a, b (K, 3), on array lanes: a, b, f = |R|^2, converged and
    iterations at its ends."""
    from app.geometry.manifold import lm
    from app.geometry.manifold import objective as ob

    ten = ob.tensor_lanes(np.ascontiguousarray(T))
    x = tuple(np.concatenate([a, b], axis=1).T.copy())
    pt = ob.point(ten, x)
    x, conv, its = lm.levenberg_marquardt(ten, x, pt, lm.objective(ten, x, pt), max_iter, None)
    f = ob.squares(ob.residual_lanes(ten, x, ob.point(ten, x)))
    X = np.stack(x).T
    return X[:, :3], X[:, 3:], f, conv, its


def grid_starts(T):
    """The grid's two directions b (K, 2, 3) of tensors T (K, 3, 3, 3) and, for each, the a
    that minimises the objective over a (the top eigenvector of C = A - sum_n (T_n b)(T_n b)^T,
    by LAPACK): (a, b), (K, 2, 3) each."""
    from app.geometry.manifold import grid

    b = grid.grid_directions(T)
    w = np.einsum("knuv,ksv->ksnu", T, b)
    C = np.einsum("knuv,knwv->kuw", T, T)[:, None] - np.einsum("ksnu,ksnw->ksuw", w, w)
    return np.linalg.eigh(C)[1][..., -1], b


def run_direction(T, b, max_iter=100):
    """Newton in b alone (manifold.direction.direction_newton) for tensors T (K, 3, 3, 3) from
    unit b (K, 3), on array lanes: a, b, f = |R|^2, converged and iterations at its ends."""
    from app.geometry.manifold import direction
    from app.geometry.manifold import objective as ob

    ten = ob.tensor_lanes(np.ascontiguousarray(T))
    x, conv, its = direction.direction_newton(ten, tuple(b.T.copy()), max_iter, None)
    f = ob.squares(ob.residual_lanes(ten, x, ob.point(ten, x)))
    X = np.stack(x).T
    return X[:, :3], X[:, 3:], f, conv, its


def fibonacci_hemisphere(count):
    """count unit vectors (count, 3) of a Fibonacci lattice on the half sphere z > 0: z_i =
    (i + 1/2) / count, longitude i times the golden angle pi (3 - sqrt 5)."""
    i = np.arange(count) + 0.5
    z = i / count
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def pixel_cameras(rng, count):
    """count triples of cameras K [R | t] (count, 3, 3, 4) in pixel coordinates: focal length
    800, principal point (320, 240), the first camera at the origin, the others turned by
    about 0.1 radian and moved by about 1 (the tensors' entries span 1e-12 to 1)."""
    K = np.array([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]])
    P = np.zeros((count, 3, 3, 4))
    P[:, 0, :, :3] = K
    for view in (1, 2):
        w = 0.1 * rng.normal(size=(count, 3))
        theta = np.linalg.norm(w, axis=1)[:, None, None]
        W = np.zeros((count, 3, 3))
        W[:, 0, 1], W[:, 0, 2], W[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
        W -= W.swapaxes(1, 2)
        W /= theta
        R = np.eye(3) + np.sin(theta) * W + (1 - np.cos(theta)) * (W @ W)     # Rodrigues
        P[:, view, :, :3] = K @ R
        P[:, view, :, 3] = (K @ rng.normal(size=(count, 3, 1)))[..., 0]
    return P
