"""Numeric fuzzing at the API level, through the ASGI app, with Hypothesis.

Arbitrary finite doubles (subnormals, ±0, ±1e308, the largest double, integers) in every
field of every route, and near-degenerate configurations built on purpose: almost coincident
and almost collinear centres, points almost on the trifocal plane, lines almost through the
epipoles, points almost at an epipole. Each case is sent at scales from 1e-300 to 1e300
(every input is homogeneous). Always: a 200 or a geometric 422, never a 5xx; no NaN or
Infinity in a body; every body valid against its response schema in openapi.json
(tests/reliability/contract.py). Exactly degenerate cases must be reported by their code
(docs/conventions.md §3); near-degenerate ones either by that code or by a finite, correct answer.

Bounded for CI: derandomized, TRIFOCAL_FUZZ_EXAMPLES examples per test (default 30).
scripts/fuzz runs more, and TRIFOCAL_FUZZ_COUNTS=<file> makes the module write how many
requests each test sent.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

from app.geometry.camera import optical_centre
from app.geometry.lines import join
from app.geometry.trifocal import tensor_from_cameras
from app.main import create_app
from app.settings import Settings
from tests.api.api_examples import body_numbers
from tests.reliability.contract import checked

EXAMPLES = int(os.environ.get("TRIFOCAL_FUZZ_EXAMPLES", "30"))
FUZZ = settings(
    max_examples=EXAMPLES,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                           HealthCheck.filter_too_much],
)
COUNTS: Counter[str] = Counter()  # requests per test
OUTCOMES: Counter[str] = Counter()  # "route status[ code]" of every answer

SETTINGS = Settings(api_key=None, cors_origins=[], request_timeout_s=30.0)


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    with TestClient(create_app(SETTINGS), raise_server_exceptions=False) as c:
        yield c
    target = os.environ.get("TRIFOCAL_FUZZ_COUNTS")
    if target:
        Path(target).write_text(json.dumps({"requests": dict(COUNTS),
                                            "outcomes": dict(OUTCOMES)}, indent=2,
                                           sort_keys=True))


def post(client: TestClient, path: str, body: Any, test: str) -> Any:
    """Send ``body`` (with float values as Python repr: exact doubles) and check the answer."""
    COUNTS[test] += 1
    response = client.post(path, content=json.dumps(body, allow_nan=False),
                           headers={"content-type": "application/json"})
    out = checked(path, response)
    code = f" {out['code']}" if response.status_code != 200 else ""
    OUTCOMES[f"{path} {response.status_code}{code}"] += 1
    return response, out


# ---------------------------------------------------------------------------- numbers

SPECIAL = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, -2.225073858507201e-308,
           1e-300, 1e-150, 1.0, -1.0, 1e150, 1e300, -1e308, 1e308, 1.7976931348623157e308,
           -1.7976931348623157e308]
number = st.one_of(
    st.sampled_from(SPECIAL),
    st.floats(allow_nan=False, allow_infinity=False),
    st.floats(allow_nan=False, allow_infinity=False, allow_subnormal=True,
              min_value=-1e-300, max_value=1e-300),
    st.integers(min_value=-(2**63), max_value=2**63),
)
# numbers within 40 orders of magnitude of each other: bodies that a scale by 1e-300 or
# 1e300 keeps in the normal doubles (``number``'s extremes side by side rarely are)
tame = st.one_of(st.sampled_from([0.0, -0.0, 1.0, -1.0]),
                 st.floats(min_value=-1e20, max_value=1e20).filter(lambda x: abs(x) >= 1e-20))


def arrays(*shape: int, num: st.SearchStrategy[Any] = number) -> st.SearchStrategy[Any]:
    strategy: st.SearchStrategy[Any] = num
    for n in reversed(shape):
        strategy = st.lists(strategy, min_size=n, max_size=n)
    return strategy


def batch(n: int, *shape: int, num: st.SearchStrategy[Any] = number) -> st.SearchStrategy[Any]:
    return st.lists(arrays(*shape, num=num), min_size=n, max_size=n)


tolerance = st.one_of(st.sampled_from([5e-324, 1e-300, 1e-8, 0.5, 1.0]),
                      st.floats(min_value=5e-324, max_value=1.0))


@st.composite
def bodies(draw: st.DrawFn, path: str | None = None, num: st.SearchStrategy[Any] = number
           ) -> tuple[str, dict[str, Any]]:
    """A body of the right shapes for ``path`` (drawn when None), every number an arbitrary
    finite double (or one of ``num``)."""
    path = path or draw(st.sampled_from(ROUTES))
    n = draw(st.integers(1, 3))
    if path == "/v1/cameras/analyze":
        body = {"camera": draw(arrays(3, 4, num=num))}
    elif path in ("/v1/lines/join", "/v1/lines/meet"):
        body = {"a": draw(arrays(4, num=num)), "b": draw(arrays(4, num=num))}
    elif path == "/v1/lines/inner":
        body = {"a": draw(arrays(6, num=num)), "b": draw(arrays(6, num=num))}
    elif path == "/v1/fundamental/from-cameras":
        body = {"cameras": draw(batch(2, 3, 4, num=num))}
    elif path == "/v1/trifocal/from-cameras":
        body = {"cameras": draw(batch(3, 3, 4, num=num)),
                "view": draw(st.sampled_from([1, 2, 3]))}
    elif path == "/v1/trifocal/check":
        body = {"tensor": draw(arrays(3, 3, 3, num=num)), "tolerance": draw(tolerance)}
    elif path == "/v1/trifocal/check/batch":
        body = {"tensors": draw(batch(n, 3, 3, 3, num=num)), "tolerance": draw(tolerance),
                "distance": draw(st.booleans())}
    elif path == "/v1/trifocal/decompose":
        body = {"tensor": draw(arrays(3, 3, 3, num=num))}
    elif path == "/v1/trifocal/transfer/lines":
        body = {"tensor": draw(arrays(3, 3, 3, num=num)), "lines_j": draw(batch(n, 3, num=num)),
                "lines_k": draw(batch(n, 3, num=num))}
    elif path == "/v1/trifocal/transfer/points":
        body = {"tensor": draw(arrays(3, 3, 3, num=num)),
                "points_i": draw(batch(n, 3, num=num)), "points_j": draw(batch(n, 3, num=num))}
    else:
        body = {"cameras": draw(batch(3, 3, 4, num=num)),
                "points_1": draw(batch(n, 3, num=num)), "points_2": draw(batch(n, 3, num=num))}
    return path, body


ROUTES = ["/v1/cameras/analyze", "/v1/lines/join", "/v1/lines/meet", "/v1/lines/inner",
          "/v1/fundamental/from-cameras", "/v1/trifocal/from-cameras", "/v1/trifocal/check",
          "/v1/trifocal/check/batch", "/v1/trifocal/decompose", "/v1/trifocal/transfer/lines",
          "/v1/trifocal/transfer/points", "/v1/epipolar/transfer"]


class TestArbitraryFiniteDoubles:
    @pytest.mark.parametrize("path", ROUTES)
    def test_arbitrary_finite_doubles(self, client: TestClient, path: str) -> None:
        @FUZZ
        @given(case=bodies(path))
        def run(case: tuple[str, dict[str, Any]]) -> None:
            _, body = case
            response, out = post(client, path, body, "arbitrary_doubles")
            if response.status_code == 200 and "degeneracies" in out:
                # The undefined items of a transfer say why; the defined ones say nothing.
                values = next(out[k] for k in ("lines_i", "points_k", "points_3") if k in out)
                assert [v is None for v in values] == [d is not None for d in out["degeneracies"]]

        run()


# ---------------------------------------------------------------------------- geometry

# How far from the degenerate configuration: 0 is exactly degenerate (as exact as doubles
# allow), then tiny to clear.
EPS = st.sampled_from([0.0, 0.0, 1e-15, 1e-12, 1e-9, 1e-6, 1e-3, 1e-1])
SCALE = st.sampled_from([1e-300, 1e-150, 1e-20, 1.0, 1.0, 1e20, 1e150, 1e300])
SEED = st.integers(0, 2**32 - 1)


def near_degenerate(**more: Any) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """A test of a configuration ``eps`` from a degenerate one, at every ``scale``: fuzzed by
    Hypothesis over random seeds (and ``more``)."""
    def wrap(test: Callable[..., None]) -> Callable[..., None]:
        fuzzed: Callable[..., None] = FUZZ(given(seed=SEED, eps=EPS, scale=SCALE, **more)(test))
        return fuzzed
    return wrap


def camera_with_centre(rng: np.random.Generator, centre: np.ndarray) -> np.ndarray:
    """A random rank-3 camera P with P centre = 0."""
    c = centre / np.linalg.norm(centre)
    R = rng.normal(size=(3, 4))
    P: np.ndarray = R - np.outer(R @ c, c)
    return P


def random_centres(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    return [np.append(rng.normal(size=3) * 3, 1.0) for _ in range(n)]


def scaled(x: np.ndarray, s: float) -> list[Any]:
    """x with unit largest entry, times s: a homogeneous input at scale s."""
    out: list[Any] = (x / np.max(np.abs(x)) * s).tolist()
    return out


class TestAlmostCoincidentCentres:
    @near_degenerate(view=st.sampled_from([1, 2, 3]))
    def test_almost_coincident_centres(
        self, client: TestClient, seed: int, eps: float, scale: float,
        view: int) -> None:
        rng = np.random.default_rng(seed)
        c1, c3 = random_centres(rng, 2)
        c2 = c1 + eps * np.append(rng.normal(size=3), 0.0)
        P = [camera_with_centre(rng, c) for c in (c1, c2, c3)]
        cams2 = [scaled(P[0], scale), scaled(P[1], scale)]
        cams3 = [scaled(p, scale) for p in P]
        for path, body in (("/v1/fundamental/from-cameras", {"cameras": cams2}),
                           ("/v1/trifocal/from-cameras", {"cameras": cams3, "view": view})):
            response, out = post(client, path, body, "coincident_centres")
            if eps == 0.0:
                assert response.status_code == 422 and out["code"] == "coincident_centres", out
            elif response.status_code == 422:
                assert out["code"] == "coincident_centres", out


def _plane_through(*points: np.ndarray) -> np.ndarray:
    """The plane (or a plane) through the given points of P^3."""
    return np.asarray(np.linalg.svd(np.stack(points))[2][-1])


class TestAlmostCollinearCentres:
    @near_degenerate(t=st.sampled_from([-1.5, 0.3, 0.5, 2.0, 7.0]))
    def test_almost_collinear_centres(self, client: TestClient, seed: int, eps: float, scale: float,
                                      t: float) -> None:
        rng = np.random.default_rng(seed)
        c1, c2 = random_centres(rng, 2)
        c3 = c1 + t * (c2 - c1) + eps * np.append(rng.normal(size=3), 0.0)
        P = [camera_with_centre(rng, c) for c in (c1, c2, c3)]
        X = np.append(rng.normal(size=(4, 3)) * 3, np.ones((4, 1)), axis=1)
        m1, m2 = (X @ P[0].T), (X @ P[1].T)
        body = {"cameras": [scaled(p, scale) for p in P], "points_1": scaled(m1, scale),
                "points_2": scaled(m2, 1.0)}
        response, out = post(client, "/v1/epipolar/transfer", body, "collinear_centres")
        assert response.status_code == 200, out
        if eps == 0.0:
            assert out["points_3"] == [None] * 4, out
            assert out["degeneracies"] == ["collinear_centres"] * 4, out
        for value, code in zip(out["points_3"], out["degeneracies"], strict=True):
            assert (value is None) == (code is not None)
            assert code in (None, "collinear_centres", "trifocal_plane")
        # The tensor of such cameras is still a tensor: from-cameras and check answer it.
        response, out = post(client, "/v1/trifocal/from-cameras",
                             {"cameras": [scaled(p, scale) for p in P]}, "collinear_centres")
        assert response.status_code == 200, out
        response, check = post(client, "/v1/trifocal/check", {"tensor": out["tensor"]},
                               "collinear_centres")
        assert response.status_code == 200


def _projective_close(a: list[float], b: np.ndarray, tol: float) -> bool:
    u, v = np.asarray(a) / np.linalg.norm(a), b / np.linalg.norm(b)
    return bool(min(np.linalg.norm(u - v), np.linalg.norm(u + v)) <= tol)


class TestPointsAlmostOnTheTrifocalPlane:
    @near_degenerate()
    def test_points_almost_on_the_trifocal_plane(self, client: TestClient, seed: int, eps: float,
                                                 scale: float) -> None:
        rng = np.random.default_rng(seed)
        centres = random_centres(rng, 3)
        P = [camera_with_centre(rng, c) for c in centres]
        plane = _plane_through(*centres)
        normal = np.append(plane[:3], 0.0)
        weights = rng.normal(size=(3, 3))
        on_plane = weights @ np.stack([c / np.linalg.norm(c) for c in centres])
        X = on_plane + eps * normal * np.linalg.norm(on_plane, axis=1, keepdims=True)
        m1, m2, m3 = (X @ p.T for p in P)
        body = {"cameras": [scaled(p, 1.0) for p in P], "points_1": scaled(m1, scale),
                "points_2": scaled(m2, scale)}
        response, out = post(client, "/v1/epipolar/transfer", body, "trifocal_plane")
        assert response.status_code == 200, out
        for i, (value, code) in enumerate(zip(out["points_3"], out["degeneracies"], strict=True)):
            if eps == 0.0:
                assert value is None and code == "trifocal_plane", out
            elif value is None:
                assert code == "trifocal_plane", out
            elif eps >= 1e-3:
                assert _projective_close(value, m3[i], 1e-6), (value, m3[i] / np.linalg.norm(m3[i]))


def _tensor_case(rng: np.random.Generator) -> tuple[list[np.ndarray], list[np.ndarray],
                                                     np.ndarray]:
    centres = random_centres(rng, 3)
    P = [camera_with_centre(rng, c) for c in centres]
    C = [np.asarray(optical_centre(p)) for p in P]
    return P, C, np.asarray(tensor_from_cameras(*P))


class TestLinesAlmostEpipolar:
    @near_degenerate(which=st.sampled_from(["view_i", "corresponding"]))
    def test_lines_almost_epipolar(self, client: TestClient, seed: int, eps: float, scale: float,
                                   which: str) -> None:
        """l_j, l_k images of a space line through C_i (Theorem 1.1a), or of two lines of one
        plane through C_j and C_k (1.1b), moved off by eps."""
        rng = np.random.default_rng(seed)
        P, C, T = _tensor_case(rng)
        X = np.append(rng.normal(size=(3, 3)) * 3, np.ones((3, 1)), axis=1)
        off = eps * np.append(rng.normal(size=(3, 3)), np.zeros((3, 1)), axis=1)
        if which == "view_i":
            L = join(np.broadcast_to(C[0] / np.linalg.norm(C[0]), X.shape) + off, X)
            lj = np.einsum("ij,nj->ni", _line_projection(P[1]), L)
            lk = np.einsum("ij,nj->ni", _line_projection(P[2]), L)
        else:
            # Plane through C_j, C_k and X: its images in views j and k.
            Y = X + off
            lj = np.cross(Y @ P[1].T, P[1] @ C[2])
            lk = np.cross(X @ P[2].T, P[2] @ C[1])
        body = {"tensor": scaled(T, scale), "lines_j": scaled(lj, scale),
                "lines_k": scaled(lk, 1.0)}
        response, out = post(client, "/v1/trifocal/transfer/lines", body, "epipolar_lines")
        assert response.status_code == 200, out
        want = "epipolar_lines_of_view_i" if which == "view_i" else "corresponding_epipolar_lines"
        for value, code in zip(out["lines_i"], out["degeneracies"], strict=True):
            assert (value is None) == (code is not None)
            if eps == 0.0:
                assert value is None and code == want, out
            elif code is not None:
                assert code in ("epipolar_lines_of_view_i", "corresponding_epipolar_lines"), out


def _line_projection(P: np.ndarray) -> np.ndarray:
    from app.geometry.camera import line_projection_matrix

    return np.asarray(line_projection_matrix(P))


class TestPointAlmostAtAnEpipole:
    @near_degenerate()
    def test_point_almost_at_an_epipole(self, client: TestClient, seed: int, eps: float,
                                        scale: float) -> None:
        """m_i = e_ij, the image in view i of C_j: its epipolar line in view j vanishes."""
        rng = np.random.default_rng(seed)
        P, C, T = _tensor_case(rng)
        e12 = P[0] @ C[1]
        mi = np.stack([e12 + eps * np.linalg.norm(e12) * rng.normal(size=3) for _ in range(3)])
        mj = rng.normal(size=(3, 3))
        body = {"tensor": scaled(T, scale), "points_i": scaled(mi, scale),
                "points_j": scaled(mj, 1.0)}
        response, out = post(client, "/v1/trifocal/transfer/points", body, "epipole")
        assert response.status_code == 200, out
        for value, code in zip(out["points_k"], out["degeneracies"], strict=True):
            assert (value is None) == (code is not None)
            if eps == 0.0:
                assert value is None and code == "point_on_epipolar_line", out
            elif code is not None:
                assert code == "point_on_epipolar_line", out


class TestTensorsOfNearDegenerateCameras:
    @near_degenerate(kind=st.sampled_from(["coincident", "collinear"]))
    def test_tensors_of_near_degenerate_cameras(self, client: TestClient, seed: int, eps: float,
                                                scale: float, kind: str) -> None:
        """check, check/batch and decompose on tensors of almost degenerate camera triples."""
        rng = np.random.default_rng(seed)
        c1, c2 = random_centres(rng, 2)
        step = eps * np.append(rng.normal(size=3), 0.0)
        c3 = (c1 + step) if kind == "coincident" else (c1 + 0.5 * (c2 - c1) + step)
        P = np.stack([camera_with_centre(rng, c) for c in (c1, c2, c3)])
        T = scaled(np.asarray(tensor_from_cameras(*P)), scale)
        if not np.any(T):
            return
        response, out = post(client, "/v1/trifocal/check", {"tensor": T}, "degenerate_tensors")
        assert response.status_code == 200 or out["code"] == "zero_vector", out
        if response.status_code == 200:
            assert 0.0 <= out["distance"] <= 1.0
        post(client, "/v1/trifocal/check/batch", {"tensors": [T, T]}, "degenerate_tensors")
        post(client, "/v1/trifocal/decompose", {"tensor": T}, "degenerate_tensors")


class TestAnswersDoNotDependOnTheScale:
    @FUZZ
    @given(case=st.one_of(bodies(), bodies(num=tame)),
           factor=st.sampled_from([1e-300, 1e300, -1.0, 1e-150]))
    def test_answers_do_not_depend_on_the_scale(
        self, client: TestClient, case: tuple[str, dict[str, Any]],
        factor: float) -> None:
        """Homogeneous inputs: a body and the same body times a factor get the same status (and
        the same code when refused)."""
        path, body = case
        first, out = post(client, path, body, "scale_invariance")
        big = json.loads(json.dumps(body))
        # (its `distance` flag is a boolean, so not counted)
        numbers = body_numbers(body)
        top = max((abs(x) for x in numbers), default=0.0)
        least = min((abs(x) for x in numbers if x), default=top)
        if top == 0.0:
            return
        # every x times a power of two 2^e (exact: the same projective objects), and by the
        # sign of factor: the largest becomes about |factor|, or as near it as keeps the least
        # non-zero one a normal double (below, its digits would be lost: another input).
        # 2^e is applied by ldexp, so that no intermediate factor overflows or underflows.
        span = top / least
        size = min(max(abs(factor), 1e-290 * span), 1e300)
        if size < 1e-290 * span:
            return  # no scale keeps every number a normal double
        e = math.frexp(size)[1] - math.frexp(top)[1]
        for key, value in big.items():
            if key not in ("view", "tolerance", "distance"):
                big[key] = _scale(value, e, math.copysign(1.0, factor))
        again, out2 = post(client, path, big, "scale_invariance")
        assert again.status_code == first.status_code, (out, out2)
        if first.status_code == 422:
            assert out2["code"] == out["code"], (out, out2)




def _scale(x: Any, e: int, sign: float) -> Any:
    if isinstance(x, list):
        return [_scale(v, e, sign) for v in x]
    return sign * math.ldexp(float(x), e)


# ---------------------------------------------------------------------------- round trips


def _close_up_to_scale(a: Any, b: Any, tol: float) -> bool:
    """a and b proportional (any non-zero factor, sign included), relative to their norms."""
    u, v = np.ravel(np.asarray(a, float)), np.ravel(np.asarray(b, float))
    u, v = u / np.linalg.norm(u), v / np.linalg.norm(v)
    return bool(min(np.linalg.norm(u - v), np.linalg.norm(u + v)) <= tol)


CAMERA_KIND = st.sampled_from(["general", "affine", "near-affine"])


def _cameras(rng: np.random.Generator, kind: str) -> list[np.ndarray]:
    P = [camera_with_centre(rng, c) for c in random_centres(rng, 3)]
    if kind != "general":
        # Theta = (0, 0, 0, 1) (affine, Prop. 12), or nearly so.
        for p in P:
            p[2] = [0.0, 0.0, 0.0, 1.0]
            if kind == "near-affine":
                p[2, :3] = 1e-9 * rng.normal(size=3)
    return P


class TestTensorCheckDecomposeRoundTrip:
    @FUZZ
    @given(seed=SEED, scale=SCALE, kind=CAMERA_KIND)
    def test_tensor_check_decompose_round_trip(self, client: TestClient, seed: int, scale: float,
                                               kind: str) -> None:
        """The tensor of three cameras is trifocal; its canonical cameras give it back; points
        and lines transfer to their true images."""
        rng = np.random.default_rng(seed)
        P = _cameras(rng, kind)
        r, made = post(client, "/v1/trifocal/from-cameras",
                       {"cameras": [scaled(p, scale) for p in P]}, "round_trip")
        assert r.status_code == 200, made
        T = made["tensor"]
        assert _close_up_to_scale(T, tensor_from_cameras(*P), 1e-9)

        r, check = post(client, "/v1/trifocal/check", {"tensor": scaled(np.asarray(T), scale)},
                        "round_trip")
        assert r.status_code == 200, check
        assert check["is_trifocal"] and check["distance"] <= 1e-8, check["distance"]
        assert check["theorem5"]["satisfied"], check["theorem5"]

        r, dec = post(client, "/v1/trifocal/decompose", {"tensor": scaled(np.asarray(T), scale)},
                      "round_trip")
        assert r.status_code == 200, dec
        r, again = post(client, "/v1/trifocal/from-cameras", {"cameras": dec["cameras"]},
                        "round_trip")
        assert r.status_code == 200, again
        assert _close_up_to_scale(again["tensor"], T, 1e-7)

        X = np.append(rng.normal(size=(4, 3)) * 3, np.ones((4, 1)), axis=1)
        m = [X @ p.T for p in P]
        r, pts = post(client, "/v1/trifocal/transfer/points",
                      {"tensor": T, "points_i": scaled(m[0], scale), "points_j": scaled(m[1], 1.0)},
                      "round_trip")
        assert r.status_code == 200, pts
        for got, want in zip(pts["points_k"], m[2], strict=True):
            assert got is not None and _close_up_to_scale(got, want, 1e-6), (got, want)

        L = join(X[:2], X[2:])
        li, lj, lk = (np.einsum("ij,nj->ni", _line_projection(p), L) for p in P)
        r, lines = post(client, "/v1/trifocal/transfer/lines",
                        {"tensor": T, "lines_j": scaled(lj, scale), "lines_k": scaled(lk, 1.0)},
                        "round_trip")
        assert r.status_code == 200, lines
        for got, want in zip(lines["lines_i"], li, strict=True):
            assert got is not None and _close_up_to_scale(got, want, 1e-6), (got, want)
