"""decompose labels its epipoles and F's with the views the tensor is for (issue 28, item 7):
the tensor of view 2 that from-cameras returns (views [2, 3, 1]) decomposes into e_32, e_12,
F_23 and F_21, equal up to scale to the ones from-cameras gives for the same cameras."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient


def parallel(a: Any, b: Any) -> float:
    """|cos| of the angle between two arrays as vectors: 1 when proportional."""
    x, y = np.ravel(np.asarray(a, float)), np.ravel(np.asarray(b, float))
    return float(abs(x @ y) / (np.linalg.norm(x) * np.linalg.norm(y)))


def fundamental(cameras_answer: dict[str, Any], a: int, b: int) -> np.ndarray:
    """F_ab from from-cameras' F_12, F_13, F_23 (F_ba = F_ab^T)."""
    fs = cameras_answer["fundamentals"]
    return np.asarray(fs[f"{a}{b}"]) if f"{a}{b}" in fs else np.asarray(fs[f"{b}{a}"]).T


class TestTrifocalDecompose:
    """POST /v1/trifocal/decompose and its views."""

    @pytest.mark.parametrize("seed", range(3))
    @pytest.mark.parametrize("view", [1, 2, 3])
    def test_labels_are_the_real_views(self, client: TestClient, seed: int, view: int) -> None:
        rng = np.random.default_rng(seed)
        cameras = rng.normal(size=(3, 3, 4)).tolist()
        built = client.post("/v1/trifocal/from-cameras", json={"cameras": cameras, "view": view})
        assert built.status_code == 200, built.text
        made = built.json()
        i, j, k = made["views"]
        r = client.post("/v1/trifocal/decompose",
                        json={"tensor": made["tensor"], "views": made["views"]})
        assert r.status_code == 200, r.text
        got = r.json()
        assert got["views"] == [i, j, k]
        assert sorted(got["epipoles"]) == sorted([f"{j}{i}", f"{k}{i}"])
        assert sorted(got["fundamentals"]) == sorted([f"{i}{j}", f"{i}{k}"])
        for key, e in got["epipoles"].items():
            assert parallel(e, made["epipoles"][key]) > 1 - 1e-10, key
        for key, F in got["fundamentals"].items():
            assert parallel(F, fundamental(made, int(key[0]), int(key[1]))) > 1 - 1e-10, key

    def test_view_two_of_the_issue(self, client: TestClient) -> None:
        cameras = np.random.default_rng(5).normal(size=(3, 3, 4)).tolist()
        made = client.post("/v1/trifocal/from-cameras", json={"cameras": cameras, "view": 2}).json()
        assert made["views"] == [2, 3, 1]
        got = client.post("/v1/trifocal/decompose",
                          json={"tensor": made["tensor"], "views": [2, 3, 1]}).json()
        assert list(got["epipoles"]) == ["32", "12"]
        assert list(got["fundamentals"]) == ["23", "21"]
        # without the views, the same numbers carry the default labels (the tensor alone cannot
        # say which views it is for)
        plain = client.post("/v1/trifocal/decompose", json={"tensor": made["tensor"]}).json()
        assert plain["views"] == [1, 2, 3]
        assert list(plain["epipoles"]) == ["21", "31"]
        assert plain["epipoles"]["21"] == got["epipoles"]["32"]

    @pytest.mark.parametrize("views, message", [
        ([1, 1, 2], "permutation"), ([1, 2], "at least 3"), ([1, 2, 4], "1, 2 or 3"),
        ([True, 2, 3], "integers"), ([1.0, 2, 3], "integers"), ("123", "list"),
    ])
    def test_views_must_be_a_permutation(self, client: TestClient, views: Any,
                                         message: str) -> None:
        T = np.eye(3)[:, :, None] * np.ones(3)
        r = client.post("/v1/trifocal/decompose", json={"tensor": T.tolist(), "views": views})
        assert r.status_code == 422, r.text
        assert message in r.text
