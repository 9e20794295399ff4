"""The three transfer routes (trifocal lines and points, epipolar points), written once.

Each takes one tensor (or three cameras) and N pairs of image vectors, as JSON or as two
.npy arrays one after the other (``np.save`` to one file: the tensor or cameras, then the
pairs (N, 2, 3)), and answers the transferred vectors, null with a degeneracy code where
undefined; with ``Accept: application/x-npy`` a structured array of the vectors, their flags
and the codes' numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from fastapi import Request, Response
from pydantic import BaseModel

from app import geometry
from app.geometry.transfer import TRANSFER_CODES

from ._bulk import SIX_SIZES, Bulk, NpyBody, SizesQuery
from ._media import NPY, wants_npy
from ._npy import NPY_ACCEPTS, binary, saved
from ._translate import limit_batch, transfer_answer

# The .npy answer's degeneracy: one byte per item, the code's index in TRANSFER_CODES (the
# names as bytes took 28 of the 53 bytes of a record, more than the vector).
CODE_WORDS = ", ".join(f"{i} {c or 'none (defined)'}" for i, c in enumerate(TRANSFER_CODES))


@dataclass(frozen=True)
class Transfer:
    """One transfer route: its request model, the fixed part (``fixed``, the model's field
    and the first .npy array, of ``fixed_shape``), the two item lists and the answer's
    field, and the core operation."""

    model: type[BaseModel]
    fixed: str                       # "tensor" or "cameras"
    fixed_shape: tuple[int, ...]     # (3, 3, 3) or (3, 3, 4)
    fixed_words: str                 # how the OpenAPI names the fixed part
    inputs: tuple[str, str]          # ("lines_j", "lines_k"), ...
    output: str                      # "lines_i", ...
    # (fixed, first, second, the views' conditioning or None) -> TransferResult
    compute: Callable[[Any, Any, Any, Any], Any]
    conditioned: bool = False        # takes image_sizes / normalisations (the tensor's routes)

    @property
    def bulk(self) -> Bulk:
        return Bulk(self.model, self.inputs, npy=NpyBody(
            core=(2, 3), noun="pairs", leading=self.fixed, leading_shape=self.fixed_shape,
            query=SizesQuery if self.conditioned else None))

    def answer(self, body: Any, request: Request) -> Response:
        """The route's endpoint: the transfer of every pair, in JSON or .npy."""
        a, b = (getattr(body, name) for name in self.inputs)
        limit_batch(request.app.state.settings.max_batch_items, **{self.inputs[0]: a,
                                                                    self.inputs[1]: b})
        H = None
        if self.conditioned:
            H = geometry.view_conditioning(body.image_sizes, body.normalisations)
        result = self.compute(getattr(body, self.fixed), a, b, H)
        if wants_npy(request):
            return Response(self.encode(result), media_type=NPY)
        return transfer_answer(result, self.output)

    def encode(self, r: Any) -> bytes:
        """The structured .npy array of an answer: per item the vector (zero where
        undefined), whether it is defined, and its degeneracy code's index (0 where
        defined)."""
        t = r.transfer
        out = np.empty(t.defined.shape, dtype=[(self.output, "<f8", (3,)), ("defined", "?"),
                                               ("degeneracy", "u1")])
        out[self.output] = t.values
        out["defined"] = t.defined
        out["degeneracy"] = t.codes
        return saved(out)

    def openapi(self) -> dict[str, Any]:
        """The .npy content types of the route (no parameter: the body holds it all, so that
        the clients generated for JSON keep their signatures)."""
        a, b = self.inputs
        return {
            "requestBody": {"content": {NPY: binary(
                f"Two .npy arrays one after the other, as numpy.save writes them to one file: "
                f"{self.fixed_words}, a real array of shape {self.fixed_shape}; then the "
                f"pairs, a real array of shape (N, 2, 3) whose item i is ({a}[i], {b}[i]). "
                + (f"The query may add image_sizes=w1,h1,w2,h2,w3,h3 (pixels; the pattern "
                   f"{SIX_SIZES.pattern}), with a JSON body's image_sizes' effect. "
                   if self.conditioned else "")
                + NPY_ACCEPTS)}},
            "responses": {"200": {"content": {NPY: binary(
                f"With Accept: application/x-npy, a structured .npy array with one record per "
                f"item and the fields {self.output} (3 float64, zero where undefined), "
                f"defined (bool) and degeneracy (uint8, the code's number: {CODE_WORDS}); "
                f"the diagnostics are JSON only.")}}},
        }
