"""The distance to the trifocal manifold by a per-tensor scipy.optimize.least_squares loop.

The baseline of issue 5.2: the core's distance is ``min over unit a, b of sum_n |Q_a T[n]
Q_b|^2`` with ``Q_x = I - x x^T`` (app/geometry/manifold/). Here the same 27 residuals are
minimised per tensor by ``scipy.optimize.least_squares``, parametrised by unnormalised a, b
(6 parameters, ``Q_x = I - x x^T / |x|^2``), from the core's own starting points: the
decomposition's epipoles (``epipoles_from_tensor``), and, when that run ends farther than the
core's restart threshold, the core's two further pairs (``manifold.grid.grid_directions``), keeping
the best; a tensor farther than the core's EARLY_RESTART at the decomposition's epipoles runs
from the two further pairs alone, as ``nearest_trifocal`` does. Starting points are computed
outside the timed loop.

Two variants are timed: ``lm_fd`` (method="lm", finite-difference Jacobian: what a user
writes first) and ``lm_jac`` (method="lm" with the analytic Jacobian: the strongest form of
the baseline). Both are checked to give the core's distances; tensors where they differ by
more than 1e-8 are counted and reported.

    .venv/bin/python bench/scipy_baseline.py [--n 1000] [--scale-to 10000] [--quick]

Writes bench/results/scipy_baseline.json.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, machine, median, now, realistic_tensors, write_json  # noqa: E402

from app.geometry.decompose import epipoles_from_tensor  # noqa: E402
from app.geometry.manifold import (  # noqa: E402
    EARLY_RESTART,
    RESTART_ABOVE,
    nearest_trifocal,
    residual,
)
from app.geometry.manifold.grid import grid_directions  # noqa: E402

OUT = RESULTS / "scipy_baseline.json"
TOL = 1e-10
AGREE = 1e-8
_EYE = np.eye(3)


def residuals(x: np.ndarray, T: np.ndarray) -> np.ndarray:
    """vec(Q_a T[n] Q_b), 27 components, for unnormalised a = x[:3], b = x[3:]."""
    a, b = x[:3], x[3:]
    Qa = _EYE - np.outer(a, a) / (a @ a)
    Qb = _EYE - np.outer(b, b) / (b @ b)
    out: np.ndarray = (Qa @ T @ Qb).ravel()
    return out


def _dQ(x: np.ndarray) -> np.ndarray:
    """d Q_x / d x_i, (3, 3, 3) indexed [i] for Q_x = I - x x^T / s, s = x.x."""
    s = x @ x
    ex = _EYE[:, :, None] * x[None, None, :]          # [i] = e_i x^T
    out: np.ndarray = (2 * x[:, None, None] * np.outer(x, x) / s - ex - ex.transpose(0, 2, 1)) / s
    return out


def jacobian(x: np.ndarray, T: np.ndarray) -> np.ndarray:
    """d residuals / d x, (27, 6)."""
    a, b = x[:3], x[3:]
    Qa = _EYE - np.outer(a, a) / (a @ a)
    Qb = _EYE - np.outer(b, b) / (b @ b)
    ja = _dQ(a)[:, None] @ (T @ Qb)[None]     # (i, n, 3, 3)
    jb = (Qa @ T)[None] @ _dQ(b)[:, None]
    return np.concatenate([ja.reshape(3, 27), jb.reshape(3, 27)]).T


def _solve(T: np.ndarray, a0: np.ndarray, b0: np.ndarray, analytic: bool) -> tuple[float, int]:
    from scipy.optimize import least_squares

    r = least_squares(residuals, np.concatenate([a0, b0]), jac=jacobian if analytic else "2-point",
                      method="lm", ftol=TOL, xtol=TOL, gtol=TOL, args=(T,))
    return float(2 * r.cost), int(r.nfev)


def scipy_distances(T: np.ndarray, starts: dict[str, np.ndarray],
                    analytic: bool) -> tuple[np.ndarray, float, dict[str, Any]]:
    """Distances of each unit tensor by the per-tensor loop, and the loop's wall time."""
    n = T.shape[0]
    f = np.empty(n)
    restarted = 0
    nfev = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0, c0 = time.perf_counter(), time.process_time()
        for i in range(n):
            fi = np.inf
            if not starts["far"][i]:
                fi, ev = _solve(T[i], starts["a0"][i], starts["b0"][i], analytic)
                nfev += ev
            if fi > RESTART_ABOVE ** 2:
                restarted += 1
                for k in range(starts["ua"].shape[1]):
                    fk, ev = _solve(T[i], starts["ua"][i, k], starts["vb"][i, k], analytic)
                    nfev += ev
                    fi = min(fi, fk)
            f[i] = fi
        seconds = time.perf_counter() - t0
        cpu = time.process_time() - c0
    return np.sqrt(np.clip(f, 0.0, 1.0)), seconds, {"restarted": restarted,
                                                     "nfev_per_tensor": nfev / n,
                                                     "cpu_seconds_per_tensor": cpu / n}


def core_starts(T: np.ndarray) -> dict[str, np.ndarray]:
    a0, b0 = epipoles_from_tensor(T)
    # the grid's two directions b, each with the a that minimises the objective over a: the
    # top eigenvector of C = A - sum_n (T_n b)(T_n b)^T
    vb = grid_directions(T)
    w = np.einsum("knuv,ksv->ksnu", T, vb)
    C = np.einsum("knuv,knwv->kuw", T, T)[:, None] - np.einsum("ksnu,ksnw->ksuw", w, w)
    ua = np.linalg.eigh(C)[1][..., -1]
    R = residual(T, a0, b0)
    far = np.einsum("knuv,knuv->k", R, R) > EARLY_RESTART ** 2
    return {"a0": a0, "b0": b0, "ua": ua, "vb": vb, "far": far}


def run(n: int, scale_to: int, repeat: int, seed: int) -> dict[str, Any]:
    T = realistic_tensors(scale_to, seed=seed)
    sub = T[:n]
    starts = core_starts(sub)

    core_times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        proj = nearest_trifocal(sub)
        core_times.append(time.perf_counter() - t0)
    d_core = proj.distance
    big_times = []
    for _ in range(max(1, repeat // 2)):
        t0 = time.perf_counter()
        nearest_trifocal(T)
        big_times.append(time.perf_counter() - t0)

    variants: dict[str, Any] = {}
    for name, analytic in (("lm_jac", True), ("lm_fd", False)):
        d, seconds, info = scipy_distances(sub, starts, analytic)
        diff = d - d_core
        bad = np.abs(diff) > AGREE
        variants[name] = {
            "method": "lm", "jacobian": "analytic" if analytic else "2-point",
            "seconds": seconds, "seconds_per_tensor": seconds / n,
            "seconds_scaled": seconds / n * scale_to,
            **info,
            "max_abs_diff_vs_core": float(np.max(np.abs(diff))),
            "disagree_over_1e-8": int(bad.sum()),
            # where they disagree, who found the lower minimum
            "scipy_lower": int((diff < -AGREE).sum()),
            "core_lower": int((diff > AGREE).sum()),
            "worst_scipy_lower": float(-diff.min()) if diff.min() < -AGREE else 0.0,
        }
        print(f"scipy {name}: {seconds / n * 1e3:.3f} ms/tensor over {n}, restarted "
              f"{info['restarted']}, max |d - d_core| = {np.max(np.abs(diff)):.2e}, "
              f"{int(bad.sum())} over {AGREE:g} (scipy lower {int((diff < -AGREE).sum())})")
    core_n = median(core_times)
    core_big = median(big_times)
    print(f"core nearest_trifocal: {core_n / n * 1e6:.1f} us/tensor at N={n}, "
          f"{core_big / scale_to * 1e6:.1f} us/tensor at N={scale_to}")
    return {
        "n_measured": n, "scale_to": scale_to, "seed": seed,
        "tensors": "realistic_tensors: random cameras + 1e-6 noise, every 10th random",
        "tolerances": {"ftol": TOL, "xtol": TOL, "gtol": TOL},
        "restart_above": RESTART_ABOVE,
        "core_in_process": {"seconds_n": core_n, "seconds_scale_to": core_big,
                            "repeats": len(core_times)},
        "variants": variants,
        "near_fraction": float(np.mean(d_core < 1e-3)),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=1000, help="tensors timed in the scipy loop")
    ap.add_argument("--scale-to", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="n=200, repeat 1")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    if args.quick:
        args.n, args.repeat = min(args.n, 200), 1
    t0 = time.perf_counter()
    data = {"date": now(), "command": " ".join([".venv/bin/python", "bench/scipy_baseline.py",
                                                *(argv if argv is not None else sys.argv[1:])]),
            "machine": machine(), **run(args.n, args.scale_to, args.repeat, args.seed)}
    data["seconds_total"] = time.perf_counter() - t0
    write_json(args.out, data)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
