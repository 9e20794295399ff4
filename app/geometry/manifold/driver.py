"""nearest_trifocal: the starts, the runs and their restarts, for one tensor and for many."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .._arrays import Array, some
from ..decompose import (
    NullLines,
    common_points_one,
    epipoles_from_null_lines,
    epipoles_from_tensor,
)
from . import lanes as ln
from .direction import direction_newton
from .grid import grid_directions
from .lm import levenberg_marquardt, objective
from .objective import (
    Lanes,
    Tensor,
    cameras_lanes,
    closed_form,
    point,
    residual_lanes,
    squares,
    tensor_lanes,
)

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
    nearest: Array | None   # (..., 3, 3, 3): T*, the nearest trifocal tensor at the scale of
                            # T (or not asked)
    cameras: Array | None   # (..., 3, 3, 4): canonical witness cameras of T* (or not asked)
    epipoles: tuple[Array, Array] | None  # (e21, e31) of T* (asked with the nearest tensor)
    converged: Array    # (...)
    iterations: Array   # (...)


class _Ends(NamedTuple):
    """Where the runs of tensors ended, lanes all: x, converged, iterations, and at x the
    point pt, the residual R (27 lanes) and f = |R|^2."""

    x: Lanes
    conv: Any
    its: Any
    pt: Lanes
    R: Lanes
    f: Any


def _at(ten: Tensor, x: Lanes, conv: Any, its: Any) -> _Ends:
    pt = point(ten, x)
    R = residual_lanes(ten, x, pt)
    return _Ends(x, conv, its, pt, R, squares(R))


def _part(keep: Any, ten: Tensor, x: Lanes, pt: Lanes) -> tuple[Tensor, Lanes, Lanes]:
    """The items where keep (K,) holds of the tensors ten at x and its point pt (arrays)."""
    v = ln.take(keep, ten.t + ten.A + ten.B + (ten.T2,) + x + pt)
    return Tensor(v[:27], v[27:33], v[33:39], v[39]), v[40:46], v[46:]


def _grid_runs(T: Array, one: bool, max_iter: int, deadline: float | None
               ) -> tuple[Lanes, Any, Any]:
    """x, converged and iterations (lanes, floats if one) of the tensors T (K, 3, 3, 3) from
    the two directions of ``grid_directions`` each, by ``direction_newton``: the better end of
    the two (by f = |R|^2)."""
    vb = grid_directions(T)                                   # (K, 2, 3)
    ten = tensor_lanes(np.repeat(T, 2, axis=0))
    x, conv, its = direction_newton(ten, tuple(vb.reshape(-1, 3).T.copy()), max_iter, deadline)
    f = _at(ten, x, conv, its).f
    pick = np.arange(T.shape[0]) * 2 + np.argmin(f.reshape(-1, 2), axis=1)
    if one:
        j = int(pick[0])
        return tuple(v.item(j) for v in x), bool(conv[j]), int(its[j])
    return tuple(v[pick] for v in x), conv[pick], its[pick]


def _merge(m: Any, u: tuple[Any, ...], v: tuple[Any, ...]) -> tuple[Any, ...]:
    """Lanes of all items from u, those of the items where m (K,) holds, and v, the others'
    (arrays)."""
    out = np.empty((len(u), m.size), dtype=np.result_type(*u, *v))
    out[:, m], out[:, ~m] = np.stack(u), np.stack(v)
    return tuple(out)


def _runs(T: Array, x0: Lanes, max_iter: int, deadline: float | None, restart_above: float,
          far: Any) -> _Ends:
    """The optimiser's ends for the tensors T (K, 3, 3, 3), or one tensor (3, 3, 3) on
    floats, from the starts x0 (6 lanes), with the restarts of those left farther than
    restart_above; far marks tensors known to be farther than EARLY_RESTART from the manifold
    (their x0 is not read)."""
    ten = tensor_lanes(T)
    one = T.ndim == 3
    flat = T.reshape(-1, 3, 3, 3)
    K = flat.shape[0]
    pt0 = point(ten, x0)
    # a tensor this far from the manifold at its start runs from the grid's starts instead
    # (``grid.grid_starts``), by Newton in b alone (``direction_newton``)
    f0 = closed_form(ten, pt0)
    early = far | (f0 > EARLY_RESTART ** 2)
    n_early = ln.count(early)
    if n_early == K:
        x, conv, its = _grid_runs(flat, one, max_iter, deadline)
    elif n_early == 0:
        x, conv, its = levenberg_marquardt(ten, x0, pt0, objective(ten, x0, pt0, f0), max_iter,
                                           deadline)
    else:
        part, xr, pr = _part(~early, ten, x0, pt0)
        lm = levenberg_marquardt(part, xr, pr, objective(part, xr, pr), max_iter, deadline)
        grid = _grid_runs(flat[early], one, max_iter, deadline)
        x = _merge(early, grid[0], lm[0])
        conv, its = _merge(early, grid[1:], lm[1:])
        conv = conv.astype(bool)
    ends = _at(ten, x, conv, its)
    restart = ln.negate(early) & (ends.f > restart_above ** 2)
    if ln.count(restart):
        # restarted from the grid's starts: the best end of each kept, the iterations added
        late = np.flatnonzero(restart)
        xg, cg, ig = _grid_runs(flat[late], one, max_iter, deadline)
        if one:
            other = _at(ten, xg, cg, its + ig)
            return other if other.f < ends.f else ends
        better = _at(_part(restart, ten, x0, pt0)[0], xg, cg, ig).f < ends.f[late]
        if better.any():
            take = late[better]
            X = np.stack(x)
            X[:, take] = np.stack(xg)[:, better]
            conv, its = conv.copy(), its.copy()
            conv[take], its[take] = cg[better], its[take] + ig[better]
            ends = _at(ten, tuple(X), conv, its)
    return ends


def nearest_trifocal(T: Array, *, max_iter: int = MAX_ITERATIONS,
                     deadline: float | None = None, nl: NullLines | None = None,
                     restart_above: float = RESTART_ABOVE, witnesses: bool = True,
                     nearest: bool = True) -> Projection:
    """The trifocal tensor nearest to each unit tensor T (..., 3, 3, 3), with its distance.

    ``distance = min |T - T*|_F`` over trifocal T* of any scale and sign (T of unit norm), in
    [0, 1]. The optimiser starts from the decomposition's epipoles; a tensor left farther than
    ``restart_above`` from the manifold is restarted from the two starts of ``grid_starts``
    (by ``direction_newton``) and the best end kept, and one farther than EARLY_RESTART at
    its start runs from those two alone. One tensor runs on Python floats, many on arrays, by
    the same code (``lm``). Without ``witnesses`` the cameras are not computed (None), and
    without ``nearest`` neither the nearest tensor nor its epipoles (None: check/batch reports
    the distance alone, and at 10,000 tensors writing them out took 1.5-2 ms, some 4% of the
    distance). Raises DeadlineExceeded when ``time.monotonic()`` passes ``deadline``.
    """
    batch = T.shape[:-3]
    flat = T.reshape((-1, 3, 3, 3))
    K = flat.shape[0]
    start = (common_points_one(nl) if K == 1 and nl is not None
             and not some(nl.rank_one) else None)
    # tensors whose slices are farther from rank 2 than EARLY_RESTART are at least as far from
    # the manifold: they run from the grid's starts without the epipoles (read only without
    # the start, which only one tensor has)
    far = np.zeros(K, dtype=bool) if start is None else None
    if far is not None and nl is None:
        e21, e31 = epipoles_from_tensor(flat)
    elif far is not None and nl is not None:
        if K > 1:
            items, bound = nl.off_rank_two()
            far[items[bound > EARLY_RESTART ** 2]] = True
        e21, e31 = epipoles_from_null_lines(T, nl, np.flatnonzero(far))
    # every output of every item, one row per lane (floats or arrays alike), filled block by
    # block: the blocks' lanes are freed as they are written, each into a contiguous row
    def rows(e: _Ends) -> tuple[Any, ...]:
        return ((ln.sqrt(ln.minimum(e.f, 1.0)), e.conv, e.its) + (e.x + e.R if nearest else ())
                + (cameras_lanes(e.x, e.pt) if witnesses else ()))

    cam = 36 if nearest else 3           # the first row of the cameras
    count = cam + 36 * witnesses

    if K == 1:           # one tensor: lanes of Python floats
        x0: Lanes = tuple(start if start is not None
                          else e21.reshape(3).tolist() + e31.reshape(3).tolist())
        e1 = _runs(flat[0], x0, max_iter, deadline, restart_above, False)
        # (np.fromiter: 1.2 us against np.array's 1.8 for these 72 floats)
        v = np.fromiter(rows(e1), float, count)
        if not batch:        # a request's tensor: its outputs are views of v (no copies)
            return Projection(distance=v[0].reshape(()),
                              nearest=T - v[9:36].reshape(T.shape) if nearest else None,
                              cameras=v[cam:].reshape(3, 3, 4) if witnesses else None,
                              epipoles=(v[3:6], v[6:9]) if nearest else None,
                              converged=np.array(e1.conv), iterations=np.array(e1.its))
        M = v[:, None]
    else:
        assert far is not None                # (a start only for one tensor)
        x0 = tuple(np.concatenate([e21.reshape(-1, 3), e31.reshape(-1, 3)], axis=1).T)
        M = np.empty((count, K))
        # in blocks of at most DISTANCE_BLOCK: the lanes of 100,000 tensors at once took 2.6x
        # the peak memory (+325 MB against +127) and no less time; blocks of the core's CHUNK
        # (4,096) took 1.2x the time (5.3-5.7 us per realistic tensor against 4.3-4.7)
        parts = max(1, -(-K // DISTANCE_BLOCK))
        cuts = [K * i // parts for i in range(parts + 1)]
        for i, j in zip(cuts[:-1], cuts[1:], strict=True):
            e = _runs(flat[i:j], tuple(v[i:j] for v in x0), max_iter, deadline, restart_above,
                      far[i:j])
            for r, v in enumerate(rows(e)):
                M[r, i:j] = v
            del e
    # the rows are contiguous; the items' vectors C-contiguous copies (orjson writes only
    # those itself; for one tensor they are already)
    c = np.ascontiguousarray
    return Projection(distance=M[0].reshape(batch),
                      nearest=T - M[9:36].T.reshape(batch + (3, 3, 3)) if nearest else None,
                      cameras=c(M[cam:].T).reshape(batch + (3, 3, 4)) if witnesses else None,
                      epipoles=(c(M[3:6].T).reshape(batch + (3,)),
                                c(M[6:9].T).reshape(batch + (3,))) if nearest else None,
                      converged=M[1].astype(bool).reshape(batch),
                      iterations=M[2].astype(np.int64).reshape(batch))
