"""Pydantic v2 models of the v1 wire contract (docs/conventions.md §3), shared by the service
and clients."""

from ._types import MAX_BATCH_ITEMS
from .cameras import CameraAnalyzeRequest, CameraAnalyzeResponse
from .diagnostics import Degeneracy, Diagnostics, TransferDegeneracy
from .epipolar import EpipolarPointTransferResponse, EpipolarTransferRequest
from .fundamental import (
    FundamentalEpipoles,
    FundamentalFromCamerasRequest,
    FundamentalMatrixFromCamerasResponse,
)
from .health import Health
from .lines import (
    IsLine,
    LineInnerRequest,
    LineInnerResponse,
    LineJoinRequest,
    LineMeetRequest,
    LineResponse,
)
from .problem import PROBLEM_MEDIA_TYPE, PROBLEM_TYPE_BASE, Problem, ProblemItem
from .trifocal import (
    DEFAULT_TOLERANCE,
    ConstraintFamily,
    Constraints,
    ConstraintSummaries,
    ConstraintSummary,
    LineTransferRequest,
    LineTransferResponse,
    NearestTensor,
    PointTransferRequest,
    PointTransferResponse,
    TensorCheckBatchRequest,
    TensorCheckBatchResponse,
    TensorCheckRequest,
    TensorCheckResponse,
    TensorCheckSummary,
    TensorDecomposeRequest,
    TensorDecomposeResponse,
    TensorFromCamerasResponse,
    TheoremVerdict,
    TrifocalEpipoles,
    TrifocalFromCamerasRequest,
    TrifocalFundamentals,
)

__all__ = [
    "DEFAULT_TOLERANCE",
    "MAX_BATCH_ITEMS",
    "PROBLEM_MEDIA_TYPE",
    "PROBLEM_TYPE_BASE",
    "CameraAnalyzeRequest",
    "CameraAnalyzeResponse",
    "ConstraintFamily",
    "ConstraintSummaries",
    "ConstraintSummary",
    "Constraints",
    "Degeneracy",
    "Diagnostics",
    "EpipolarTransferRequest",
    "EpipolarPointTransferResponse",
    "FundamentalEpipoles",
    "FundamentalFromCamerasRequest",
    "FundamentalMatrixFromCamerasResponse",
    "Health",
    "IsLine",
    "LineInnerRequest",
    "LineInnerResponse",
    "LineJoinRequest",
    "LineMeetRequest",
    "LineResponse",
    "LineTransferRequest",
    "LineTransferResponse",
    "NearestTensor",
    "PointTransferRequest",
    "PointTransferResponse",
    "Problem",
    "ProblemItem",
    "TensorCheckBatchRequest",
    "TensorCheckBatchResponse",
    "TensorCheckRequest",
    "TensorCheckResponse",
    "TensorCheckSummary",
    "TensorDecomposeRequest",
    "TensorDecomposeResponse",
    "TheoremVerdict",
    "TransferDegeneracy",
    "TrifocalEpipoles",
    "TrifocalFromCamerasRequest",
    "TensorFromCamerasResponse",
    "TrifocalFundamentals",
]
