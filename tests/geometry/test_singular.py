"""The singular values of one camera in plain Python (``_singular.singular_values``) and the
collinearity screen of three unit centres (``trifocal._not_collinear``) against
np.linalg.svd: equal to 1e-12 (the bound they keep is AGREEMENT, 1e-13) where they answer,
leaving the answer to np.linalg.svd where they must, and the decisions of the single-item
paths (rank, collinear centres) always those of np.linalg.svd."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from decimal import Decimal, localcontext
from fractions import Fraction

import numpy as np
import pytest

from app.geometry import three_views, two_views
from app.geometry import trifocal as tri
from app.geometry import two_view as tv
from app.geometry._arrays import as_array
from app.geometry._singular import AGREEMENT, singular_values
from app.geometry.camera import RANK_TOL
from app.geometry.trifocal import (
    COLLINEAR_TOL,
    _not_collinear,
    _three_views_scalar,
    trifocal_from_cameras,
)
from app.geometry.two_view import (
    PAIR_OFFSETS,
    camera_pair_scalar,
    camera_pairs,
    centre_of_flat,
    conditioned_floats,
    join_minors_flat,
    size_or_one,
)


def _fast(P: np.ndarray) -> tuple[float, float, float] | None:
    """singular_values of the camera P conditioned, from its minors as the paths give them."""
    conditioned = conditioned_floats([P.tolist()], 1)
    assert conditioned is not None
    p = conditioned[0]
    m = [join_minors_flat(p, i, p, j) for i, j in PAIR_OFFSETS]
    return singular_values(p, m, centre_of_flat(p, m[2]))


def _lapack(P: np.ndarray) -> np.ndarray:
    conditioned = conditioned_floats([P.tolist()], 1)
    assert conditioned is not None
    return np.linalg.svd(np.array(conditioned[0]).reshape(3, 4), compute_uv=False)


def _with_values(rng: np.random.Generator, s: list[float]) -> np.ndarray:
    """A 3x4 matrix with singular values s, random singular vectors."""
    u, _, vt = np.linalg.svd(rng.normal(size=(3, 4)), full_matrices=False)
    return np.asarray(u @ np.diag(s) @ vt)


def _krt(rng: np.random.Generator, focal: float) -> np.ndarray:
    K = np.array([[focal, 0.0, rng.uniform(0.2, 0.4) * focal],
                  [0.0, focal, rng.uniform(0.15, 0.3) * focal], [0.0, 0.0, 1.0]])
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    return np.asarray(K @ np.c_[R, rng.normal(size=3) * [1.0, 1.0, 5.0]])


def _affine(rng: np.random.Generator) -> np.ndarray:
    P = rng.normal(size=(3, 4))
    P[2, :3] = 0.0
    return P


KINDS: dict[str, Callable[[np.random.Generator], np.ndarray]] = {
    "normal": lambda rng: rng.normal(size=(3, 4)),
    "scaled": lambda rng: rng.normal(size=(3, 4)) * 10.0 ** rng.integers(-120, 120),
    "uniform": lambda rng: rng.uniform(-1.0, 1.0, size=(3, 4)),
    "integers": lambda rng: rng.integers(-3, 4, size=(3, 4)).astype(float),
    "affine": _affine,
    "krt_1e3": lambda rng: _krt(rng, 1e3),
    "krt_2": lambda rng: _krt(rng, 2.0),
    "graded": lambda rng: _with_values(rng, [1.0, 10.0 ** -rng.uniform(0, 1),
                                             10.0 ** -rng.uniform(0, 3)]),
    "close": lambda rng: _with_values(rng, list(rng.permutation(
        [1.0, 1.0 + 10.0 ** -rng.uniform(0, 8), rng.uniform(0.05, 1.0)]))),
    "nearly_rank_2": lambda rng: _with_values(rng, [1.0, 0.5, 10.0 ** -rng.uniform(8, 16)]),
}


def _samples(seed: int, n: int) -> Iterator[tuple[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    for _ in range(n):
        for name, make in KINDS.items():
            yield name, make(rng)


def _assert_agrees(got: tuple[float, float, float], want: np.ndarray) -> None:
    for x, y in zip(got, want.tolist(), strict=True):
        assert abs(x - y) <= 1e-12 * y
    assert abs(got[0] / got[2] - want[0] / want[2]) <= 1e-12 * (want[0] / want[2])


@pytest.mark.parametrize("seed", range(3))
def test_values_agree_with_lapack_where_given(seed: int) -> None:
    given = dict.fromkeys(KINDS, 0)
    for name, P in _samples(seed, 300):
        got, want = _fast(P), _lapack(P)
        if got is not None:
            given[name] += 1
            _assert_agrees(got, want)
            assert type(got[0]) is float
    # the requests' kind of camera nearly always; what needs LAPACK never (see below)
    assert given["normal"] >= 280 and given["scaled"] >= 280 and given["uniform"] >= 280
    assert given["nearly_rank_2"] == 0 and given["krt_1e3"] == 0


def _exact_squares(P: np.ndarray) -> list[Decimal]:
    """The squared singular values of the float matrix P, to 50 digits: its characteristic
    polynomial in rational arithmetic, the roots by bisection between its critical points."""
    A = [[Fraction(x) for x in row] for row in P.tolist()]
    G = [[sum(A[i][k] * A[j][k] for k in range(4)) for j in range(3)] for i in range(3)]
    c2 = G[0][0] + G[1][1] + G[2][2]
    c1 = sum(G[i][i] * G[j][j] - G[i][j] ** 2 for i, j in ((0, 1), (0, 2), (1, 2)))
    c0 = (G[0][0] * (G[1][1] * G[2][2] - G[1][2] ** 2)
          - G[0][1] * (G[0][1] * G[2][2] - G[1][2] * G[0][2])
          + G[0][2] * (G[0][1] * G[1][2] - G[1][1] * G[0][2]))
    with localcontext() as ctx:
        ctx.prec = 60
        C2, C1, C0 = (Decimal(c.numerator) / Decimal(c.denominator) for c in (c2, c1, c0))

        def f(x: Decimal) -> Decimal:
            return ((x - C2) * x + C1) * x - C0

        r = max(C2 * C2 - 3 * C1, Decimal(0)).sqrt()
        a, b = (C2 - r) / 3, (C2 + r) / 3             # f' = 0: a root in each interval
        out = []
        for lo, hi in ((b, C2), (a, b), (Decimal(0), a)):
            rising = f(hi) > f(lo)
            for _ in range(200):
                mid = (lo + hi) / 2
                if (f(mid) > 0) == rising:
                    hi = mid
                else:
                    lo = mid
            out.append((lo + hi) / 2)
        return out


def test_values_are_within_agreement_of_the_exact_ones() -> None:
    # the bound held against the exact singular values, which LAPACK's then approach
    checked = 0
    for _, P in _samples(7, 12):
        got = _fast(P)
        if got is None:
            continue
        conditioned = conditioned_floats([P.tolist()], 1)
        assert conditioned is not None
        exact = _exact_squares(np.array(conditioned[0]).reshape(3, 4))
        for x, square in zip(got, exact, strict=True):
            y = float(square.sqrt())
            assert abs(x - y) <= AGREEMENT * y
        checked += 1
    assert checked >= 60


def test_lapack_decides_where_it_must() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        # sigma_1 / sigma_3 beyond 57: LAPACK's own error (16u sigma_1 at most) could exceed
        # AGREEMENT on sigma_3
        assert _fast(_with_values(rng, [1.0, rng.uniform(0.02, 1.0), 1 / rng.uniform(57, 1e6)]
                                  )) is None
        assert _fast(_krt(rng, 1e3)) is None
        # two singular values within 1e-6 of each other: the roots of the cubic are not
        # determined closely enough by its coefficients
        a, b = rng.uniform(0.1, 1.0, size=2)
        close = 1.0 + 1e-6 * rng.uniform(-1, 1)
        assert _fast(_with_values(rng, [1.0, close, a])) is None
        assert _fast(_with_values(rng, [1.0, b, b * close])) is None
        # rank 2, nearly or exactly
        assert _fast(_with_values(rng, [1.0, a, 10.0 ** -rng.uniform(9, 20)])) is None
        P = rng.normal(size=(3, 4))
        P[2] = a * P[0] - b * P[1]
        assert _fast(P) is None
    for P in (np.eye(3, 4), np.c_[np.eye(3), rng.normal(size=3)], np.zeros((3, 4))):
        assert _fast(P) is None                           # equal singular values, zero


def _straddling_rank_tol(rng: np.random.Generator) -> np.ndarray:
    return _with_values(rng, [1.0, rng.uniform(0.1, 1.0), RANK_TOL * 10.0 ** rng.uniform(-1, 1)])


def test_the_rank_decision_is_lapacks() -> None:
    rng = np.random.default_rng(5)
    outcomes = set()
    for n in range(200):
        P = rng.normal(size=(3, 3, 4))
        P[n % 3] = _straddling_rank_tol(rng)
        deficient = [bool(s[2] <= RANK_TOL * s[0]) for s in map(_lapack, P)]
        outcomes.add(deficient[n % 3])
        assert _fast(P[n % 3]) is None
        assert (camera_pair_scalar(P[:2].tolist()) is None) == any(deficient[:2])
        assert (_three_views_scalar(P.tolist(), 1) is None) == any(deficient)
    assert outcomes == {False, True}                     # both sides of RANK_TOL


def _triple(rng: np.random.Generator, offset: float) -> np.ndarray:
    """Cameras whose centres are off a line by ``offset`` (relative), at any scale."""
    c = [rng.normal(size=3) for _ in range(2)]
    t = rng.uniform(-2.0, 3.0)
    c.append(c[0] + t * (c[1] - c[0]) + offset * rng.normal(size=3))
    P = np.stack([rng.normal(size=(3, 3)) @ np.c_[np.eye(3), -x] for x in c])
    return np.asarray(P * 10.0 ** rng.uniform(-100, 100, size=(3, 1, 1)))


def _unit_centres(P: np.ndarray) -> list[list[float]]:
    flat = conditioned_floats(P.tolist(), 3)
    assert flat is not None
    out = []
    for Q in flat:
        c = centre_of_flat(Q, join_minors_flat(Q, 0, Q, 4))
        out.append([x / size_or_one(c) for x in c])
    return out


def test_the_collinearity_decision_is_lapacks() -> None:
    rng = np.random.default_rng(8)
    screened, outcomes = 0, set()
    for n in range(400):
        P = _triple(rng, 10.0 ** rng.uniform(-14, -4) if n % 4 else rng.uniform(0.1, 1.0))
        Cu = _unit_centres(P)
        s = np.linalg.svd(np.array(Cu), compute_uv=False)
        if _not_collinear(Cu):                    # never within 1e3 of COLLINEAR_TOL
            assert s[2] > 1e3 * COLLINEAR_TOL * s[0]
            screened += 1
        elif n % 4 == 0:
            pytest.fail("well apart centres left to LAPACK")
        got = _three_views_scalar(P.tolist(), 1 + n % 3)
        want = trifocal_from_cameras(P, 1 + n % 3)                  # an array: LAPACK's
        assert got is not None
        outcomes.add(bool(want.collinear))
        assert bool(got.collinear) == bool(want.collinear)
        assert got.coincident.tolist() == np.asarray(want.coincident).tolist()
        np.testing.assert_allclose(got.condition, want.condition, rtol=1e-12)
    assert 100 <= screened < 400 and outcomes == {False, True}   # both sides of COLLINEAR_TOL


def test_random_triples_are_screened() -> None:
    rng = np.random.default_rng(9)
    assert all(_not_collinear(_unit_centres(rng.normal(size=(3, 3, 4)))) for _ in range(500))


def test_where_lapack_decides_the_paths_are_todays_bit_for_bit(
        monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(10)
    cases = [rng.normal(size=(3, 3, 4)), np.stack([np.eye(3, 4)] * 3) + 0.1 * np.stack(
        [np.zeros((3, 4)), rng.normal(size=(3, 4)), rng.normal(size=(3, 4))])]
    cases.append(np.stack([_krt(rng, 1e3) for _ in range(3)]))
    cases.append(_triple(rng, 1e-11))
    for forced in (False, True):
        if forced:                                    # nothing answered in plain Python
            monkeypatch.setattr(tv, "singular_values", lambda *args: None)
            monkeypatch.setattr(tri, "singular_values", lambda *args: None)
        for P in cases:
            conditioned = conditioned_floats(P.tolist(), 3)
            assert conditioned is not None
            s = np.linalg.svd(np.array(conditioned).reshape(3, 3, 4), compute_uv=False)
            if forced or any(_fast(Q) is None for Q in P[:2]):
                pair = camera_pair_scalar(P[:2].tolist())
                assert pair is not None
                np.testing.assert_array_equal(pair.singular, s[:2])
                want = camera_pairs(as_array(P[:2], (2, 3, 4), "cameras")).singular
                np.testing.assert_array_equal(pair.singular, want)
            if (forced or any(_fast(Q) is None for Q in P)
                    or not _not_collinear(_unit_centres(P))):
                got = _three_views_scalar(P.tolist(), 2)
                assert got is not None
                np.testing.assert_array_equal(got.condition, s[:, 0] / s[:, 2])
                np.testing.assert_array_equal(got.condition, trifocal_from_cameras(P, 2).condition)


def test_the_routes_report_lapacks_condition_numbers() -> None:
    rng = np.random.default_rng(12)
    for n in range(60):
        P = rng.normal(size=(3, 3, 4)) if n % 3 else np.stack([_krt(rng, 1e3) for _ in "ijk"])
        a, b = three_views(P.tolist()).diagnostics.condition, three_views(P).diagnostics.condition
        assert a == pytest.approx(b, rel=1e-12, abs=0.0)
        a, b = two_views(P[:2].tolist()).diagnostics, two_views(P[:2]).diagnostics
        assert a.condition == pytest.approx(b.condition, rel=1e-12, abs=0.0)
        assert a.warnings == b.warnings
