"""check, check/batch and the transfers in conditioned coordinates (issue 28, item 9), on the
Model-House data of ../shared/data: a tensor estimated from its points, in pixels."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app import geometry
from app.geometry import conditioning as cond

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
SIZES = [[768, 576]] * 3          # the Model-House images


def _load() -> Any:
    if not (DATA / "load.py").is_file():
        pytest.skip(f"the shared data are not at {DATA} (CI has them at ../shared)")
    spec = importlib.util.spec_from_file_location("shared_data_load", DATA / "load.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def house() -> dict[str, Any]:
    """Views 0, 1, 2: cameras, point triplets (homogeneous pixels), the true tensor, and a
    tensor estimated from the points by the normalised linear method (Hartley's normalisation
    per view, the 9 trilinearities of each triplet, SVD), given back in pixels."""
    P, points, _ = _load().load_triplet("Model-House", (0, 1, 2))
    hom = np.concatenate([points, np.ones(points.shape[:2] + (1,))], axis=2)  # (N, view, 3)

    def hartley(x: np.ndarray) -> np.ndarray:
        c = x.mean(axis=0)
        s = np.sqrt(2) / np.mean(np.sqrt(np.sum((x - c) ** 2, axis=1)))
        return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1]])

    def skew(v: np.ndarray) -> np.ndarray:
        return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])

    H = np.stack([hartley(points[:, a]) for a in range(3)])
    x = np.einsum("auv,nav->nau", H, hom)
    rows = np.concatenate([np.einsum("n,au,vb->abnuv", m[0], skew(m[1]), skew(m[2]))
                           .reshape(9, 27) for m in x])
    estimate = cond.transform_tensor(np.linalg.svd(rows)[2][-1].reshape(3, 3, 3),
                                     cond.inverse(H))
    return {"hom": hom, "points": points, "true": geometry.three_views(P).views.tensor,
            "estimate": estimate / np.linalg.norm(estimate)}


def transfer_rms(T: Any, house: dict[str, Any]) -> float:
    """RMS pixel error of m_3 transferred from m_1, m_2 through T, against the data."""
    t = geometry.points_transfer(T, house["hom"][:, 0], house["hom"][:, 1]).transfer
    m = t.values[:, :2] / t.values[:, 2:]
    return float(np.sqrt(np.mean(np.sum((m - house["points"][:, 2]) ** 2, axis=1))))


def apart(a: Any, b: Any) -> float:
    a, b = np.asarray(a) / np.linalg.norm(a), np.asarray(b) / np.linalg.norm(b)
    return float(min(np.linalg.norm(a - b), np.linalg.norm(a + b)))


class TestTrifocalCheck:
    """POST /v1/trifocal/check with image_sizes or normalisations."""

    def test_pixels_inflate_the_frobenius_measures(self, house: dict[str, Any]) -> None:
        """The issue's observation: the estimate is 0.69 from the true tensor in pixels, 0.03 in
        conditioned coordinates, with the same transfer error (0.84 against 0.83 px)."""
        H = geometry.view_conditioning(SIZES)
        assert apart(house["estimate"], house["true"]) > 0.5
        assert apart(cond.transform_tensor(house["estimate"], H),
                     cond.transform_tensor(house["true"], H)) < 0.05
        assert transfer_rms(house["estimate"], house) < 1.2 * transfer_rms(house["true"], house)

    def test_check_far_in_pixels_near_when_conditioned(self, client: TestClient,
                                                        house: dict[str, Any]) -> None:
        body = {"tensor": house["estimate"].tolist(), "tolerance": 1e-3}
        pixels = client.post("/v1/trifocal/check", json=body).json()
        conditioned = client.post("/v1/trifocal/check", json={**body, "image_sizes": SIZES}).json()
        assert pixels["distance"] > 2e-3 and pixels["is_trifocal"] is False
        assert conditioned["distance"] < 1e-3 and conditioned["is_trifocal"] is True
        assert conditioned["distance"] < pixels["distance"] / 3
        # the nearest tensor comes back in the caller's pixels: trifocal there too, and it
        # transfers the points as well as the estimate does; the one found in pixels, nearest
        # by a measure the large coordinates dominate, transfers them hundreds of pixels off
        near = np.asarray(conditioned["nearest"]["tensor"])
        assert float(geometry.check_tensors(near).projection.distance) < 1e-10
        assert transfer_rms(near, house) < 1.5
        assert transfer_rms(np.asarray(pixels["nearest"]["tensor"]), house) > 50
        # scaled as the projection of the unit input on its line, and the witness cameras
        # produce it in pixels
        unit = house["estimate"]
        assert np.linalg.norm(near) == pytest.approx(abs(np.sum(unit * near))
                                                     / np.linalg.norm(near))
        rebuilt = geometry.three_views(conditioned["nearest"]["cameras"]).views.tensor
        assert apart(rebuilt, near) < 1e-9

    def test_normalisations_are_the_same_as_the_sizes_they_come_from(self,
            client: TestClient, house: dict[str, Any]) -> None:
        body = {"tensor": house["estimate"].tolist(), "tolerance": 1e-3}
        by_size = client.post("/v1/trifocal/check", json={**body, "image_sizes": SIZES}).json()
        H = cond.from_image_sizes(SIZES).tolist()
        by_h = client.post("/v1/trifocal/check", json={**body, "normalisations": H}).json()
        assert by_h["distance"] == pytest.approx(by_size["distance"], rel=1e-9)
        both = client.post("/v1/trifocal/check",
                           json={**body, "image_sizes": SIZES, "normalisations": H})
        assert both.status_code == 422 and "not both" in both.text
        # null is absent: generated clients (Go's) send every nullable field, null when unset
        nulls = client.post("/v1/trifocal/check",
                            json={**body, "image_sizes": None, "normalisations": None})
        assert nulls.status_code == 200, nulls.text
        one = client.post("/v1/trifocal/check",
                          json={**body, "image_sizes": SIZES, "normalisations": None}).json()
        assert one["distance"] == pytest.approx(by_size["distance"], rel=1e-12)


class TestTrifocalCheckBatch:
    """POST /v1/trifocal/check/batch conditioned, JSON and .npy."""

    def test_check_batch_conditioned(self, client: TestClient, house: dict[str, Any]) -> None:
        single = client.post("/v1/trifocal/check", json={
            "tensor": house["estimate"].tolist(), "tolerance": 1e-3, "image_sizes": SIZES}).json()
        body = {"tensors": [house["estimate"].tolist(), house["true"].tolist()],
                "tolerance": 1e-3, "image_sizes": SIZES}
        got = client.post("/v1/trifocal/check/batch", json=body).json()
        assert [r["is_trifocal"] for r in got["results"]] == [True, True]
        assert got["results"][0]["distance"] == pytest.approx(single["distance"], rel=1e-6)
        plain = client.post("/v1/trifocal/check/batch",
                            json={**body, "image_sizes": None}).json()
        assert [r["is_trifocal"] for r in plain["results"]] == [False, True]

    def test_check_batch_conditioned_in_npy(self, client: TestClient, house: dict[str,
                                            Any]) -> None:
        # an .npy body has no fields: the sizes come as a query option, with the same effect
        import io
        buf = io.BytesIO()
        np.save(buf, np.stack([house["estimate"], house["true"]]))
        flat = ",".join(str(v) for size in SIZES for v in size)

        def batch(query: str) -> Any:
            r = client.post(f"/v1/trifocal/check/batch?tolerance=1e-3{query}",
                            content=buf.getvalue(),
                            headers={"Content-Type": "application/x-npy",
                                     "Accept": "application/x-npy"})
            assert r.status_code == 200, r.text
            return np.load(io.BytesIO(r.content))

        json_got = client.post("/v1/trifocal/check/batch", json={
            "tensors": [house["estimate"].tolist(), house["true"].tolist()], "tolerance": 1e-3,
            "image_sizes": SIZES}).json()
        got = batch(f"&image_sizes={flat}")
        assert list(got["is_trifocal"]) == [True, True]
        assert got["distance"][0] == pytest.approx(json_got["results"][0]["distance"], rel=1e-9)
        assert list(batch("")["is_trifocal"]) == [False, True]
        bad = client.post("/v1/trifocal/check/batch?image_sizes=1,2,3", content=buf.getvalue(),
                          headers={"Content-Type": "application/x-npy"})
        assert bad.status_code == 422 and "six positive decimal numbers" in bad.text


class TestTransfers:
    """The tensor's transfers (lines, points) conditioned."""

    def test_transfers_conditioned(self, client: TestClient, house: dict[str, Any]) -> None:
        hom = house["hom"][:40]
        T = house["true"].tolist()
        body = {"tensor": T, "points_i": hom[:, 0].tolist(), "points_j": hom[:, 1].tolist()}
        for extra in ({}, {"image_sizes": SIZES}):
            got = client.post("/v1/trifocal/transfer/points", json={**body, **extra}).json()
            m = np.asarray(got["points_k"])
            error = np.linalg.norm(m[:, :2] / m[:, 2:] - house["points"][:40, 2], axis=1)
            assert np.sqrt(np.mean(error ** 2)) < 1.5, extra   # the data's noise: 0.2-0.5 px
        # line transfer commutes with the transforms: the same lines, in the caller's pixels
        lj = np.cross(hom[:20, 1], hom[20:40, 1])
        lk = np.cross(hom[:20, 2], hom[20:40, 2])
        lines = {"tensor": T, "lines_j": lj.tolist(), "lines_k": lk.tolist()}
        plain = np.asarray(client.post("/v1/trifocal/transfer/lines", json=lines).json()["lines_i"])
        conditioned = np.asarray(client.post("/v1/trifocal/transfer/lines", json={
            **lines, "image_sizes": SIZES}).json()["lines_i"])
        cos = np.abs(np.sum(plain * conditioned, axis=1))
        np.testing.assert_allclose(cos, 1, atol=1e-9)

    def test_every_transfer_path_conditions(self, client: TestClient, house: dict[str,
                                            Any]) -> None:
        # The point transfer goes through the line of view j perpendicular to the epipolar line:
        # a similarity (image_sizes) keeps it, an anisotropic normalisation does not. So each way
        # a JSON body can come (a few items validated from the bytes; a large body validated in
        # the thread pool) must give the conditioned answer, not the plain one; and an .npy body
        # takes the query's image_sizes as check/batch does.
        import io
        hom = house["hom"][:40]
        T = house["true"].tolist()
        pi, pj = hom[:, 0].tolist(), hom[:, 1].tolist()
        H = [np.diag([1 / 400, 1 / 100, 1]).tolist()] * 3

        def unit(m: Any) -> np.ndarray:
            m = np.asarray(m)[:40]
            return m / np.linalg.norm(m, axis=1, keepdims=True) * np.sign(m[:, 2:])

        def points(body: dict[str, Any]) -> np.ndarray:
            r = client.post("/v1/trifocal/transfer/points", json=body)
            assert r.status_code == 200, r.text
            return unit(r.json()["points_k"])

        plain = points({"tensor": T, "points_i": pi, "points_j": pj})
        small = points({"tensor": T, "points_i": pi, "points_j": pj, "normalisations": H})
        reps = 40   # 1,600 items: well over the 64 KiB of the small path
        large = points({"tensor": T, "points_i": pi * reps, "points_j": pj * reps,
                        "normalisations": H})
        assert np.max(np.abs(small - plain)) > 1e-6       # this conditioning changes the transfer
        np.testing.assert_allclose(large, small, atol=1e-12)

        buf = io.BytesIO()
        np.save(buf, np.asarray(T))
        np.save(buf, np.stack([hom[:, 0], hom[:, 1]], axis=1))
        headers = {"Content-Type": "application/x-npy", "Accept": "application/x-npy"}
        flat = ",".join(str(v) for size in SIZES for v in size)
        r = client.post(f"/v1/trifocal/transfer/points?image_sizes={flat}", content=buf.getvalue(),
                        headers=headers)
        assert r.status_code == 200, r.text
        sized = points({"tensor": T, "points_i": pi, "points_j": pj, "image_sizes": SIZES})
        np.testing.assert_allclose(unit(np.load(io.BytesIO(r.content))["points_k"]), sized,
                                   atol=1e-12)
        bad = client.post("/v1/trifocal/transfer/points?image_sizes=0,1,1,1,1,1",
                          content=buf.getvalue(), headers=headers)
        assert bad.status_code == 422 and "six positive decimal numbers" in bad.text
