"""Distance to the manifold of trifocal tensors, and the nearest trifocal tensor.

Every tensor of the form ``T[n] = X[:, n] b^T - a Y[:, n]^T`` is trifocal (Definition 1, with
the sign of docs/conventions.md §1), so for fixed epipoles (a, b) = (e21, e31) the trifocal
tensors form a linear space whose orthogonal complement is ``{N : a^T N[n] = 0, N[n] b = 0}``.
The least-squares residual of a unit tensor against that space is therefore
``R[n] = Q_a T[n] Q_b`` with ``Q_x = I - x x^T``, and

    distance(T)^2 = min over unit a, b of  sum_n |Q_a T[n] Q_b|^2,

a nonlinear least-squares problem in the four degrees of freedom of the epipoles, the other 14
of the 18-dimensional manifold (X, Y up to gauge, and scale) being eliminated exactly (variable
projection). It is solved by a damped Newton method on the two spheres, batched over tensors,
from the decomposition's epipoles. Tensors far from the manifold start again from two
directions b of a search over a grid, for each of which the least objective over a is known
in closed form (``grid.grid_directions``), so that they do not stop in a poor local
minimum; from there a damped Newton method in b alone minimises that closed form
(``direction.direction_newton``).

The package, by what each part is. Every per-item formula is written once, as straight-line
arithmetic on lanes (``lanes``: a Python float for one tensor, an array (K,) over the items of
a batch), so one tensor and a batch take the same steps:

- ``objective``: the tensor's lanes, the residual, f and its closed-form pieces (Z_n, c_n,
  A, B, the tangent bases), the retraction and the witness cameras;
- ``solve``: the 4x4 solves of a step in the tangent space;
- ``lm``: the damped Newton loop over (a, b) (its step rules in its docstring), which hands
  a batch's last few items on to floats;
- ``grid`` and ``direction``: the far tensors' starts and their Newton steps in b alone;
- ``driver``: ``nearest_trifocal``, which picks the starts, the kind of lane and the blocks,
  and keeps the best run.
"""

from .driver import EARLY_RESTART, MAX_ITERATIONS, RESTART_ABOVE, Projection, nearest_trifocal
from .objective import residual

__all__ = ["EARLY_RESTART", "MAX_ITERATIONS", "RESTART_ABOVE", "Projection", "nearest_trifocal",
           "residual"]
