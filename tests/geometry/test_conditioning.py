"""Conditioned coordinates (app/geometry/conditioning.py): the tensor's transformation rule
against eq. 22 on transformed cameras, its lines and points, and the image-size transform."""

from __future__ import annotations

import numpy as np
import pytest

from app.geometry import conditioning as cond
from app.geometry.errors import DegenerateConfigurationError, InvalidInputError
from app.geometry.transfer import transfer_lines
from app.geometry.trifocal import trifocal_from_cameras
from tests.geometry.helpers import assert_proportional, det4_tensor, proportional_error

ORDERS = {1: (0, 1, 2), 2: (1, 2, 0), 3: (2, 0, 1)}


def random_homographies(rng: np.random.Generator, n: int = 3) -> np.ndarray:
    """Well-conditioned, otherwise random homographies (n, 3, 3)."""
    return np.eye(3) + 0.4 * rng.normal(size=(n, 3, 3))


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("view", [1, 2, 3])
def test_rule_is_eq_22_of_the_transformed_cameras(seed: int, view: int) -> None:
    rng = np.random.default_rng(seed)
    P, H = rng.normal(size=(3, 3, 4)), random_homographies(rng)
    i, j, k = ORDERS[view]
    T = trifocal_from_cameras(P, view).tensor
    HP = cond.transform_cameras(P, H)
    want = det4_tensor(HP[i], HP[j], HP[k])
    got = cond.transform_tensor(T, H[[i, j, k]])
    assert_proportional(got, want, ncore=3, tol=1e-10)
    # the views in another order are another tensor: the rule is not symmetric in them
    assert proportional_error(cond.transform_tensor(T, H[[j, i, k]]), want, 3) > 1e-3


def test_h_i_must_act_by_its_inverse_transpose() -> None:
    rng = np.random.default_rng(11)
    P, H = rng.normal(size=(3, 3, 4)), random_homographies(rng)
    T = trifocal_from_cameras(P, 1).tensor
    HP = cond.transform_cameras(P, H)
    want = det4_tensor(*HP)
    wrong = np.einsum("an,uj,njk,vk->auv", H[0], H[1], T, H[2])
    assert proportional_error(wrong, want, 3) > 1e-3


def test_line_transfer_commutes_with_the_transforms() -> None:
    rng = np.random.default_rng(2)
    P, H = rng.normal(size=(3, 3, 4)), random_homographies(rng)
    T = trifocal_from_cameras(P, 1).tensor
    lj, lk = rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    li = transfer_lines(T / np.linalg.norm(T), lj, lk).values
    Tc = cond.transform_tensor(T, H)
    lic = transfer_lines(Tc / np.linalg.norm(Tc), cond.transform_lines(lj, H[1]),
                         cond.transform_lines(lk, H[2])).values
    assert_proportional(lic, cond.transform_lines(li, H[0]), tol=1e-10)
    # incidence is kept: l'.m' = l.m
    m = rng.normal(size=(20, 3))
    np.testing.assert_allclose(np.sum(cond.transform_lines(lj, H[1])
                                      * cond.transform_points(m, H[1]), axis=-1),
                               np.sum(lj * m, axis=-1), rtol=1e-10, atol=1e-12)


def test_batch_is_a_loop_and_the_inverse_undoes() -> None:
    rng = np.random.default_rng(4)
    T, H = rng.normal(size=(6, 3, 3, 3)), np.stack([random_homographies(rng) for _ in range(6)])
    batch = cond.transform_tensor(T, H)
    for n in range(6):
        np.testing.assert_allclose(batch[n], cond.transform_tensor(T[n], H[n]), rtol=1e-13,
                                   atol=1e-13)
    back = cond.transform_tensor(batch, cond.inverse(H))
    assert_proportional(back, T, ncore=3, tol=1e-10)


def test_image_size_transform_centres_and_scales() -> None:
    w, h = 768.0, 576.0
    (H,) = cond.from_image_sizes([[w, h]])
    x, y = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    m = cond.transform_points(np.stack([x, y, np.ones_like(x)], axis=-1).reshape(-1, 3), H)
    m = m / m[:, 2:]                      # H is scaled to unit norm: the same homography
    np.testing.assert_allclose(m[:, :2].mean(axis=0), 0, atol=1e-12)
    rms = np.sqrt(np.mean(np.sum(m[:, :2] ** 2, axis=1)))
    assert rms == pytest.approx(np.sqrt(2), rel=1e-5)


@pytest.mark.parametrize("sizes, words", [
    ([[0, 576]], "finite and > 0"), ([[768, np.inf]], "finite and > 0"),
    ([[768, 576, 1]], "(width, height) pairs"),
])
def test_bad_sizes_are_refused(sizes: list[list[float]], words: str) -> None:
    with pytest.raises(InvalidInputError, match=words.replace("(", r"\(").replace(")", r"\)")):
        cond.from_image_sizes(sizes)


def test_singular_transforms_are_refused() -> None:
    H = np.stack([np.eye(3), np.eye(3), np.diag([1.0, 1.0, 0.0])])
    with pytest.raises(DegenerateConfigurationError, match="singular or nearly so"):
        cond.validate_transforms(H)
    with pytest.raises(DegenerateConfigurationError, match="singular or nearly so"):
        cond.validate_transforms(np.zeros((3, 3)))
    # absurd sizes give a transform too ill-conditioned to help: refused, never inf or NaN
    with pytest.raises(DegenerateConfigurationError, match="singular or nearly so"):
        cond.from_image_sizes([[1e308, 1.0]])


@pytest.mark.parametrize("scale", [1e-300, 1.0, 1e300])
def test_any_scale_of_a_transform_is_the_same_transform(scale: float) -> None:
    H = random_homographies(np.random.default_rng(8), 1)[0]
    np.testing.assert_allclose(cond.validate_transforms(scale * H),
                               cond.validate_transforms(H), rtol=1e-12)
    sizes = cond.from_image_sizes([[640.0, 480.0], [1e-3, 2e-3], [1e9, 1e9]])
    assert np.all(np.isfinite(sizes))
    with pytest.raises(InvalidInputError, match="3x3 matrices"):
        cond.validate_transforms(np.eye(4))
    with pytest.raises(InvalidInputError, match="finite"):
        cond.validate_transforms(np.full((3, 3), np.nan))
