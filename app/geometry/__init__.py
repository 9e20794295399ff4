"""Geometry of one, two and three cameras in the Grassmann-Cayley algebra (pure numpy).

Conventions are those of docs/conventions.md §1-2. Every function takes leading batch dimensions.
The service calls the entry points of ``operations``; the modules below hold the mathematics:

- ``lines``: Plücker lines of P^3 (join, meet, inner product)     paper section 2
- ``camera``: one camera                                            section 3
- ``two_view``: fundamental matrix and epipoles                     section 4
- ``trifocal``: the tensor of each view, Hartley's form              section 5.2
- ``transfer``: line, point and epipolar transfer, Theorem 1         sections 5.1-5.2
- ``decompose``: null lines, epipoles, F's, canonical cameras        section 5.4
- ``constraints``: the 42 algebraic equations, Theorems 4 and 5      sections 5.4-5.5
- ``manifold``: distance to, and projection onto, the manifold
"""

from .errors import (
                     DEGENERACY_NAMES,
                     DeadlineExceeded,
                     DegenerateConfigurationError,
                     GeometryError,
                     InvalidInputError,
                     RankDeficientCameraError,
                     ZeroVectorError,
)
from .operations import (
                     Diagnostics,
                     analyze_camera,
                     check_tensors,
                     decompose_tensor,
                     inner_product,
                     join_points,
                     lines_transfer,
                     meet_planes,
                     points_epipolar_transfer,
                     points_transfer,
                     three_views,
                     two_views,
                     view_conditioning,
)

__all__ = ["DEGENERACY_NAMES", "DeadlineExceeded", "DegenerateConfigurationError",
           "Diagnostics", "GeometryError", "InvalidInputError", "RankDeficientCameraError",
           "ZeroVectorError", "analyze_camera", "check_tensors", "decompose_tensor",
           "inner_product", "join_points", "lines_transfer", "meet_planes",
           "points_epipolar_transfer", "points_transfer", "three_views", "two_views",
           "view_conditioning"]
