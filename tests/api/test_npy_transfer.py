"""The transfers in numpy's .npy format: the tensor (or the cameras) and the pairs (N, 2, 3)
as two arrays in one body, the same answers as JSON, and the same strictness as check/batch."""

from __future__ import annotations

import io

import numpy as np
import pytest

from app.geometry import three_views
from app.geometry.camera import project_line, project_points
from app.geometry.lines import join
from app.geometry.transfer import TRANSFER_CODES
from tests.api.npy_bodies import claiming, npy

NPY = "application/x-npy"
LINES, POINTS, EPIPOLAR = ("/v1/trifocal/transfer/lines", "/v1/trifocal/transfer/points",
                           "/v1/epipolar/transfer")


def load(content: bytes) -> np.ndarray:
    return np.load(io.BytesIO(content), allow_pickle=False)


def npy2(first: np.ndarray, second: np.ndarray) -> bytes:
    """Two arrays in one body, as np.save writes them one after the other to one file."""
    return npy(first) + npy(second)


@pytest.fixture
def scene() -> dict[str, np.ndarray]:
    """Three random cameras, their tensor, and the images of 6 space lines and 6 points.
    Line 2 passes through the first centre, so that its images are epipolar lines of view i
    (Theorem 1.1a: transfer undefined)."""
    rng = np.random.default_rng(21)
    P = rng.normal(size=(3, 3, 4))
    T = three_views(P).views.tensor
    L = [join(rng.normal(size=4), rng.normal(size=4)) for _ in range(6)]
    lines = np.stack([np.array([project_line(P[1], x) for x in L]),
                      np.array([project_line(P[2], x) for x in L])], axis=1)
    # a line through the centre of camera 1 projects to epipolar lines of view 1 in 2 and 3
    C1 = np.linalg.svd(P[0])[2][-1]
    through = join(C1, rng.normal(size=4))
    lines[2] = [project_line(P[1], through), project_line(P[2], through)]
    X = np.concatenate([rng.normal(size=(6, 3)), np.ones((6, 1))], axis=1)
    points = np.stack([project_points(P[0], X), project_points(P[1], X)], axis=1)
    return {"P": P, "T": T, "lines": lines, "points": points, "X": X}


def _json_body(route: str, s: dict[str, np.ndarray]) -> dict[str, object]:
    if route == LINES:
        return {"tensor": s["T"].tolist(), "lines_j": s["lines"][:, 0].tolist(),
                "lines_k": s["lines"][:, 1].tolist()}
    if route == POINTS:
        return {"tensor": s["T"].tolist(), "points_i": s["points"][:, 0].tolist(),
                "points_j": s["points"][:, 1].tolist()}
    return {"cameras": s["P"].tolist(), "points_1": s["points"][:, 0].tolist(),
            "points_2": s["points"][:, 1].tolist()}


def _body(route: str, s: dict[str, np.ndarray], pairs: np.ndarray | None = None) -> bytes:
    return npy2(s["P"] if route == EPIPOLAR else s["T"],
                _pairs(route, s) if pairs is None else pairs)


def _pairs(route: str, s: dict[str, np.ndarray]) -> np.ndarray:
    return s["lines"] if route == LINES else s["points"]


OUTPUT = {LINES: "lines_i", POINTS: "points_k", EPIPOLAR: "points_3"}


class TestTrifocalTransferLines:
    """POST /v1/trifocal/transfer/lines in application/x-npy."""

    def test_npy_lines_name_the_theorem_case(self, client, scene):
        """The pair made of epipolar lines of view i comes back undefined, with its code's
        number."""
        r = client.post(LINES, content=_body(LINES, scene),
                        headers={"content-type": NPY, "accept": NPY})
        out = load(r.content)
        assert out["defined"].tolist() == [True, True, False, True, True, True]
        assert out["degeneracy"].dtype == np.uint8
        assert out["degeneracy"].tolist() == [0, 0, 2, 0, 0, 0]
        assert TRANSFER_CODES[2] == "epipolar_lines_of_view_i"     # as the OpenAPI lists them
        np.testing.assert_array_equal(out["lines_i"][2], [0.0, 0.0, 0.0])


class TestEpipolarTransfer:
    """POST /v1/epipolar/transfer in application/x-npy."""

    def test_npy_epipolar_transfer_reproduces_the_third_view(self, client, scene):
        r = client.post(EPIPOLAR, content=_body(EPIPOLAR, scene),
                        headers={"content-type": NPY, "accept": NPY})
        out = load(r.content)
        m3 = project_points(scene["P"][2], scene["X"])
        m3 /= np.linalg.norm(m3, axis=1)[:, None]
        cosines = np.abs(np.sum(out["points_3"] * m3, axis=1))
        np.testing.assert_allclose(cosines, 1.0, rtol=0, atol=1e-9)

    def test_the_cameras_are_checked_by_the_core(self, client, scene):
        """36 finite numbers, but camera 2 of rank 2: the core's own error, as for JSON."""
        P = scene["P"].copy()
        P[1, 2] = P[1, 0] + P[1, 1]
        r = client.post(EPIPOLAR, content=npy2(P, scene["points"]),
                        headers={"content-type": NPY})
        j = client.post(EPIPOLAR, json={**_json_body(EPIPOLAR, scene), "cameras": P.tolist()})
        assert r.status_code == j.status_code == 422
        assert r.json()["code"] == j.json()["code"]


class TestTransfers:
    """The three transfers in application/x-npy."""

    @pytest.mark.parametrize("route", [LINES, POINTS, EPIPOLAR])
    def test_npy_answer_equals_the_json_answer(self, client, scene, route):
        """Every vector to rounding, every flag and code exactly, whichever body carried it."""
        js = client.post(route, json=_json_body(route, scene))
        assert js.status_code == 200
        ref = js.json()
        for how in ("npy body", "json body"):
            if how == "npy body":
                r = client.post(route, content=_body(route, scene),
                                headers={"content-type": NPY, "accept": NPY})
            else:
                r = client.post(route, json=_json_body(route, scene), headers={"accept": NPY})
            assert r.status_code == 200 and r.headers["content-type"] == NPY, r.text
            out = load(r.content)
            name = OUTPUT[route]
            assert out.dtype.names == (name, "defined", "degeneracy")
            defined = [v is not None for v in ref[name]]
            np.testing.assert_array_equal(out["defined"], defined)
            want = np.array([v if v is not None else [0.0, 0.0, 0.0] for v in ref[name]])
            np.testing.assert_allclose(out[name], want, rtol=0, atol=1e-13)
            assert [TRANSFER_CODES[c] for c in out["degeneracy"].tolist()] == ref["degeneracies"]

    def test_npy_body_without_npy_accept_gets_the_json_answer(self, client, scene):
        a = client.post(LINES, content=_body(LINES, scene), headers={"content-type": NPY})
        b = client.post(LINES, json=_json_body(LINES, scene))
        assert a.status_code == 200 and a.headers["content-type"].startswith("application/json")
        ja, jb = a.json(), b.json()
        assert ja["degeneracies"] == jb["degeneracies"]
        for x, y in zip(ja["lines_i"], jb["lines_i"], strict=True):
            assert (x is None) == (y is None)
            if x is not None:
                np.testing.assert_allclose(x, y, rtol=0, atol=1e-13)

    @pytest.mark.parametrize("first, status, message", [
        (npy(np.ones((3, 3))), 422, "the first .npy array must be the tensor, of shape (3, 3, 3)"),
        (npy(np.ones((1, 3, 3, 3))), 422, "got (1, 3, 3, 3)"),
        (npy(np.array(["a"] * 27).reshape(3, 3, 3)), 422, "real numbers"),
        (npy(np.full((3, 3, 3), np.nan)), 422, "non-finite"),
        (npy(np.zeros((3, 3, 3))), 422, "zero"),
    ])
    def test_a_bad_first_array_is_refused(self, client, scene, first, status, message):
        r = client.post(LINES, content=first + npy(scene["lines"]), headers={"content-type": NPY})
        assert r.status_code == status, r.text
        assert message in r.json()["detail"]

    def test_the_tensor_alone_or_with_trailing_bytes_is_malformed(self, client, scene):
        for body in (npy(scene["T"]), npy(scene["T"]) + b"rest", npy(scene["T"])[:-8]):
            r = client.post(LINES, content=body, headers={"content-type": NPY})
            assert r.status_code == 400, r.text
            assert "second .npy array" in r.json()["detail"]
        r = client.post(LINES, content=b"garbage", headers={"content-type": NPY})
        assert r.status_code == 400 and "not an .npy file" in r.json()["detail"]

    @pytest.mark.parametrize("body, status, message", [
        (b"garbage", 400, "second .npy array"),
        (npy(np.zeros((4, 3))), 422, "shape (N, 2, 3)"),
        (npy(np.zeros((0, 2, 3))), 422, "N >= 1"),
        (npy(np.array(["a"] * 6).reshape(1, 2, 3)), 422, "real numbers"),
        (npy(np.array([[[1.0, 2.0, np.inf], [1.0, 0.0, 0.0]]])), 422, "non-finite"),
        (npy(np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])), 422, "lines_j[0] is zero"),
        (claiming(10**9, np.ones((1, 2, 3)), (2, 3)), 400, "describes"),
    ])
    def test_bad_npy_bodies(self, client, scene, body, status, message):
        r = client.post(LINES, content=npy(scene["T"]) + body, headers={"content-type": NPY})
        assert r.status_code == status, r.text
        assert message in r.json()["detail"]

    def test_too_many_pairs_is_422(self, make_client, scene):
        c = make_client(max_batch_items=3)
        r = c.post(LINES, content=_body(LINES, scene), headers={"content-type": NPY})
        assert r.status_code == 422 and "at most 3" in r.json()["detail"]
        r = c.post(LINES, json=_json_body(LINES, scene), headers={"accept": NPY})
        assert r.status_code == 422 and "at most 3" in r.json()["detail"]

    def test_integer_and_fortran_arrays_are_read_as_numbers(self, client, scene):
        pairs = np.asfortranarray(scene["points"])
        a = client.post(POINTS, content=_body(POINTS, scene, pairs),
                        headers={"content-type": NPY, "accept": NPY})
        b = client.post(POINTS, content=_body(POINTS, scene, np.ascontiguousarray(pairs)),
                        headers={"content-type": NPY, "accept": NPY})
        np.testing.assert_array_equal(load(a.content)["points_k"], load(b.content)["points_k"])
        ints = np.array([[[1, 2, 3], [4, 5, 7]]], dtype=np.int32)
        c = client.post(POINTS, content=_body(POINTS, scene, ints),
                        headers={"content-type": NPY, "accept": NPY})
        d = client.post(POINTS, json={"tensor": scene["T"].tolist(), "points_i": [[1, 2, 3]],
                                      "points_j": [[4, 5, 7]]}, headers={"accept": NPY})
        assert c.status_code == d.status_code == 200
        np.testing.assert_allclose(load(c.content)["points_k"], load(d.content)["points_k"],
                                   rtol=0, atol=1e-13)

    def test_the_openapi_lists_the_code_numbers(self, client):
        spec = client.get("/openapi.json").json()
        text = spec["paths"][LINES]["post"]["responses"]["200"]["content"][NPY]["schema"][
            "description"]
        for i, code in enumerate(TRANSFER_CODES):
            assert f"{i} {code or 'none (defined)'}" in text
