"""The C floor of bench/native computes what the numpy core computes.

A benchmark against a floor means something only if the floor does the same work: the same
tensor (eq. 22 of docs/conventions.md) and the same 42 residuals (docs/conventions.md §2, on
T / ||T||_F, in the core's order).
The program is built with the command the benchmark uses, into a temporary directory.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from app.geometry.constraints import FAMILIES, FAMILY_SIZES, constraint_residuals
from app.geometry.trifocal import tensor_from_cameras, validate_tensor

ROOT = Path(__file__).resolve().parents[2]
EPIPOLAR = slice(3, 5)  # the two epipolar residuals among the 42, in FAMILIES order
# Prop. 27's counterexample as corrected in docs/conventions.md (errata): not trifocal, epipolar
# residual 1.
COUNTEREXAMPLE = np.array([[[0, 0, 0], [1, 1, 0], [1, 0, 1]],
                           [[-1, -1, 0], [0, 0, 0], [0, 1, 0]],
                           [[1, 0, 1], [0, 1, 0], [0, 0, 0]]], float)


def _bench_module():
    path = ROOT / "bench" / "native_bench.py"
    spec = importlib.util.spec_from_file_location("native_bench", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def floor(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if shutil.which("cc") is None:
        pytest.skip("no C compiler (cc) on PATH")
    binary = tmp_path_factory.mktemp("native") / "trifocal_floor"
    subprocess.run(_bench_module().c_build_command(binary), check=True)
    return binary


def evaluate(floor: Path, cameras: np.ndarray | None = None,
             tensors: np.ndarray | None = None) -> list[dict[str, list[float]]]:
    """Run `trifocal_floor eval` on camera triples (N, 3, 3, 4) and/or tensors (N, 3, 3, 3)."""
    lines = []
    for kind, items in (("C", cameras), ("T", tensors)):
        for x in [] if items is None else items:
            lines.append(kind + " " + " ".join(f"{v:.17g}" for v in np.ravel(x)))
    out = subprocess.run([str(floor), "eval"], input="\n".join(lines), capture_output=True,
                         text=True, check=True).stdout
    return [json.loads(line) for line in out.splitlines()]


def core_residuals(T: np.ndarray) -> np.ndarray:
    """The core's 42 residuals (absolute values, families in FAMILIES order), (N, 42)."""
    r = constraint_residuals(validate_tensor(T))
    return np.concatenate([r[f] for f in FAMILIES], axis=-1)


def c_residuals(items: list[dict[str, list[float]]]) -> np.ndarray:
    # the floor keeps the signs; the core reports absolute values
    return np.abs(np.array([it["residuals"] for it in items]))


def test_the_42_are_in_the_cores_order() -> None:
    assert sum(FAMILY_SIZES[f] for f in FAMILIES) == 42
    assert FAMILIES.index("epipolar") == 1 and FAMILY_SIZES["rank"] == EPIPOLAR.start


def test_selftest_fast_construction_equals_4x4_determinants(floor: Path) -> None:
    subprocess.run([str(floor), "selftest"], check=True, capture_output=True)


def test_tensor_and_residuals_from_cameras(floor: Path) -> None:
    rng = np.random.default_rng(5)
    P = rng.normal(size=(8, 3, 3, 4))
    items = evaluate(floor, cameras=P)
    T_c = np.array([it["tensor"] for it in items]).reshape(-1, 3, 3, 3)
    T_core = tensor_from_cameras(P[:, 0], P[:, 1], P[:, 2])
    scale = np.max(np.abs(T_core), axis=(1, 2, 3), keepdims=True)
    assert np.max(np.abs(T_c - T_core) / scale) < 1e-10
    # a true tensor: every residual is rounding, the same rounding on both sides
    np.testing.assert_allclose(c_residuals(items), core_residuals(T_core), rtol=0, atol=1e-10)


def test_residuals_near_the_manifold(floor: Path) -> None:
    # estimated tensors, slightly off the manifold: every residual is non-zero, and the
    # floor's null vectors (refined cross products) are the SVD's to rounding here
    rng = np.random.default_rng(6)
    P = rng.normal(size=(8, 3, 3, 4))
    T = validate_tensor(tensor_from_cameras(P[:, 0], P[:, 1], P[:, 2]))
    T = T + 1e-5 * rng.normal(size=T.shape)
    got, want = c_residuals(evaluate(floor, tensors=T)), core_residuals(T)
    assert np.min(want) > 0
    np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-14)


def test_polynomial_families_on_arbitrary_tensors(floor: Path) -> None:
    # far from the manifold the epipolar family depends on which null vector one takes (the
    # floor does not pay for an SVD); the other 40 are polynomials and must agree anyway
    rng = np.random.default_rng(7)
    T = rng.normal(size=(8, 3, 3, 3))
    got, want = c_residuals(evaluate(floor, tensors=T)), core_residuals(T)
    keep = np.r_[0:EPIPOLAR.start, EPIPOLAR.stop:42]
    np.testing.assert_allclose(got[:, keep], want[:, keep], rtol=1e-10, atol=1e-15)


def test_counterexample_of_proposition_27(floor: Path) -> None:
    got = c_residuals(evaluate(floor, tensors=COUNTEREXAMPLE[None]))
    np.testing.assert_allclose(got, core_residuals(COUNTEREXAMPLE[None]), rtol=0, atol=1e-12)
    assert got[0, EPIPOLAR.start] == pytest.approx(1.0)
