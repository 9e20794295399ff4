"""Distance to the manifold of trifocal tensors, and the nearest trifocal tensor.

Every tensor of the form ``T[n] = X[:, n] b^T - a Y[:, n]^T`` is trifocal (Definition 1, SPEC
sign), so for fixed epipoles (a, b) = (e21, e31) the trifocal tensors form a linear space whose
orthogonal complement is ``{N : a^T N[n] = 0, N[n] b = 0}``. The least-squares residual of a
unit tensor against that space is therefore ``R[n] = Q_a T[n] Q_b`` with ``Q_x = I - x x^T``,
and

    distance(T)^2 = min over unit a, b of  sum_n |Q_a T[n] Q_b|^2,

a nonlinear least-squares problem in the four degrees of freedom of the epipoles, the other 14
of the 18-dimensional manifold (X, Y up to gauge, and scale) being eliminated exactly (variable
projection). It is solved by a damped Newton method on the two spheres, batched over tensors,
from the decomposition's epipoles. Tensors far from the manifold start again from two
directions b of a search over a grid, for each of which the least objective over a is known
in closed form (``_grid_starts``), so that they do not stop in a poor local minimum; from
there a damped Newton method in b alone minimises that closed form (``_direction_newton``).

The derivatives come in closed form from 3x3 quantities. For unit a, b,
``f = |T|^2 - a^T A a - b^T B b + sum_n c_n^2`` with ``A = sum_n T_n T_n^T``,
``B = sum_n T_n^T T_n`` and ``c_n = a^T T_n b = x^T S_n x / 2``, where x = (a, b) and
``S_n = [[0, T_n], [T_n^T, 0]]``, whose gradient is ``Z_n = S_n x = (T_n b, T_n^T a)``. With
``N = -blockdiag(A, B)``, half the gradient in R^6 is ``g = N x + sum_n c_n Z_n`` and half the
Hessian ``N + sum_n (Z_n Z_n^T + c_n S_n)``; the Gauss-Newton matrix (J^T J of the residual) is
``N + sum_n Z_n Z_n^T`` with the signs of its diagonal blocks flipped. On S^2 x S^2 both act
on the tangent space through the projector P, plus ``diag(s_a I, s_b I)`` with
``s = -x . g`` per sphere. The objective itself is always evaluated from R, which keeps its
relative accuracy when f is tiny.

Far from a minimum the steps are Levenberg-Marquardt (Gauss-Newton, as the optimiser always
was, so that it settles in the same minima); once a step is shorter than ``SWITCH`` (or from
the start when ``f <= NEAR``, a distance below 1e-3) they are Newton steps, which converge
quadratically. A Newton step too short for the cubic remainder of the model to undo
its predicted decrease is taken without evaluating f, and so is the last step, whose
predicted decrease is negligible: from the decomposition's epipoles a tensor with noise 1e-6
takes two iterations.
"""

from .driver import EARLY_RESTART, MAX_ITERATIONS, RESTART_ABOVE, Projection, nearest_trifocal
from .objective import residual

__all__ = ["EARLY_RESTART", "MAX_ITERATIONS", "RESTART_ABOVE", "Projection", "nearest_trifocal",
           "residual"]
