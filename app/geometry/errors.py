"""Errors raised by the geometry core, and the names of the degenerate cases (SPEC §3).

Every error carries a stable machine-readable ``code`` and, for batched inputs, the index of the
first offending item, so that the HTTP layer can name the field without knowing the mathematics.
"""

from __future__ import annotations

# Degenerate cases, by the code the wire contract uses, with the paper's name for each.
DEGENERACY_NAMES: dict[str, str] = {
    "corresponding_epipolar_lines": (
        "l_j and l_k are corresponding epipolar lines of the pair (j, k) (Theorem 1.1b)"
    ),
    "epipolar_lines_of_view_i": (
        "l_j and l_k are both epipolar lines with respect to view i (Theorem 1.1a)"
    ),
    "point_on_epipolar_line": (
        "the line through m_j is the epipolar line of m_i, or m_i is an epipole (point transfer)"
    ),
    "trifocal_plane": "the point lies on the trifocal plane (epipolar transfer, section 5.1)",
    "collinear_centres": (
        "the three optical centres are collinear: epipolar transfer is always undefined "
        "(section 5.1)"
    ),
    "coincident_centres": (
        "two optical centres coincide: the fundamental matrix vanishes and the general "
        "viewpoint assumption of section 5.1 fails"
    ),
    "coincident_points": "the two points coincide: their join is not a line",
    "coincident_planes": "the two planes coincide: their meet is not a line",
    "rank_one_slice": (
        "a matrix T[n] has rank 1 (Remark 1): possible for a trifocal tensor in special image "
        "coordinates, but outside the hypotheses of Theorems 4 and 5"
    ),
    "degenerate_null_lines": (
        "the three null lines of the T[n] have rank 1 (Proposition 20 fails)"
    ),
}


class GeometryError(ValueError):
    """Input that the geometry cannot accept; ``code`` names the case."""

    code = "invalid_input"

    def __init__(self, message: str, *, field: str | None = None,
                 index: tuple[int, ...] | None = None, code: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.field = field
        self.index = index
        if code is not None:
            self.code = code


class InvalidInputError(GeometryError):
    """Wrong shape or a non-finite entry."""

    code = "invalid_input"


class ZeroVectorError(GeometryError):
    """A homogeneous object given as the zero vector, which represents nothing."""

    code = "zero_vector"


class RankDeficientCameraError(GeometryError):
    """A 3x4 matrix of rank < 3 is not a camera (SPEC §1)."""

    code = "rank_deficient_camera"


class DegenerateConfigurationError(GeometryError):
    """A configuration for which the requested object is undefined (code from SPEC §3)."""

    code = "degenerate_configuration"


class DeadlineExceeded(Exception):
    """The computation ran past the caller's deadline (time.monotonic() value)."""


class TooFewCorrespondencesError(GeometryError):
    """Fewer equations than the linear estimation needs (SPEC §4: 4 per point triplet, 2 per
    line or segment triplet, 26 in all); ``given`` and ``needed`` count them."""

    code = "too_few_correspondences"

    def __init__(self, message: str, *, given: dict[str, int], needed: int,
                 field: str | None = None) -> None:
        super().__init__(message, field=field)
        self.given = given
        self.needed = needed


class DegenerateCorrespondencesError(DegenerateConfigurationError):
    """Correspondences whose linear system leaves more than a one-dimensional null space
    (SPEC §4); ``reason`` says which configuration in words."""

    def __init__(self, message: str, *, reason: str) -> None:
        super().__init__(message)
        self.reason = reason


class NoConsensusError(GeometryError):
    """A robust fit whose best hypothesis has fewer inliers than a minimal set (SPEC §4)."""

    code = "no_consensus"
