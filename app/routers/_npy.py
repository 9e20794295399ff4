"""``application/x-npy`` bodies and answers: numpy's own format, read without trusting it.

A body is one .npy array (check/batch: the tensors (N, 3, 3, 3)) or two one after the other,
as ``np.save`` writes them to one file (the transfers: the tensor or the cameras, then the
pairs (N, 2, 3)). Every header is checked before any array is made (shape, dtype, that the
data is exactly as long as it says): ``np.load`` would allocate whatever shape a header
names. An answer is a structured array, written by ``np.save``.
"""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np
from fastapi.exceptions import RequestValidationError

from app.errors import RequestLimitError

# What an .npy array of the request may be, as parse_array checks it (tests/api/test_npy.py
# sends each of these); the OpenAPI states it for every route that takes .npy.
NPY_ACCEPTS = (
    "Accepted: .npy format version 1.0, 2.0 or 3.0 (numpy.save, no pickle); any real "
    "dtype, that is floats (float16, float32, float64, longdouble) and signed or unsigned "
    "integers of any width; either byte order (little- or big-endian); C or Fortran order. "
    "The values are converted to float64; one past float64's range is refused as not "
    "finite, as NaN and infinities are. Refused: bool, complex, structured and object "
    "dtypes, other shapes, and data longer or shorter than the header says.")


def binary(description: str) -> dict[str, Any]:
    """The OpenAPI content of an .npy body or answer."""
    return {"schema": {"type": "string", "format": "binary", "description": description}}


class MalformedNpy(Exception):
    """A body sent as application/x-npy that is not an .npy file (answered 400)."""


class _Unsupported(ValueError):
    """An .npy version this service does not read."""


def _npy_header(stream: io.BytesIO) -> tuple[tuple[int, ...], bool, np.dtype[Any]]:
    """Shape, Fortran order and dtype from an .npy header (any version), read by numpy's
    own header parser, which evaluates no code and caps the header's size."""
    version = np.lib.format.read_magic(stream)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(stream)
    if version in ((2, 0), (3, 0)):  # 3.0 differs from 2.0 only in allowing utf-8 text,
        return np.lib.format.read_array_header_2_0(stream)   # which no number dtype has
    raise _Unsupported(f"its format version is {version[0]}.{version[1]}; numpy writes 1.0, "
                       "2.0 or 3.0")


_BAD_HEADER = (
    "The .npy body cannot be read: its header is not an .npy header (after the magic "
    "bytes and version, a length and a Python dict literal with the keys 'descr' (a dtype "
    "string such as '<f8'), 'fortran_order' (True or False) and 'shape' (a tuple of "
    "integers), as numpy.save writes it).")


def _invalid(msg: str) -> RequestValidationError:
    return RequestValidationError([{"type": "value_error", "loc": ("body",), "msg": msg,
                                    "input": None}])


_MAGIC = b"\x93NUMPY"


def _require_magic(raw: bytes, start: int = 0) -> None:
    if not raw.startswith(_MAGIC, start):
        raise MalformedNpy("The body is not an .npy file (numpy.save format, starting with "
                           "the bytes \\x93NUMPY).")


def _header_at(raw: bytes, start: int) -> tuple[tuple[int, ...], bool, np.dtype[Any], int]:
    """Shape, Fortran order, dtype and data offset of the .npy array whose header begins at
    ``start``; MalformedNpy when none does, RequestValidationError when it holds no real
    numbers."""
    _require_magic(raw, start)
    stream = io.BytesIO(raw)
    stream.seek(start)
    try:
        shape, fortran, dtype = _npy_header(stream)
    except _Unsupported as exc:
        raise MalformedNpy(f"The .npy body cannot be read: {exc}") from None
    except (ValueError, OSError, EOFError, SyntaxError, TypeError):
        # numpy's own messages quote the header's parse (object reprs such as
        # "<ast.Call object at 0x...>"): say what is expected instead.
        raise MalformedNpy(_BAD_HEADER) from None
    if dtype.hasobject:
        raise MalformedNpy("The .npy body cannot be read: it holds Python objects, which "
                           "this service never unpickles")
    if dtype.kind not in "fiu":               # (a subarray or structured dtype is "V")
        raise _invalid("the .npy array must hold real numbers (float or integer dtype)")
    return shape, fortran, dtype, stream.tell()


def _data(raw: bytes, offset: int, shape: tuple[int, ...], fortran: bool,
          dtype: np.dtype[Any]) -> np.ndarray:
    """The array a checked header describes, as C-ordered float64 (a copy: raw is
    read-only)."""
    array = np.frombuffer(raw, dtype=dtype, count=math.prod(shape), offset=offset)
    array = array.reshape(shape[::-1]).transpose() if fortran else array.reshape(shape)
    with np.errstate(over="ignore"):  # past float64: inf, refused as non-finite by the core
        return np.array(array, dtype=np.float64, order="C")


def parse_array(raw: bytes, core: tuple[int, ...], limit: int, field: str, items: str,
                start: int = 0) -> np.ndarray:
    """The (N, *core) float64 array of an .npy body from byte ``start`` on; MalformedNpy when
    it is not an .npy file, RequestValidationError when it is one of the wrong kind,
    RequestLimitError past ``limit`` items (``field`` names them in that error, ``items``
    in the others).

    The header is checked before any array is made, and the data must be exactly as long
    as the header says: ``np.load`` would allocate whatever shape a header names (a few
    bytes claiming 10^11 tensors asked for 20 TiB) and ignore bytes after the data."""
    shape, fortran, dtype, offset = _header_at(raw, start)
    if len(shape) != 1 + len(core) or shape[1:] != core or shape[0] < 1:
        wanted = ", ".join(["N", *map(str, core)])
        raise _invalid(f"the .npy array must have shape ({wanted}) with N >= 1; got {shape}")
    expected = shape[0] * math.prod(core) * dtype.itemsize
    if len(raw) - offset != expected:
        raise MalformedNpy(f"The .npy body cannot be read: its header describes {expected} "
                           f"bytes of data ({shape[0]} {items} of {dtype.str}), and "
                           f"{len(raw) - offset} follow it")
    if shape[0] > limit:
        raise RequestLimitError(f"{field} has {shape[0]} items; this service accepts at most "
                                f"{limit}", field=field)
    return _data(raw, offset, shape, fortran, dtype)


def parse_leading(raw: bytes, name: str, shape: tuple[int, ...], then: str
                  ) -> tuple[np.ndarray, int]:
    """The first of two .npy arrays of a body, ``name`` of exactly ``shape``, and the offset
    where the second begins (``then`` says what it holds, for the error without one)."""
    got, fortran, dtype, offset = _header_at(raw, 0)
    if got != shape:
        raise _invalid(f"the first .npy array must be the {name}, of shape {shape}; got {got}")
    size = math.prod(shape) * dtype.itemsize
    end = offset + size
    if end >= len(raw) or not raw.startswith(_MAGIC, end):
        raise MalformedNpy(f"The .npy body cannot be read: after the {name} ({size} bytes of "
                           f"data) it must hold a second .npy array, {then}, and "
                           f"{max(len(raw) - end, 0)} bytes follow, not starting one")
    return _data(raw, offset, shape, fortran, dtype), end


def saved(records: np.ndarray) -> bytes:
    """``records`` as an .npy file (numpy.save, no pickle)."""
    buffer = io.BytesIO()
    np.save(buffer, records, allow_pickle=False)
    return buffer.getvalue()
