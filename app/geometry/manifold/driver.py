"""nearest_trifocal: the starts, the runs and their restarts, for one tensor and for many."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._arrays import Array, some
from ..decompose import (
    NullLines,
    canonical_cameras,
    common_points_one,
    epipoles_from_null_lines,
    epipoles_from_tensor,
)
from .direction import _direction_newton
from .grid import _grid_directions
from .lm import _levenberg_marquardt
from .lm_one import _levenberg_marquardt_one
from .objective import Ends, _objective_at, _sum_squares

MAX_ITERATIONS = 100
# Tensors this close to the manifold converge from the decomposition's epipoles; farther ones
# are restarted from more points (a test compares with 30 random starts over all 24 camera
# parameters).
RESTART_ABOVE = 1e-3
# Tensors farther than this from the manifold at their starting epipoles (|residual| there)
# run from the grid's starts instead (nearest_trifocal).
EARLY_RESTART = 0.1
# nearest_trifocal runs the optimiser over blocks of at most this many tensors.
DISTANCE_BLOCK = 32768


@dataclass(frozen=True)
class Projection:
    distance: Array     # (...): |T - T*| for the unit tensor T: the sine of the angle
    nearest: Array      # (..., 3, 3, 3): T*, the nearest trifocal tensor at the scale of T
    cameras: Array | None   # (..., 3, 3, 4): canonical witness cameras of T* (or not asked)
    epipoles: tuple[Array, Array]  # (e21, e31) of T*
    converged: Array    # (...)
    iterations: Array   # (...)


def _best_of(runs: Ends, starts: int) -> Ends:
    """The ends of the best of each item's runs (``starts`` consecutive runs per item)."""
    f = runs[2]
    pick = np.arange(f.size // starts) * starts + np.argmin(f.reshape(-1, starts), axis=1)
    a, b, f, conv, its, R = (v[pick] for v in runs)
    return Ends(a, b, f, conv, its, R)


def _keep_better(ends: Ends, items: Array, other: Ends) -> None:
    """Replace the ends of the items by other's (one per item) where other's f is lower;
    the iterations add up."""
    a, b, f, conv, its, R = ends
    oa, ob, of, oc, oi, oR = other
    better = of < f[items]
    take = items[better]
    a[take], b[take], f[take] = oa[better], ob[better], of[better]
    conv[take], its[take] = oc[better], its[take] + oi[better]
    R[take] = oR[better]


def _from_grid(flat: Array, max_iter: int, deadline: float | None) -> Ends:
    """The best ends of the tensors flat (K, 3, 3, 3) from their two ``_grid_starts``."""
    vb = _grid_directions(flat)
    return _best_of(_direction_newton(np.repeat(flat, vb.shape[1], axis=0), vb.reshape(-1, 3),
                                      max_iter, deadline), vb.shape[1])


def _restart(flat: Array, ends: Ends, late: Array, max_iter: int,
             deadline: float | None) -> None:
    """Restart the items ``late`` of ``ends`` (a, b, f, conv, its, R of the tensors flat)
    from the grid's starts, keeping the best end of each."""
    if late.size:
        _keep_better(ends, late, _from_grid(flat[late], max_iter, deadline))


def _runs(flat: Array, a0: Array, b0: Array, max_iter: int, deadline: float | None,
          restart_above: float, far: Array) -> Ends:
    """The optimiser's ends for the tensors flat (K, 3, 3, 3) from the starts a0, b0, with
    the restarts of those left farther than restart_above; far (K,) marks tensors known to be
    farther than EARLY_RESTART from the manifold (their a0, b0 are not read)."""
    K = flat.shape[0]
    # a tensor this far from the manifold at its start runs from the grid's starts instead
    # (``_grid_starts``), by Newton in b alone (``_direction_newton``)
    early = far | (_objective_at(flat, a0, b0) > EARLY_RESTART ** 2)
    if not early.any():
        ends = _levenberg_marquardt(flat, a0, b0, max_iter, deadline)
    else:
        rest, away = np.flatnonzero(~early), np.flatnonzero(early)
        parts = [(away, _from_grid(flat[away], max_iter, deadline))]
        if rest.size:
            parts.append((rest, _levenberg_marquardt(flat[rest], a0[rest], b0[rest], max_iter,
                                                     deadline)))
        a, b, f, conv, its, R = (np.empty((K,) + v.shape[1:], dtype=v.dtype)
                                 for v in parts[0][1])
        ends = Ends(a, b, f, conv, its, R)
        for items, part in parts:
            for out, v in zip(ends, part, strict=True):
                out[items] = v
    late = np.flatnonzero(~early & (ends[2] > restart_above ** 2))
    _restart(flat, ends, late, max_iter, deadline)
    return ends


def nearest_trifocal(T: Array, *, max_iter: int = MAX_ITERATIONS,
                     deadline: float | None = None, nl: NullLines | None = None,
                     restart_above: float = RESTART_ABOVE, witnesses: bool = True
                     ) -> Projection:
    """The trifocal tensor nearest to each unit tensor T (..., 3, 3, 3), with its distance.

    ``distance = min |T - T*|_F`` over trifocal T* of any scale and sign (T of unit norm), in
    [0, 1]. The optimiser starts from the decomposition's epipoles; a tensor left farther than
    ``restart_above`` from the manifold is restarted from the two starts of ``_grid_starts``
    (by ``_direction_newton``) and the best end kept, and one farther than EARLY_RESTART at
    its start runs from those two alone. Without ``witnesses`` the
    cameras are not computed (None). Raises DeadlineExceeded when ``time.monotonic()``
    passes ``deadline``.
    """
    batch = T.shape[:-3]
    flat = T.reshape((-1, 3, 3, 3))
    start = (common_points_one(nl) if flat.shape[0] == 1 and nl is not None
             and not some(nl.rank_one) else None)
    # tensors whose slices are farther from rank 2 than EARLY_RESTART are at least as far from
    # the manifold: they run from the grid's starts without the epipoles
    far = np.zeros(flat.shape[0], dtype=bool)
    if start is None and nl is None:
        e21, e31 = epipoles_from_tensor(flat)
    elif start is None and nl is not None:
        if flat.shape[0] > 1:
            items, bound = nl.off_rank_two()
            far[items[bound > EARLY_RESTART ** 2]] = True
        e21, e31 = epipoles_from_null_lines(T, nl, np.flatnonzero(far))
    if flat.shape[0] == 1:
        x0 = start if start is not None else e21.reshape(3).tolist() + e31.reshape(3).tolist()
        x1, f1, c1, i1, R1, cams_one = _levenberg_marquardt_one(
            flat[0], x0, max_iter, deadline, far_above=EARLY_RESTART ** 2)
        if f1 > EARLY_RESTART ** 2:         # far at its start: from the grid's starts alone
            a, b, f, conv, its, R = _from_grid(flat, max_iter, deadline)
        elif f1 <= restart_above ** 2:
            R1a = np.array(R1).reshape(3, 3, 3)
            shape = batch + (3,)
            return Projection(distance=np.array(math.sqrt(min(f1, 1.0))).reshape(batch),
                              nearest=(flat[0] - R1a).reshape(T.shape),
                              cameras=(np.array(cams_one).reshape(batch + (3, 3, 4))
                                       if witnesses else None),
                              epipoles=(np.array(x1[:3]).reshape(shape),
                                        np.array(x1[3:]).reshape(shape)),
                              converged=np.array(c1).reshape(batch),
                              iterations=np.array(i1, dtype=np.int64).reshape(batch))
        else:
            # far: the restarts below compare their f with this one, both summed by einsum
            a, b, R = np.array([x1[:3]]), np.array([x1[3:]]), np.array(R1).reshape(1, 3, 3, 3)
            f, conv, its = _sum_squares(R), np.array([c1]), np.array([i1], dtype=np.int64)
            _restart(flat, Ends(a, b, f, conv, its, R), np.array([0]), max_iter, deadline)
    else:
        a0, b0 = e21.reshape(-1, 3), e31.reshape(-1, 3)
        K = flat.shape[0]
        # in blocks of at most DISTANCE_BLOCK: the loop's arrays over 100,000 tensors and their
        # restarts no longer fit in any cache (0.63-0.84x the time over 65,000-100,000)
        parts = max(1, -(-K // DISTANCE_BLOCK))
        cuts = [K * i // parts for i in range(parts + 1)]
        blocks = [_runs(flat[i:j], a0[i:j], b0[i:j], max_iter, deadline, restart_above,
                        far[i:j]) for i, j in zip(cuts[:-1], cuts[1:], strict=True)]
        a, b, f, conv, its, R = (blocks[0][v] if parts == 1
                                 else np.concatenate([e[v] for e in blocks]) for v in range(6))
    dist = np.sqrt(np.minimum(f, 1.0))
    nearest = flat - R
    cameras = canonical_cameras(nearest, a, b).reshape(batch + (3, 3, 4)) if witnesses else None
    return Projection(distance=dist.reshape(batch), nearest=nearest.reshape(batch + (3, 3, 3)),
                      cameras=cameras,
                      epipoles=(a.reshape(batch + (3,)), b.reshape(batch + (3,))),
                      converged=conv.reshape(batch), iterations=its.reshape(batch))
