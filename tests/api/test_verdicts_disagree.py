"""When is_trifocal (the distance) and a theorem (the residuals) disagree, the answer says so
and what each verdict measures (issue 28, item 8)."""

from __future__ import annotations

import numpy as np
from fastapi.testclient import TestClient

from app import geometry

# Prop. 27's corrected counterexample: not trifocal by either verdict
COUNTEREXAMPLE = [[[0, 0, 0], [1, 1, 0], [1, 0, 1]], [[-1, -1, 0], [0, 0, 0], [0, 1, 0]],
                  [[1, 0, 1], [0, 1, 0], [0, 0, 0]]]


def near_rank_one_slice(perturbation: float = 1e-3) -> np.ndarray:
    """A trifocal tensor (Hartley's form) whose T[0] is nearly of rank 1 (X[:, 0] close to
    e21), moved off the manifold by ``perturbation``: its null vectors swing, the epipolar
    residual is large, the distance stays small."""
    rng = np.random.default_rng(0)
    e21, e31 = rng.normal(size=3), rng.normal(size=3)
    X, Y = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    X[:, 0] = e21 + 1e-3 * rng.normal(size=3)
    T = np.einsum("in,j->nij", X, e31) - np.einsum("i,jn->nij", e21, Y)
    T /= np.linalg.norm(T)
    E = rng.normal(size=(3, 3, 3))
    return T + perturbation * E / np.linalg.norm(E)


class TestTrifocalCheck:
    """POST /v1/trifocal/check when the two verdicts disagree."""

    def test_the_issues_case_warns_with_both_measures(self, client: TestClient) -> None:
        T = near_rank_one_slice()
        r = client.post("/v1/trifocal/check", json={"tensor": T.tolist(), "tolerance": 1e-2})
        assert r.status_code == 200, r.text
        got = r.json()
        assert 3e-4 < got["distance"] < 1e-3          # the issue's 6.5e-4
        assert got["is_trifocal"] is True
        assert got["theorem4"]["satisfied"] is False
        assert got["constraints"]["epipolar"]["max"] > 0.1
        (warning,) = [w for w in got["diagnostics"]["warnings"] if "disagree" in w]
        assert "Theorems 4 and 5 disagree" in warning
        assert f"distance {got['distance']:.3g} is at most the tolerance 0.01" in warning
        assert f"epipolar {got['constraints']['epipolar']['max']:.3g}" in warning
        for words in ("relative Frobenius distance", "algebraic residual", "docs/api.md"):
            assert words in warning


class TestTrifocalCheckBatch:
    """POST /v1/trifocal/check/batch when verdicts disagree."""

    def test_check_batch_counts_the_tensors_that_disagree(self, client: TestClient) -> None:
        T = near_rank_one_slice().tolist()
        body = {"tensors": [COUNTEREXAMPLE, T, T], "tolerance": 1e-2}
        got = client.post("/v1/trifocal/check/batch", json=body).json()
        assert [x["is_trifocal"] for x in got["results"]] == [False, True, True]
        (warning,) = got["diagnostics"]["warnings"]
        assert "disagree for 2 tensor(s) (the first at index 1)" in warning
        # without the distance there is one verdict family only: nothing to reconcile
        quiet = client.post("/v1/trifocal/check/batch", json={**body, "distance": False}).json()
        assert quiet["diagnostics"]["warnings"] == []


class TestCheckTensors:
    """app.geometry.check_tensors when the verdicts agree."""

    def test_no_warning_when_the_verdicts_agree(self) -> None:
        cameras = np.random.default_rng(3).normal(size=(3, 3, 4))
        true = geometry.three_views(cameras).views.tensor
        for tensor, tolerance in ((true, 1e-8), (COUNTEREXAMPLE, 1e-8), (COUNTEREXAMPLE, 1e-2)):
            r = geometry.check_tensors(tensor, tolerance)
            assert bool(r.is_trifocal) == bool(r.algebraic.theorem4.satisfied)
            assert not [w for w in r.diagnostics.warnings if "disagree" in w]
        # the same near tensor at a tolerance below its distance: both verdicts say no
        r = geometry.check_tensors(near_rank_one_slice(), 1e-4)
        assert not bool(r.is_trifocal)
        assert not [w for w in r.diagnostics.warnings if "disagree" in w]
