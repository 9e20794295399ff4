"""POST /v1/trifocal/estimate and /v1/fundamental/compatible (docs/conventions.md §4)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, JsonValue

from ._types import (
    MAX_BATCH_ITEMS,
    THREE_CAMERAS,
    Double,
    Matrix3x3,
    RequestModel,
    ResponseModel,
    Tensor3,
    ThreeCameras,
    Vec3,
    Vec4,
    examples,
)
from .diagnostics import Diagnostics
from .trifocal import TENSOR_DESCRIPTION, TrifocalEpipoles, TrifocalFundamentals

Pixel2 = Annotated[list[Double], Field(min_length=2, max_length=2)]
Line3 = Vec3        # homogeneous (a, b, c): a x + b y + c = 0 in pixels
Segment4 = Vec4     # end points (x, y, x', y') in pixels
PointTriplet = Annotated[list[Pixel2], Field(min_length=3, max_length=3)]
LineTriplet = Annotated[list[Line3], Field(min_length=3, max_length=3)]
SegmentTriplet = Annotated[list[Segment4], Field(min_length=3, max_length=3)]

# Eight space points seen by the canonical cameras P1, P2, P3 of examples.py, as (x, y) in
# each view.
EXAMPLE_POINTS: JsonValue = [
    [[0.25, 0.5], [0.5, 0.75], [0.2, 0.6]],
    [[-1.0, 0.5], [-0.5, 1.0], [-0.6666666666666666, 0.6666666666666666]],
    [[3.0, -1.0], [4.0, 0.0], [1.5, 0.0]],
    [[0.0, 0.0], [0.3333333333333333, 0.3333333333333333], [0.0, 0.25]],
    [[0.2, -0.4], [0.4, -0.2], [0.16666666666666666, -0.16666666666666666]],
    [[-0.5, -0.5], [0.0, 0.0], [-0.3333333333333333, 0.0]],
    [[0.6666666666666666, 0.6666666666666666], [1.0, 1.0], [0.5, 0.75]],
    [[-0.5, 0.3333333333333333], [-0.3333333333333333, 0.5],
     [-0.42857142857142855, 0.42857142857142855]],
]
# F_12, F_23, F_31 of the same cameras.
EXAMPLE_F12: JsonValue = [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0], [1.0, -1.0, 0.0]]
EXAMPLE_F23: JsonValue = [[0.0, 1.0, 0.0], [-1.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
EXAMPLE_F31: JsonValue = [[0.0, -1.0, 1.0], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]

CORRESPONDENCES_NOTE = (
    f"at most {MAX_BATCH_ITEMS} items (the service may be configured lower: "
    "TRIFOCAL_MAX_CORRESPONDENCES, for points, lines and segments together)"
)


class RobustOptions(RequestModel):
    """MSAC over minimal samples of 7 points, scored by the reprojection error; every field is
    optional, and `{}` asks for a robust fit with the defaults."""

    threshold: float = Field(default=1.0, gt=0, allow_inf_nan=False,
                             json_schema_extra={"format": "double"},
                             description="Inlier threshold on the reprojection error, px "
                             "(points: RMS over the views; segments: RMS of the end points' "
                             "distances; lines without end points: their transfer residual "
                             "read as a distance in view 1, against 10 times this).")
    confidence: float = Field(default=0.999, gt=0, lt=1, allow_inf_nan=False,
                              json_schema_extra={"format": "double"},
                              description="Sampling stops when a sample of inliers only has "
                              "been drawn with this probability at the best inlier ratio.")
    max_iterations: int = Field(default=10000, ge=1, le=1_000_000,
                                description="At most this many minimal samples.")
    seed: int = Field(default=0, ge=0, le=2**31 - 1,
                      description="Seed of the sampler: the same input and seed give the "
                      "same answer.")


class EstimateRequest(RequestModel):
    """Point, line and segment triplets of views 1, 2, 3 in pixels (any origin and axes):
    at least 26 linear equations, 4 per point and 2 per line or segment (7 points, 13 lines,
    or a mix)."""

    model_config = examples({"points": EXAMPLE_POINTS, "method": "gold_standard"})

    points: Annotated[list[PointTriplet], Field(max_length=MAX_BATCH_ITEMS)] | None = Field(
        default=None, description="N point triplets [[x1, y1], [x2, y2], [x3, y3]], px; "
        + CORRESPONDENCES_NOTE + ".")
    lines: Annotated[list[LineTriplet], Field(max_length=MAX_BATCH_ITEMS)] | None = Field(
        default=None, description="M line triplets, each line homogeneous (a, b, c) with "
        "a x + b y + c = 0 in px. They enter the linear and algebraic steps; having no end "
        "points, they have an algebraic residual only.")
    segments: Annotated[list[SegmentTriplet], Field(max_length=MAX_BATCH_ITEMS)] | None = (
        Field(default=None, description="Segment triplets [x, y, x', y'] per view, px: the "
              "end points of one space line's image in each view (they need not correspond "
              "between views)."))
    method: Literal["linear", "algebraic", "gold_standard"] = Field(
        default="gold_standard",
        description="`linear`: the normalised linear solution (not on the manifold); "
        "`algebraic`: Hartley & Zisserman alg. 16.2, on the manifold; `gold_standard`: the "
        "maximum-likelihood fit of the reprojection error, started from `algebraic`.")
    robust: RobustOptions | None = Field(
        default=None, description="Null: every correspondence is an inlier. An object: "
        "MSAC, then `method` on the inliers.")


class EstimateResiduals(ResponseModel):
    """Per-correspondence residuals, in the order of the request."""

    points: list[Double] = Field(description="Per point triplet: RMS over the three views of "
                                 "the distance to the reprojection of the optimally "
                                 "triangulated point, px.")
    lines: list[Double] = Field(description="Per line triplet (first the `lines`, then the "
                                "`segments`): for a line, the sine of the angle between l_1 "
                                "and (l_2^T T[n] l_3)_n in Hartley's normalised coordinates "
                                "(algebraic); for a segment, the RMS of its end points' "
                                "distances to the projections of the optimal space line, px.")


class EstimateInliers(ResponseModel):
    """Whether each correspondence is an inlier (all are, without `robust`)."""

    points: list[bool] = Field(description="Per point triplet, in the order of `points`.")
    lines: list[bool] = Field(description="Per line triplet: first the `lines`, then the "
                              "`segments`.")


class EstimateResponse(ResponseModel):
    """The estimated tensor with its cameras, its distance to the manifold and the measures."""

    tensor: Tensor3 = Field(description=TENSOR_DESCRIPTION + " Of view 1 with (2, 3), unit "
                            "norm, in the request's pixel coordinates.")
    cameras: ThreeCameras = Field(description=THREE_CAMERAS + " P_1 = [I|0]; a projective "
                                  "frame (any projective change of world coordinates fits "
                                  "equally).")
    epipoles: TrifocalEpipoles
    fundamentals: TrifocalFundamentals
    distance: Double = Field(description="Relative distance of `tensor` to the manifold of "
                             "trifocal tensors (below 1e-12 for every method but `linear`).")
    rms: Double | None = Field(description="RMS over the inliers' image points and segment "
                               "end points of their reprojection distance, px; null when only "
                               "lines without end points were given.")
    residuals: EstimateResiduals
    inliers: EstimateInliers
    iterations: int = Field(description="Iterations of the optimisers (algebraic, then gold "
                            "standard); 0 for `linear`.")
    converged: bool = Field(description="Whether the last optimiser met its convergence test "
                            "within its iteration limit (true for `linear`).")
    method: Literal["linear", "algebraic", "gold_standard"] = Field(
        description="The method of the request.")
    diagnostics: Diagnostics


class CompatibleRequest(RequestModel):
    """Three fundamental matrices, F_ab with m_b^T F_ab m_a = 0 (docs/conventions.md §1)."""

    model_config = examples({"F12": EXAMPLE_F12, "F23": EXAMPLE_F23, "F31": EXAMPLE_F31})

    F12: Matrix3x3 = Field(description="F_12, 3x3 row-major: m_2^T F_12 m_1 = 0.")
    F23: Matrix3x3 = Field(description="F_23, 3x3 row-major: m_3^T F_23 m_2 = 0.")
    F31: Matrix3x3 = Field(description="F_31, 3x3 row-major: m_1^T F_31 m_3 = 0.")
    tolerance: float = Field(default=1e-8, gt=0, le=1, allow_inf_nan=False,
                             json_schema_extra={"format": "double"},
                             description="Bound on each residual of eq. 17 (unit F's and "
                             "epipoles) and on sigma_3 / sigma_1 of each F.")


class CompatibleResponse(ResponseModel):
    """Eq. 17's verdict, with the tensor and cameras the three F's determine."""

    residuals: Annotated[list[Double], Field(min_length=3, max_length=3)] = Field(
        description="|e_23^T F_12 e_13|, |e_31^T F_23 e_21|, |e_12^T F_31 e_32| (eq. 17), "
        "unit F's and epipoles.")
    compatible: bool = Field(description="Every residual within `tolerance` and every F of "
                             "rank 2: the F's are those of three cameras.")
    tensor: Tensor3 | None = Field(description="When compatible and the centres are not "
                                   "collinear: the tensor of view 1 with (2, 3), unit norm.")
    cameras: ThreeCameras | None = Field(description="With `tensor`: cameras P_1 = [I|0], "
                                         "P_2, P_3 with these F's.")
    diagnostics: Diagnostics


__all__ = ["CompatibleRequest", "CompatibleResponse", "EstimateInliers", "EstimateRequest",
           "EstimateResiduals", "EstimateResponse", "RobustOptions"]
