"""The grid of directions b whose least objective over a gives a far tensor its starts."""

from __future__ import annotations

import math

import numpy as np

from .._arrays import CHUNK, Array
from .._sym3 import ENTRIES, largest_eigenvalue


def _hemisphere(count: int) -> Array:
    """count unit vectors (count, 3) spread evenly over the half sphere z > 0 (a Fibonacci
    lattice: equal areas, no clusters), which is every direction up to sign."""
    i = np.arange(count) + 0.5
    z = i / count
    phi = i * (math.pi * (3.0 - math.sqrt(5.0)))
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


# The further starts of a far tensor come from the distance minimised over a for each b of a
# grid (``grid_directions``): GRID_POINTS directions, and a second start at least
# acos(GRID_APART) = 26 degrees from the first (on 2,000 random tensors against a reference
# from 3,000 directions and 8 runs each: 2 poorer minima with these, 9 with the three pairs of
# singular vectors of the unfoldings used before, and a run takes 9 iterations against 16).
GRID_POINTS = 60
GRID_APART = 0.9
_GRID = _hemisphere(GRID_POINTS)
_GRID_CLOSE = np.abs(_GRID @ _GRID.T) >= GRID_APART      # (G, G): within 26 degrees
# The grid is ranked in float32: float32 leaves its values g = tr C - lambda_max(C) within
# some 1e-7 of float64's, and a coarse grid's values differ by far more than that (on 3,000
# random tensors: the same two starts for every one, in 9.8 ms against 17.5); where two are
# that close, either is as good a start for the Newton steps, which run in float64
_GRID32 = _GRID.astype(np.float32)
# The grid is ranked CHUNK tensors at a time, the core's one block size (G x 15 float32 per
# tensor, about 3.6 MB a block). A block of its own of 1,024 tensors had been 1.5-1.9x faster
# on an Intel host; on this AMD EPYC one (512 KB of L2), in turns, CHUNK took 0.97-1.03x its
# time at 20-8,192 random tensors and 1.14x at 30,000 (2.05 against 1.81 us a tensor, about 2%
# of a far tensor's distance of 12 us): not worth a threshold of its own (issue 30).


def grid_directions(T: Array) -> Array:
    """Two starting directions b (K, 2, 3) for each tensor T (K, 3, 3, 3).

    For fixed unit b, ``sum_n |Q_a T_n Q_b|^2 = tr C - a^T C a`` with
    ``C = sum_n T_n Q_b T_n^T = A - sum_n (T_n b)(T_n b)^T``, least, tr C - lambda_max(C), at
    the top eigenvector of C: so the objective minimised over a is a function of b alone, on
    directions up to sign (``direction_newton`` minimises it, and finds its own a). It is
    evaluated on the grid ``_GRID``; the starts are its least direction, and the least one at
    least acos(GRID_APART) from it.
    """
    K = T.shape[0]
    G = _GRID.shape[0]
    pick = np.empty((2, K), dtype=np.int64)
    for lo in range(0, K, CHUNK):
        hi = min(K, lo + CHUNK)
        n = hi - lo
        X = np.ascontiguousarray(T[lo:hi].transpose(3, 1, 2, 0),
                                 dtype=np.float32).reshape(3, 9 * n)
        w = (_GRID32 @ X).reshape(G, 3, 3, n)        # w[g, n, u, k] = (T_n b_g)[u]
        A = np.einsum("vnuk,vnwk->uwk", X.reshape(3, 3, 3, n), X.reshape(3, 3, 3, n))
        # the entries c00, c11, c22, c01, c02, c12 of C at each grid direction, (G, n) each
        entries = [A[u, v] - np.einsum("gnk,gnk->gk", w[:, :, u], w[:, :, v])
                   for u, v in ENTRIES]
        g = entries[0] + entries[1] + entries[2] - largest_eigenvalue(entries)   # (G, n)
        first = np.argmin(g, axis=0)
        second = np.argmin(np.where(_GRID_CLOSE[first].T, np.inf, g), axis=0)
        pick[0, lo:hi], pick[1, lo:hi] = first, second
    return np.ascontiguousarray(_GRID[pick].swapaxes(0, 1))
