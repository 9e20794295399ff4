"""One entry point per service operation: validate, compute, and describe what was met.

These are what the HTTP routers call. Each validates its raw input once, computes with the
modules of this package, and returns arrays together with ``Diagnostics`` in plain data, so
that the HTTP layer only translates.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from . import camera as cam
from . import conditioning as cond
from . import lines as pl
from ._arrays import (
    SMALL,
    Array,
    as_array,
    condition,
    every,
    norm,
    some,
    unit,
    validated_unit_pair,
)
from .camera import optical_centre
from .constraints import (
    DEFAULT_TOLERANCE,
    THEOREM_FAMILIES,
    AlgebraicCheck,
    check_algebraic,
    theorem_detail,
)
from .decompose import Decomposition, decompose, null_lines, tensors_of_other_views
from .errors import (
    DEGENERACY_NAMES,
    DeadlineExceeded,
    DegenerateConfigurationError,
    InvalidInputError,
)
from .manifold import Projection, nearest_trifocal
from .transfer import (
    Transfer,
    epipolar_transfer,
    transfer_lines,
    transfer_lines_scalar,
    transfer_points,
)
from .trifocal import (
    ThreeViews,
    pairs_coincide,
    trifocal_from_cameras,
    validate_camera_triples,
    validate_tensor,
    validate_vectors,
)
from .two_view import camera_pairs

PAIR_NAMES = ("(1, 2)", "(1, 3)", "(2, 3)")


@dataclass
class Diagnostics:
    """What a response says besides its result: condition numbers, degenerate cases, warnings."""

    condition: dict[str, float] = field(default_factory=dict)
    degeneracies: list[dict[str, str]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def degenerate(self, code: str, detail: str) -> None:
        self.degeneracies.append({"code": code, "name": DEGENERACY_NAMES.get(code, code),
                                  "detail": detail})

    def as_dict(self) -> dict[str, Any]:
        return {"condition": self.condition, "degeneracies": self.degeneracies,
                "warnings": self.warnings}


# --- one camera -----------------------------------------------------------------------------

@dataclass(frozen=True)
class CameraAnalysis:
    center: Array           # (4,)
    planes: Array           # (3, 4)
    rays: Array             # (3, 6)
    line_projection: Array  # (3, 6)
    is_affine: bool
    diagnostics: Diagnostics


def analyze_camera(camera: Any) -> CameraAnalysis:
    P = cam.validate_cameras(camera, "camera")
    d = Diagnostics(condition={"camera": float(cam.condition_number(P))})
    affine = bool(cam.is_affine(P))
    if d.condition["camera"] > 1e8:
        d.warnings.append("the camera is ill-conditioned (sigma_1/sigma_3 > 1e8)")
    return CameraAnalysis(center=unit(cam.optical_centre(P)), planes=unit(P),
                          rays=unit(cam.projection_rays(P)),
                          line_projection=unit(cam.line_projection_matrix(P), 2),
                          is_affine=affine, diagnostics=d)


# --- lines of P^3 ---------------------------------------------------------------------------

@dataclass(frozen=True)
class LineResult:
    line: Array
    diagnostics: Diagnostics


def _points4(x: Any, name: str) -> Array:
    return unit(condition(as_array(x, (4,), name), 1, name))


def _line(a: Any, b: Any, combine: Any, code: str, what: str) -> LineResult:
    A, B = _points4(a, "a"), _points4(b, "b")
    line = combine(A, B)
    if np.all(norm(line) <= 1e-12):
        raise DegenerateConfigurationError(f"the {what} a and b coincide: their "
                                           f"{combine.__name__} is not a line", code=code)
    return LineResult(unit(line), Diagnostics(condition={"sine_of_angle": float(norm(line))}))


def join_points(a: Any, b: Any) -> LineResult:
    """The line through two points of P^3 (section 2)."""
    return _line(a, b, pl.join, "coincident_points", "points")


def meet_planes(a: Any, b: Any) -> LineResult:
    """The line common to two planes of P^3 (section 2)."""
    return _line(a, b, pl.meet, "coincident_planes", "planes")


@dataclass(frozen=True)
class InnerResult:
    value: float      # [L|L'] / (|L| |L'|)
    coplanar: bool
    is_line: tuple[bool, bool]
    diagnostics: Diagnostics


def inner_product(a: Any, b: Any, tol: float = 1e-10) -> InnerResult:
    """``[L|L']`` of eq. 4 on unit 6-vectors, coplanarity (Prop. 5) and Prop. 1 for each."""
    A = unit(condition(as_array(a, (6,), "a"), 1, "a"))
    B = unit(condition(as_array(b, (6,), "b"), 1, "b"))
    d = Diagnostics()
    flags = (bool(pl.is_line(A, tol)), bool(pl.is_line(B, tol)))
    for name, ok in zip("ab", flags, strict=True):
        if not ok:
            d.warnings.append(f"{name} is not a line ([L|L] != 0, Prop. 1); coplanarity "
                              "(Prop. 5) is only meaningful for lines")
    value = float(pl.inner(A, B))
    return InnerResult(value=value, coplanar=abs(value) <= tol, is_line=flags, diagnostics=d)


# --- two cameras ----------------------------------------------------------------------------

@dataclass(frozen=True)
class TwoViews:
    F: Array
    e12: Array
    e21: Array
    diagnostics: Diagnostics


def two_views(cameras: Any) -> TwoViews:
    """F_12 (eq. 15) and the epipoles e_12, e_21 (Prop. 14) of two cameras (2, 3, 4)."""
    pair = camera_pairs(cameras)
    if some(pair.coincident):
        raise DegenerateConfigurationError(
            "the optical centres of the two cameras coincide: F vanishes and there are no "
            "epipoles", code="coincident_centres", field="cameras")
    if pair.singular.shape == (2, 3):      # one pair: its values as they are
        k = [x[0] / x[2] for x in pair.singular.tolist()]
        d = Diagnostics(condition={"camera_1": k[0], "camera_2": k[1]})
    else:                                  # a batch: the worst of each camera, as three_views
        ks = (pair.singular[..., 0] / pair.singular[..., 2]).reshape(-1, 2)
        worst = np.maximum.reduce(ks, axis=0).tolist()
        d = Diagnostics(condition={"camera_1": worst[0], "camera_2": worst[1]})
    if every(pair.affine):
        d.warnings.append("both cameras are affine: F has the form of Prop. 15 (zero top-left "
                          "2x2 block)")
    return TwoViews(F=pair.F, e12=pair.epipoles[..., 0, :], e21=pair.epipoles[..., 1, :],
                    diagnostics=d)


# --- three cameras --------------------------------------------------------------------------

@dataclass(frozen=True)
class ThreeViewResult:
    views: ThreeViews
    diagnostics: Diagnostics


def _triple_diagnostics(v: ThreeViews, *, refuse_coincident: bool) -> Diagnostics:
    # one reduction for the three worst condition numbers, one for the pairs (a few numpy calls
    # matter on a single triple, whose values are read as they are); an empty batch raises
    # ValueError in max() as before
    cond, coincident = v.condition, v.coincident
    single = cond.ndim == 1
    worst = (cond.tolist() if single
             else np.maximum.reduce(cond.reshape(-1, 3), axis=0).tolist())
    d = Diagnostics(condition={f"camera_{n + 1}": worst[n] for n in range(3)})
    flags = (coincident.tolist() if single
             else np.logical_or.reduce(coincident.reshape(-1, 3), axis=0).tolist())
    for flag, pair in zip(flags, PAIR_NAMES, strict=True):
        if flag and refuse_coincident:
            raise DegenerateConfigurationError(
                f"the optical centres of the pair {pair} coincide: the general viewpoint "
                "assumption of section 5.1 fails and the epipoles of that pair are undefined",
                code="coincident_centres", field="cameras")
    if some(v.collinear):
        d.degenerate("collinear_centres", "the three optical centres are collinear: the tensor "
                     "is still trifocal, but there is no trifocal plane and epipolar transfer "
                     "always fails")
    return d


def three_views(cameras: Any, view: int = 1) -> ThreeViewResult:
    """The tensor of a view (eq. 22) with the epipoles and fundamental matrices (3, 3, 4)."""
    v = trifocal_from_cameras(cameras, view)
    return ThreeViewResult(v, _triple_diagnostics(v, refuse_coincident=True))


# --- membership -----------------------------------------------------------------------------

@dataclass(frozen=True)
class TensorCheck:
    algebraic: AlgebraicCheck
    projection: Projection | None
    is_trifocal: Array          # (...) distance <= tolerance (algebraic when no distance)
    tolerance: float
    diagnostics: Diagnostics

    def theorem_detail(self, number: int, index: tuple[int, ...] = ()) -> str:
        return theorem_detail(self.algebraic, number, index)


def view_conditioning(image_sizes: Any = None, normalisations: Any = None) -> Array | None:
    """The three views' normalising homographies (3, 3, 3) from their image sizes (3, 2) or
    given as they are (3, 3, 3); None when neither is given (the caller's coordinates)."""
    if image_sizes is not None and normalisations is not None:
        raise InvalidInputError("give image_sizes or normalisations, not both",
                                field="normalisations")
    if image_sizes is not None:
        H = cond.from_image_sizes(image_sizes)
        name = "image_sizes"
    elif normalisations is not None:
        H = cond.validate_transforms(normalisations)
        name = "normalisations"
    else:
        return None
    if H.shape != (3, 3, 3):
        raise InvalidInputError(f"{name} must have one item per view (3); got "
                                f"{H.shape[0] if H.ndim == 3 else H.shape}", field=name)
    return H


def _to_caller(T: Array, proj: Projection, H: Array) -> Projection:
    """The projection computed on conditioned tensors, in the caller's coordinates: the
    nearest tensor mapped back by the inverse transforms and scaled as the orthogonal
    projection of the caller's unit tensor T on its line (``(T·N) N`` for unit N), the
    witness cameras ``H_a^-1 P_a'`` (a tensor of the manifold stays on it: the manifold is
    invariant under the images' homographies)."""
    back = cond.inverse(H)
    N = None
    if proj.nearest is not None:
        N = unit(cond.transform_tensor(proj.nearest, back), 3)
        N = N * np.einsum("...nuv,...nuv->...", T, N)[..., None, None, None]
    cams = None if proj.cameras is None else cond.transform_cameras(proj.cameras, back)
    return replace(proj, nearest=N, cameras=cams)


def check_tensors(tensors: Any, tolerance: float = DEFAULT_TOLERANCE, *,
                  with_distance: bool = True, deadline: float | None = None,
                  name: str = "tensor", witnesses: bool = True,
                  conditioning: Array | None = None) -> TensorCheck:
    """The 42 residuals, Theorems 4 and 5, and the distance to the manifold, batched.

    ``is_trifocal`` is ``distance <= tolerance``; without the distance it falls back on
    Theorem 4 certified (equations and hypotheses). Without ``witnesses`` the projection has
    no cameras, nor the nearest tensor and its epipoles (check/batch reports none: the cameras
    cost 0.5-0.9 us of a tensor's 10, writing out the others 0.15-0.2). With
    ``conditioning`` (the views' normalising homographies, ``view_conditioning``) the
    residuals and the distance are those of the tensor in conditioned coordinates, and the
    nearest tensor and cameras are given back in the caller's.
    """
    T = validate_tensor(tensors, name)
    caller = T
    if conditioning is not None:
        T = unit(cond.transform_tensor(T, conditioning), 3)
    nl = null_lines(T)
    alg = check_algebraic(T, tolerance, nl, unit_norm=True)
    if deadline is not None and time.monotonic() > deadline:   # (100,000 tensors: ~2 s)
        raise DeadlineExceeded("the algebraic check ran past the request deadline")
    proj = (nearest_trifocal(T, deadline=deadline, nl=nl, witnesses=witnesses,
                             nearest=witnesses) if with_distance else None)
    if proj is not None and conditioning is not None:
        proj = _to_caller(caller, proj, conditioning)
    is_tri = proj.distance <= tolerance if proj is not None else alg.theorem4.certified
    d = Diagnostics()
    # each verdict over the whole batch at once (every(): one ufunc reduction over a batch,
    # a list over one tensor's few flags)
    if proj is not None and not every(proj.converged):
        n = int(np.sum(~proj.converged))
        d.warnings.append(f"the distance optimiser did not converge for {n} tensor(s) within "
                          "its iteration limit; the distance is an upper bound there")
    if proj is not None:
        d.warnings.extend(verdicts_disagree(alg, proj.distance, is_tri, tolerance))
    # the hypotheses hold for each tensor (the usual case) where neither degeneracy is
    if not every(alg.theorem4.hypotheses_hold):
        if not every(alg.slice_rank_two):
            d.degenerate("rank_one_slice", "a T[n] of rank below 2: Theorems 4 and 5 do not "
                         "apply (the distance still decides)")
        if not every(alg.null_lines_rank_two):
            d.degenerate("degenerate_null_lines", "a triple of null lines of rank below 2 "
                         "(Proposition 20): Theorems 4 and 5 do not apply")
    return TensorCheck(algebraic=alg, projection=proj, is_trifocal=is_tri, tolerance=tolerance,
                       diagnostics=d)


_MEASURES = (
    "is_trifocal says whether the distance to the manifold (the relative Frobenius distance "
    "from T/||T|| to the nearest trifocal tensor) is at most the tolerance; a theorem says "
    "whether each algebraic residual of its families (polynomials of degree 3 and 6 in "
    "T/||T||) is at most the same tolerance. A residual is not a distance: near a slice of "
    "rank 1 or nearly coincident null lines it can be much larger than the distance, and "
    "where the polynomials are flat much smaller. The distance is the geometric verdict; "
    "docs/api.md says how to choose a tolerance for each."
)


def verdicts_disagree(alg: AlgebraicCheck, distance: Array, is_tri: Array,
                      tolerance: float) -> list[str]:
    """A warning when ``is_trifocal`` (distance <= tolerance) differs from Theorem 4's or 5's
    ``satisfied`` (each residual of its families <= tolerance) for some tensor: the two
    verdicts measure different things, and an answer that gives both without a word
    misleads. Nothing to say (one comparison per theorem) in the usual case."""
    if np.ndim(is_tri) == 0 and bool(is_tri) == bool(alg.theorem4.satisfied) == bool(
            alg.theorem5.satisfied):
        return []                        # one tensor whose verdicts agree: as floats, 1 us
    differ = {number: np.asarray(is_tri) != np.asarray(thm.satisfied)
              for number, thm in ((4, alg.theorem4), (5, alg.theorem5))}
    numbers = [n for n, mask in differ.items() if some(mask)]
    if not numbers:
        return []
    which = " and ".join(map(str, numbers))
    theorems = f"Theorem{'s' if len(numbers) > 1 else ''} {which}"
    mask = np.logical_or(differ[4], differ[5])
    if mask.ndim == 0:                   # one tensor: the numbers that disagree
        largest = []
        for number in numbers:
            worst = max(THEOREM_FAMILIES[number], key=lambda f: float(alg.max[f]))
            largest.append(f"Theorem {number}'s {worst.replace('_', ' ')} "
                           f"{float(alg.max[worst]):.3g}")
        side = "at most" if bool(is_tri) else "above"
        return [f"is_trifocal and {theorems} disagree: the distance {float(distance):.3g} is "
                f"{side} the tolerance {tolerance:.3g}, and the largest residual is "
                + " and ".join(largest) + ". " + _MEASURES]
    first = tuple(int(x) for x in np.argwhere(mask)[0])
    where = first[0] if len(first) == 1 else first
    return [f"is_trifocal and {theorems} disagree for {int(np.sum(mask))} tensor(s) (the "
            f"first at index {where}). " + _MEASURES]


# --- decomposition --------------------------------------------------------------------------

@dataclass(frozen=True)
class DecompositionResult:
    decomposition: Decomposition
    other_views: tuple[Array, Array]   # unit tensors of views 2 and 3
    diagnostics: Diagnostics


def decompose_tensor(tensor: Any) -> DecompositionResult:
    """Epipoles e21, e31, F_12, F_13, canonical cameras and the other views' tensors."""
    T = validate_tensor(tensor)
    dec = decompose(T)
    d = Diagnostics(condition={"rebuild_error": float(dec.rebuild_error)})
    if bool(np.any(dec.null.rank_one)):
        d.degenerate("rank_one_slice", "T[" + "], T[".join(
            str(n) for n in np.flatnonzero(dec.null.rank_one)) + "] has rank 1; the epipole "
            "is read off the other null lines (Remark 1)")
    if dec.rebuild_error > 1e-6:
        d.warnings.append(f"the tensor is not trifocal: the canonical cameras reproduce it only "
                          f"to a relative error of {float(dec.rebuild_error):.3g}; "
                          "/v1/trifocal/check gives the nearest trifocal tensor")
    return DecompositionResult(dec, tensors_of_other_views(dec.cameras), d)


# --- transfer -------------------------------------------------------------------------------

@dataclass(frozen=True)
class TransferResult:
    transfer: Transfer
    diagnostics: Diagnostics


def _transfer_diagnostics(t: Transfer, what: str) -> Diagnostics:
    size = t.conditioning.size
    if 0 < size < SMALL:           # a request's few items: a list, no reduction
        smallest = min(t.conditioning.reshape(-1).tolist())
    else:
        smallest = float(np.minimum.reduce(t.conditioning, axis=None)) if size else 1.0
    d = Diagnostics(condition={"min_relative_size": smallest}, warnings=list(t.warnings))
    if not some(t.codes):          # the usual case: nothing to name
        return d
    codes = t.degeneracies()
    for code in sorted({c for c in codes if c is not None}):
        d.degenerate(code, f"{codes.count(code)} {what} undefined")
    return d


def _pair(a: Any, b: Any, names: tuple[str, str]) -> tuple[Array, Array]:
    """Two parallel batches of unit 3-vectors with the same number of items."""
    both = validated_unit_pair(a, b, (3,))
    if both is not None:                       # the usual case, validated in one pass
        return both
    x, y = validate_vectors(a, names[0]), validate_vectors(b, names[1])
    if x.shape != y.shape:
        raise InvalidInputError(f"{names[0]} and {names[1]} must have the same number of items "
                                f"({x.shape[0]} != {y.shape[0]})", field=names[1])
    return x, y


def _back(t: Transfer, values: Array) -> Transfer:
    """A transfer computed in conditioned coordinates, with its vectors in the caller's:
    unit where defined, zero where not (the flags and codes are the conditioned ones)."""
    return replace(t, values=np.where(t.defined[..., None], unit(values), 0.0))


def lines_transfer(tensor: Any, lines_j: Any, lines_k: Any,
                   conditioning: Array | None = None) -> TransferResult:
    """l_i from l_j, l_k through the tensor of view i (eq. 21), Theorem 1's cases named.

    With ``conditioning`` (``view_conditioning``), computed in conditioned coordinates
    (where the tests of Theorem 1's cases compare sizes that mean the same in every image)
    and given back in the caller's."""
    if conditioning is None:
        t = transfer_lines_scalar(tensor, lines_j, lines_k)   # a request's few lines
        if t is None:
            t = transfer_lines(validate_tensor(tensor),
                               *_pair(lines_j, lines_k, ("lines_j", "lines_k")))
        return TransferResult(t, _transfer_diagnostics(t, "line transfer(s)"))
    H = conditioning
    T = unit(cond.transform_tensor(validate_tensor(tensor), H), 3)
    lj, lk = _pair(lines_j, lines_k, ("lines_j", "lines_k"))
    t = transfer_lines(T, unit(cond.transform_lines(lj, H[1])),
                       unit(cond.transform_lines(lk, H[2])))
    t = _back(t, cond.transform_lines(t.values, cond.inverse(H[0])))
    return TransferResult(t, _transfer_diagnostics(t, "line transfer(s)"))


def points_transfer(tensor: Any, points_i: Any, points_j: Any,
                    conditioning: Array | None = None) -> TransferResult:
    """m_k from m_i, m_j through the tensor (docs/conventions.md §1 point transfer).

    With ``conditioning``, computed in conditioned coordinates (the line of view j through
    m_j is perpendicular to the epipolar line there, a choice that depends on coordinates)
    and given back in the caller's."""
    mi, mj = _pair(points_i, points_j, ("points_i", "points_j"))
    if conditioning is None:
        t = transfer_points(validate_tensor(tensor), mi, mj)
        return TransferResult(t, _transfer_diagnostics(t, "point transfer(s)"))
    H = conditioning
    T = unit(cond.transform_tensor(validate_tensor(tensor), H), 3)
    t = transfer_points(T, unit(cond.transform_points(mi, H[0])),
                        unit(cond.transform_points(mj, H[1])))
    t = _back(t, cond.transform_points(t.values, cond.inverse(H[2])))
    return TransferResult(t, _transfer_diagnostics(t, "point transfer(s)"))


def points_epipolar_transfer(cameras: Any, points_1: Any, points_2: Any) -> TransferResult:
    """m_3 from m_1, m_2 by the fundamental matrices (section 5.1)."""
    P, s = validate_camera_triples(cameras)
    coincident: Array = np.asarray(pairs_coincide(optical_centre(P)))
    for flag, pair in zip(coincident.tolist(), PAIR_NAMES, strict=True):
        if flag:
            raise DegenerateConfigurationError(
                f"the optical centres of the pair {pair} coincide: its fundamental matrix "
                "vanishes", code="coincident_centres", field="cameras")
    t = epipolar_transfer(P, *_pair(points_1, points_2, ("points_1", "points_2")))
    d = _transfer_diagnostics(t, "epipolar transfer(s)")
    d.condition.update({f"camera_{n + 1}": float(s[n, 0] / s[n, 2]) for n in range(3)})
    return TransferResult(t, d)
