"""POST /v1/trifocal/*: three cameras and their trifocal tensor (sections 5-6; the conventions
and constraint families of docs/conventions.md §1-2)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from ._types import (
    BATCH_NOTE,
    MAX_BATCH_ITEMS,
    THREE_CAMERAS,
    Double,
    ImageVectors,
    Matrix3x3,
    NullableVec3,
    RequestModel,
    ResponseModel,
    Tensor3,
    ThreeCameras,
    Vec3,
    examples,
)
from .diagnostics import Diagnostics, TransferDegeneracies, why_null
from .examples import LINES_J, LINES_K, P1, P2, P3, POINTS_1, POINTS_2, TENSOR

# Three view numbers [i, j, k], 1-based: a tensor is for view i with views (j, k). Not
# `uniqueItems` in the schema: openapi-generator's Java client then makes a Set of the enum
# that does not compile; the request validator refuses a repeated view.
Views = Annotated[list[Literal[1, 2, 3]], Field(min_length=3, max_length=3)]

# Default of `tolerance` on the check routes: sin of the angle to the manifold of trifocal
# tensors, and bound on each normalised residual.
DEFAULT_TOLERANCE = 1e-8

TENSOR_DESCRIPTION = (
    "Trifocal tensor T, 3x3x3, indexed T[n][u][v] = entry (u, v) of the paper's matrix "
    "G^(n+1), for view i with views (j, k); default (i, j, k) = (1, 2, 3). Homogeneous: "
    "any non-zero scale, sign included, is the same tensor."
)
Tolerance = Annotated[
    float,
    Field(
        gt=0,
        le=1,
        allow_inf_nan=False,
        json_schema_extra={"format": "double"},
        description="Tolerance on the relative distance to the manifold and on each "
        "normalised residual (residuals are evaluated on T / ||T||_F).",
    ),
]


ImageSize = Annotated[list[Annotated[float, Field(gt=0, allow_inf_nan=False,
                                                  json_schema_extra={"format": "double"})]],
                      Field(min_length=2, max_length=2)]
CONDITIONING_NOTE = (
    "Use it for tensors in pixel coordinates: there the entries multiplied by the large "
    "coordinates dominate the Frobenius norm, and with it the distance and the residuals "
    "(docs/api.md, conditioned coordinates). Leave both out for coordinates already "
    "normalised."
)
ImageSizes = Annotated[list[ImageSize], Field(min_length=3, max_length=3)]
Normalisations = Annotated[list[Matrix3x3], Field(min_length=3, max_length=3)]


def image_sizes_field() -> Any:
    return Field(
        default=None,
        description="[[width, height], ...] in pixels of the images of views (i, j, k), in the "
        "order of the tensor's indices. The tensor, and the vectors, are then measured and "
        "computed in conditioned coordinates (per view, centre at the origin and scale "
        "sqrt(24 / (w^2 + h^2)): an RMS distance sqrt(2) for points spread over the image), "
        "and every result is given back in the caller's coordinates. " + CONDITIONING_NOTE,
    )


def normalisations_field() -> Any:
    return Field(
        default=None,
        description="Instead of image_sizes: the normalising homography H_a of each view "
        "(i, j, k), 3x3 row-major, mapping the caller's image points m to conditioned ones "
        "H_a m (lines by H_a^-T), for example Hartley's normalisation of the points.",
    )


class ConditionedRequest(RequestModel):
    """A request that may carry image_sizes or normalisations, not both (null is absent:
    generated clients send every nullable field, as null when unset). Not stated in the
    schema: a `not` of both non-null is more than client generators should be asked to read."""

    @model_validator(mode="after")
    def _one_conditioning(self) -> ConditionedRequest:
        # (the fields are the subclasses', each declared where its order in the schema is)
        if getattr(self, "image_sizes", None) is not None and getattr(
                self, "normalisations", None) is not None:
            raise ValueError("give image_sizes or normalisations, not both")
        return self


# ---------------------------------------------------------------- from-cameras


class TrifocalFromCamerasRequest(RequestModel):
    """Three cameras, and the view the tensor is for."""

    model_config = examples({"cameras": [P1, P2, P3], "view": 1})

    cameras: ThreeCameras = Field(description=THREE_CAMERAS)
    view: Literal[1, 2, 3] = Field(
        default=1,
        description="View i of the tensor; the other two are taken in cyclic order: "
        "1 -> (1, 2, 3), 2 -> (2, 3, 1), 3 -> (3, 1, 2).",
    )

    @field_validator("view", mode="before")
    @classmethod
    def _integer_view(cls, value: object) -> object:
        # A Literal takes True and 1.0 for 1 (they compare equal); the contract says integer.
        if type(value) is not int:
            raise ValueError("view must be the integer 1, 2 or 3")
        return value


class TrifocalEpipoles(ResponseModel):
    """The six epipoles e_ab: the image in view a of the centre of view b."""

    e12: Vec3 = Field(alias="12", description="e_12, image of C_2 in view 1.")
    e13: Vec3 = Field(alias="13", description="e_13, image of C_3 in view 1.")
    e21: Vec3 = Field(alias="21", description="e_21, image of C_1 in view 2.")
    e23: Vec3 = Field(alias="23", description="e_23, image of C_3 in view 2.")
    e31: Vec3 = Field(alias="31", description="e_31, image of C_1 in view 3.")
    e32: Vec3 = Field(alias="32", description="e_32, image of C_2 in view 3.")


class TrifocalFundamentals(ResponseModel):
    """Fundamental matrices F_ab with m_b^T F_ab m_a = 0 (F_ba = F_ab^T)."""

    F12: Matrix3x3 = Field(alias="12", description="F_12, 3x3 row-major: m_2^T F_12 m_1 = 0.")
    F13: Matrix3x3 = Field(alias="13", description="F_13, 3x3 row-major: m_3^T F_13 m_1 = 0.")
    F23: Matrix3x3 = Field(alias="23", description="F_23, 3x3 row-major: m_3^T F_23 m_2 = 0.")


class TensorFromCamerasResponse(ResponseModel):
    """The tensor of the chosen view, with the two-view objects of the three cameras."""

    tensor: Tensor3 = Field(description=TENSOR_DESCRIPTION + " Computed by eq. 22.")
    views: Views = Field(
        description="[i, j, k]: the tensor is for view i with views (j, k), 1-based."
    )
    epipoles: TrifocalEpipoles
    fundamentals: TrifocalFundamentals
    diagnostics: Diagnostics


# ---------------------------------------------------------------- check


class TensorCheckRequest(ConditionedRequest):
    """A 3x3x3 array to test for membership of the manifold of trifocal tensors."""

    model_config = examples({"tensor": TENSOR})

    tensor: Tensor3 = Field(description=TENSOR_DESCRIPTION)
    tolerance: Tolerance = DEFAULT_TOLERANCE
    image_sizes: ImageSizes | None = image_sizes_field()
    normalisations: Normalisations | None = normalisations_field()


class ConstraintFamily(ResponseModel):
    """One family of polynomial constraints of docs/conventions.md §2, evaluated on T / ||T||_F."""

    residuals: list[Double] = Field(
        description="Normalised residual of each constraint of the family, in the order of "
        "docs/conventions.md §2 (rank 3, epipolar 2, vertical 9, row 9, column 9, "
        "extended_rank 10)."
    )
    max: Double = Field(description="Largest absolute residual.")
    satisfied: bool = Field(description="max <= tolerance.")


class Constraints(ResponseModel):
    """Every family of constraints (docs/conventions.md §2)."""

    rank: ConstraintFamily = Field(description="det T[n], 3 constraints of degree 3.")
    epipolar: ConstraintFamily = Field(
        description="Determinant of the 3 left, then the 3 right, null vectors (degree 6)."
    )
    vertical: ConstraintFamily = Field(description="9 vertical constraints (degree 6).")
    row: ConstraintFamily = Field(description="9 row constraints (degree 6).")
    column: ConstraintFamily = Field(description="9 column constraints (degree 6).")
    extended_rank: ConstraintFamily = Field(
        description="The 10 coefficients of det(l1 T[0] + l2 T[1] + l3 T[2]) (degree 3)."
    )


class TheoremVerdict(ResponseModel):
    """What one characterisation theorem says about the tensor."""

    satisfied: bool = Field(description="Every constraint the theorem uses is satisfied.")
    hypotheses_hold: bool = Field(
        description="The proof's hypotheses hold: each T[n] of rank exactly 2 and each "
        "triple of null lines of rank exactly 2."
    )
    certified: bool = Field(
        description="satisfied and hypotheses_hold: the theorem proves the tensor trifocal. "
        "A tensor that satisfies the equations but not the hypotheses is not certified."
    )
    detail: str = Field(description="The verdict and its assumptions, in plain words.")


class NearestTensor(ResponseModel):
    """The nearest trifocal tensor and cameras that produce it."""

    tensor: Tensor3 = Field(description="Nearest trifocal tensor, same scale as the input's "
                            "unit-norm version. " + TENSOR_DESCRIPTION)
    cameras: ThreeCameras = Field(description="Witness cameras " + THREE_CAMERAS)


class TensorCheckResponse(ResponseModel):
    """Algebraic and geometric verdicts on one tensor."""

    constraints: Constraints
    theorem4: TheoremVerdict = Field(description="Theorem 4: rank + epipolar + vertical.")
    theorem5: TheoremVerdict = Field(description="Theorem 5: extended rank + epipolar.")
    distance: Double = Field(
        description="min ||T - T*||_F / ||T||_F over trifocal tensors T* of any scale and "
        "sign: the sine of the angle to the manifold's cone, in [0, 1]."
    )
    nearest: NearestTensor
    is_trifocal: bool = Field(description="distance <= tolerance.")
    diagnostics: Diagnostics


class TensorCheckBatchRequest(ConditionedRequest):
    """Many tensors to check with one tolerance; results keep the order."""

    model_config = examples({"tensors": [TENSOR, TENSOR], "tolerance": DEFAULT_TOLERANCE})

    tensors: Annotated[list[Tensor3], Field(min_length=1, max_length=MAX_BATCH_ITEMS)] = Field(
        description="Tensors, each " + TENSOR_DESCRIPTION
    )
    tolerance: Tolerance = DEFAULT_TOLERANCE
    distance: bool = Field(
        default=True,
        description="Compute the distance to the manifold (a nonlinear least-squares per "
        "tensor). false: only the algebraic constraints, much faster; `distance` is then null "
        "and `is_trifocal` is Theorem 4's certified verdict.",
    )
    image_sizes: ImageSizes | None = image_sizes_field()
    normalisations: Normalisations | None = normalisations_field()


class ConstraintSummary(ResponseModel):
    """One family's verdict without its residuals."""

    max: Double = Field(description="Largest absolute normalised residual of the family.")
    satisfied: bool = Field(description="max <= tolerance.")


class ConstraintSummaries(ResponseModel):
    """Each family's maximum and verdict (docs/conventions.md §2)."""

    rank: ConstraintSummary
    epipolar: ConstraintSummary
    vertical: ConstraintSummary
    row: ConstraintSummary
    column: ConstraintSummary
    extended_rank: ConstraintSummary


class TensorCheckSummary(ResponseModel):
    """The verdicts on one tensor of a batch."""

    is_trifocal: bool = Field(
        description="distance <= tolerance; without the distance, Theorem 4 certified."
    )
    distance: Double | None = Field(
        description="Relative distance to the manifold, in [0, 1]; null when the request "
        "asked for no distance."
    )
    constraints: ConstraintSummaries
    theorem4: TheoremVerdict
    theorem5: TheoremVerdict


class TensorCheckBatchResponse(ResponseModel):
    """One summary per input tensor, in order."""

    results: list[TensorCheckSummary] = Field(
        description="One summary per tensor of the request, in the same order."
    )
    diagnostics: Diagnostics


# ---------------------------------------------------------------- decompose


class TensorDecomposeRequest(RequestModel):
    """A trifocal tensor to decompose into epipoles, F's and canonical cameras."""

    model_config = examples({"tensor": TENSOR}, {"tensor": TENSOR, "views": [2, 3, 1]})

    tensor: Tensor3 = Field(description=TENSOR_DESCRIPTION)
    views: Views = Field(
        default=[1, 2, 3],
        description="[i, j, k]: the views the tensor is for, as from-cameras returns them "
        "(the tensor of view i with views (j, k)). Only the labels of the answer depend on "
        "it: for [2, 3, 1] the epipoles are e_32 and e_12 and the F's F_23 and F_21.",
    )

    @field_validator("views", mode="before")
    @classmethod
    def _integer_views(cls, value: object) -> object:
        # A Literal takes True and 1.0 for 1 (they compare equal); the contract says integers.
        if isinstance(value, list) and any(type(v) is not int for v in value):
            raise ValueError("views must be three integers among 1, 2, 3")
        return value

    @field_validator("views")
    @classmethod
    def _a_permutation(cls, value: list[int]) -> list[int]:
        if sorted(value) != [1, 2, 3]:
            raise ValueError(f"views must be a permutation of [1, 2, 3]; got {value}")
        return value


# The answer's keys are view numbers "ab" (labels, not fields): two of the six pairs.
PAIR_KEY = {"pattern": "^(12|13|21|23|31|32)$"}


class TensorDecomposeResponse(ResponseModel):
    """Epipoles, fundamental matrices and canonical cameras of the tensor of views [i, j, k]."""

    views: Views = Field(description="[i, j, k], as in the request: the labels below use them.")
    epipoles: Annotated[dict[str, Vec3], Field(json_schema_extra={"propertyNames": PAIR_KEY})] = (
        Field(description="The two epipoles read off the tensor (Props. 18-19), keyed \"ab\" "
              "for e_ab, the image in view a of the centre of view b: e_ji, the common point "
              "of the left null lines, and e_ki, that of the right null lines (\"21\" and "
              "\"31\" for views [1, 2, 3]).")
    )
    fundamentals: Annotated[dict[str, Matrix3x3],
                            Field(json_schema_extra={"propertyNames": PAIR_KEY})] = Field(
        description="The two fundamental matrices recovered from the tensor (they satisfy eq. "
        "17), keyed \"ab\" for F_ab, 3x3 row-major with m_b^T F_ab m_a = 0: F_ij and F_ik "
        "(\"12\" and \"13\" for views [1, 2, 3])."
    )
    cameras: ThreeCameras = Field(
        description="Canonical cameras [P_i, P_j, P_k] with P_i = [I|0] (Hartley & Zisserman, "
        "Algorithm 15.1), each 3x4 row-major; their tensor is the input up to scale."
    )
    diagnostics: Diagnostics


# ---------------------------------------------------------------- transfer


class LineTransferRequest(ConditionedRequest):
    """Lines l_j, l_k seen in views j and k, to transfer to view i (eq. 21)."""

    model_config = examples({"tensor": TENSOR, "lines_j": LINES_J, "lines_k": LINES_K})

    tensor: Tensor3 = Field(description=TENSOR_DESCRIPTION)
    lines_j: ImageVectors = Field(
        description="Image lines of view j, each (a, b, c) with l . m = 0; " + BATCH_NOTE + "."
    )
    lines_k: ImageVectors = Field(
        description="Image lines of view k, parallel to lines_j (same length)."
    )
    image_sizes: ImageSizes | None = image_sizes_field()
    normalisations: Normalisations | None = normalisations_field()


class LineTransferResponse(ResponseModel):
    """l_i = (l_j^T T[0] l_k, l_j^T T[1] l_k, l_j^T T[2] l_k) per item."""

    lines_i: list[NullableVec3] = Field(
        description="Image line in view i per item, or null where undefined (Theorem 1)."
    )
    degeneracies: TransferDegeneracies = why_null("lines_i")
    diagnostics: Diagnostics


class PointTransferRequest(ConditionedRequest):
    """Corresponding points of views i and j, to transfer to view k."""

    model_config = examples({"tensor": TENSOR, "points_i": POINTS_1, "points_j": POINTS_2})

    tensor: Tensor3 = Field(description=TENSOR_DESCRIPTION)
    points_i: ImageVectors = Field(
        description="Image points of view i, each homogeneous (x, y, z); " + BATCH_NOTE + "."
    )
    points_j: ImageVectors = Field(
        description="Corresponding image points of view j, parallel to points_i."
    )
    image_sizes: ImageSizes | None = image_sizes_field()
    normalisations: Normalisations | None = normalisations_field()


class PointTransferResponse(ResponseModel):
    """m_k per item, through the line of view j perpendicular to the epipolar line of m_i."""

    points_k: list[NullableVec3] = Field(
        description="Image point in view k per item, homogeneous (x, y, z), or null where "
        "undefined."
    )
    degeneracies: TransferDegeneracies = why_null("points_k")
    diagnostics: Diagnostics
