"""Hartley's normalisation, one similarity per view (Hartley & Zisserman, section 4.4.4).

Every estimator works in coordinates where each view's measured points have their centroid at
the origin and a mean distance of sqrt(2) from it: the linear system's entries are then all of
order one and its condition number says something about the configuration, not about the
pixel origin (docs/conventions.md §4: any origin and axes). The map of view v is the similarity

    H_v = [[s_v, 0, -s_v c_x], [0, s_v, -s_v c_y], [0, 0, 1]],

so a point goes to ``H_v m``, a line to ``H_v^-T l`` (incidence ``l.m = 0`` is kept), and a
distance in view v's normalised coordinates is ``s_v`` times the distance in pixels.

The tensor follows from the line transfer of docs/conventions.md §1, ``l_1[n] = l_2^T T[n] l_3``:
with ``l_v = H_v^T l'_v``,

    T'[p] = sum_n (H_1^-T)[p, n] H_2 T[n] H_3^T,      T[n] = sum_p H_1[p, n] H_2^-1 T'[p] H_3^-T.

Cameras ``P'_v = H_v P_v`` of the normalised images go back to pixels as ``H_v^-1 P'_v G`` with
the world change ``G = diag(H_1, 1)``, which keeps the first camera ``[I|0]`` when ``P'_1`` is;
a change of world coordinates leaves the tensor unchanged up to scale.

Which measurements set the centroid and the scale: the points of the point triplets and the end
points of the segments; for homogeneous lines (no end points), the foot of the perpendicular
from the pixel origin to each line. A view with no usable position (every line through the
origin, or at infinity) keeps the identity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._arrays import Array
from ..errors import GeometryError

SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class Normalisation:
    """The three similarities of one estimation problem and their use.

    ``H``: shape (3, 3, 3), ``H[v]`` maps view v's pixels to its normalised coordinates;
    ``H_inv`` its inverse; ``scale``: shape (3,), ``s_v`` (normalised distance = s_v * pixels).
    """

    H: Array
    H_inv: Array
    scale: Array

    def points(self, x: Array) -> Array:
        """Inhomogeneous points, shape (..., 3, 2) (view axis second to last), normalised."""
        s = self.scale
        c = self.H[:, :2, 2]                                   # -s c
        out: Array = x * s[:, None] + c
        return out

    def points_h(self, x: Array) -> Array:
        """Inhomogeneous points (..., 3, 2) -> normalised homogeneous points (..., 3, 3)."""
        p = self.points(x)
        return np.concatenate([p, np.ones(p.shape[:-1] + (1,))], axis=-1)

    def points_to_pixels(self, x: Array) -> Array:
        """Normalised inhomogeneous points (..., 3, 2) back to pixels."""
        out: Array = (x - self.H[:, :2, 2]) / self.scale[:, None]
        return out

    def lines(self, l: Array) -> Array:  # noqa: E741
        """Homogeneous lines (..., 3, 3) -> ``H_v^-T l`` per view, each of unit norm."""
        out = np.einsum("vba,...vb->...va", self.H_inv, l)     # (H^-T l)_a = sum_b Hinv[b,a] l_b
        n = np.sqrt(np.einsum("...a,...a->...", out, out))[..., None]
        res: Array = out / np.where(n == 0, 1.0, n)
        return res

    def segments(self, seg: Array) -> Array:
        """Segments (..., 3, 4) as end points (x, y, x', y') -> the same in normalised coords."""
        s = self.scale[:, None]
        c = np.tile(self.H[:, :2, 2], 2)
        out: Array = seg * s + c
        return out

    def tensor_to_normalised(self, T: Array) -> Array:
        """Tensor (..., 3, 3, 3) of pixel coordinates -> that of normalised coordinates."""
        out: Array = np.einsum("np,ua,...nab,vb->...puv", self.H_inv[0], self.H[1], T,
                               self.H[2])
        return out

    def tensor_to_pixels(self, Tn: Array) -> Array:
        """Tensor (..., 3, 3, 3) of normalised coordinates -> that of pixels (as above)."""
        out: Array = np.einsum("pn,ua,...pab,vb->...nuv", self.H[0], self.H_inv[1], Tn,
                               self.H_inv[2])
        return out

    def cameras_to_pixels(self, Pn: Array) -> Array:
        """Cameras (..., 3, 3, 4) of the normalised images -> of the pixels, ``H_v^-1 P'_v G``.

        With ``P'_1 = [I|0]`` the first camera comes back as ``[I|0]``.
        """
        G = np.zeros((4, 4))
        G[:3, :3] = self.H[0]
        G[3, 3] = 1.0
        out: Array = np.einsum("vab,...vbc,cd->...vad", self.H_inv, Pn, G)
        return out

    def cameras_to_normalised(self, P: Array) -> Array:
        """Cameras (..., 3, 3, 4) of the pixels -> ``H_v P_v G^-1``, the inverse of the above."""
        Gi = np.zeros((4, 4))
        Gi[:3, :3] = self.H_inv[0]
        Gi[3, 3] = 1.0
        out: Array = np.einsum("vab,...vbc,cd->...vad", self.H, P, Gi)
        return out


def _similarities(xy: Array, ok: Array) -> tuple[Array, Array, Array]:
    """Hartley's similarities (3, 3, 3), their inverses and scales (3,) of the three views
    from their positions xy (3, K, 2), those where ``ok`` (3, K): arithmetic over the views;
    the identity for a view with none."""
    count = np.maximum(ok.sum(axis=1), 1)
    if not ok.all():
        xy = np.where(ok[..., None], xy, 0.0)
    # positions near the ends of the exponent range: centroid and spread of the positions
    # scaled by a power of two (exact), so that neither the sums nor the squares overflow
    _, exponent = np.frexp(np.abs(xy).max(axis=(1, 2), initial=0.0))
    xs = np.ldexp(xy, -exponent[:, None, None])
    with np.errstate(over="ignore"):
        f = np.ldexp(1.0, -exponent)   # positions of at most 2^-1024: 1 / f is not finite
    # the sums over the positions by einsum and over (x, y) as one addition: numpy's
    # reductions over an axis of 2 or beside one walk it an element at a time (at K = 2,000
    # these two lines took 190 us, now 45; the same sums in the same order)
    c = np.einsum("vkc->vc", xs) / count[:, None]
    dev = (xs - c[:, None]) ** 2
    spread = np.sqrt(dev[..., 0] + dev[..., 1])
    d = np.where(ok, spread, 0.0).sum(axis=1) / count
    # all positions at one place (or none): only the translation is defined, keep the scale
    flat = ~(d > 0)
    if flat.any():
        f, d = np.where(flat, 1.0, f), np.where(flat, SQRT2, d)
        c = np.where(flat[:, None], xy.sum(axis=1) / count[:, None], c)
    # s = SQRT2 / (d / f): the map of a pixel p is (p f - c) SQRT2 / d
    s = SQRT2 * f / d
    H, Hi = np.zeros((3, 3, 3)), np.zeros((3, 3, 3))
    H[:, 0, 0] = H[:, 1, 1] = s
    H[:, :2, 2] = -SQRT2 * c / d[:, None]
    Hi[:, 0, 0] = Hi[:, 1, 1] = 1 / s
    Hi[:, :2, 2] = c / f[:, None]
    H[:, 2, 2] = Hi[:, 2, 2] = 1.0
    return H, Hi, s


def _line_feet(lines: Array) -> Array:
    """Foot of the perpendicular from the origin to each line, shape (M, 3, 3) -> (M, 3, 2);
    rows are NaN where the line has no such finite point (through the origin or at infinity)."""
    a, b, c = lines[..., 0], lines[..., 1], lines[..., 2]
    n2 = a * a + b * b
    ok = (n2 > 1e-24 * (n2 + c * c)) & (np.abs(c) > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.stack([-a * c / n2, -b * c / n2], axis=-1)
    out: Array = np.where(ok[..., None], f, np.nan)
    return out


def normalisation(points: Array | None = None, lines: Array | None = None,
                  segments: Array | None = None) -> Normalisation:
    """Hartley's normalisation of each view from the measurements of one problem.

    Parameters
    ----------
    points : array, shape (N, 3, 2), optional
        Point triplets in pixels.
    lines : array, shape (M, 3, 3), optional
        Homogeneous line triplets (pixel coordinates).
    segments : array, shape (K, 3, 4), optional
        Segment triplets, end points (x, y, x', y') in pixels.
    """
    parts: list[Array] = []
    if points is not None and len(points):
        parts.append(np.asarray(points, dtype=np.float64))
    if segments is not None and len(segments):
        s = np.asarray(segments, dtype=np.float64)
        parts += [s[..., :2], s[..., 2:]]
    if parts:
        xy = np.concatenate([p.transpose(1, 0, 2) for p in parts], axis=1)
        ok = np.ones(xy.shape[:2], dtype=bool)
    elif lines is not None and len(lines):
        xy = _line_feet(np.asarray(lines, dtype=np.float64)).transpose(1, 0, 2)
        ok = np.isfinite(xy).all(axis=2)
    else:
        xy, ok = np.zeros((3, 0, 2)), np.zeros((3, 0), dtype=bool)
    H, Hi, scale = _similarities(xy, ok)
    finite = np.isfinite(scale) & np.isfinite(H).all(axis=(1, 2)) & np.isfinite(Hi).all(axis=(1, 2))
    if not finite.all():
        v = int(np.argmin(finite))
        raise GeometryError(
            f"the coordinates of view {v + 1} are too near the ends of the floating-point "
            "range to be normalised (Hartley's similarity overflows)",
            code="non_finite_result")
    return Normalisation(H=H, H_inv=Hi, scale=scale)
