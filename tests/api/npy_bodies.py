""".npy bodies for the API and reliability suites: as numpy writes them, and with a header that
lies about their data."""

from __future__ import annotations

import io

import numpy as np


def npy(array: np.ndarray) -> bytes:
    """``array`` as numpy.save writes it (object arrays too: the service must refuse them)."""
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def claiming(n: int, tensors: np.ndarray, core: tuple[int, ...] = (3, 3, 3)) -> bytes:
    """The float64 data of ``tensors`` under an .npy header (numpy's own) that says it holds
    n items of shape ``core`` (tensors by default)."""
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (n, *core)})
    return buffer.getvalue() + np.asarray(tensors, dtype="<f8").tobytes()
