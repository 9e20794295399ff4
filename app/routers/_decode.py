"""JSON bodies of the batch routes: split at their items, parsed and validated a slice at a
time, with the errors capped.

A batch body is one object whose lists (check/batch's tensors, the transfers' pairs) hold
nearly all of its bytes. ``decode_json`` finds those lists' items without parsing them: a
vectorised scan of the body's bytes (``split_body``: strings masked, bracket depth by a
cumulative sum, a block of bytes at a time) gives each list's item boundaries. Each list is
then counted (too many items are refused before anything is parsed), and its items parsed by
orjson and validated by the model's item type a slice of ``CHUNK`` at a time (``validate_bulk``),
with the deadline looked at between slices and only the first MAX_LISTED_ERRORS errors built;
where the route computes on arrays, each valid slice goes straight into one float64 array.
So what a body costs beyond its bytes is one slice's objects, the errors listed and the
array: a body of 100,000 tensors whose 2.7 million entries are strings (13.4 MB) took the
worker's peak memory +346..379 MiB when parsed whole, and +28..32 MiB this way, most of it
the body as read (tests/reliability/test_front.py, row 1); a valid 58 MB body of 100,000
tensors decodes with +26 MiB (its array: 21.6 MB) against +322 MiB.

A piece orjson declines is read by json.loads, as parse_json reads a whole document (NaN and
Infinity literals, numbers past the doubles: refused by validation as when parsed whole). A
body the scan cannot split, or a piece neither reads (not JSON), is parsed whole
(``parse_json``), so that its answer is the one the whole document gets.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
import orjson
from pydantic import BaseModel, ConfigDict, TypeAdapter, ValidationError

from app.errors import MAX_LISTED_ERRORS, CappedValidationError, RequestLimitError
from app.geometry.errors import DeadlineExceeded

# Items parsed and validated per slice: the objects and errors of one slice are all that is
# ever built beyond the listed errors and the array (at most 256 x 27 for tensors of strings).
CHUNK = 256
# Bytes scanned per numpy pass: the scan's own arrays are a few times this (a few MiB).
BLOCK = 1 << 18


class MalformedJson(Exception):
    """A body sent as JSON that is not JSON (answered 400 malformed_json)."""


class _Unsplit(Exception):
    """A piece of a split body that orjson does not read as expected: parse it whole."""


def parse_json(raw: bytes) -> Any:
    """The JSON document ``raw`` as Python objects; MalformedJson when it is not JSON.

    By orjson: 4-5 times as fast as json.loads on a body of numbers (10,000 lines to
    transfer: 4.4 against 19.4 ms), with the same values, doubles to the bit; past 64 bits an
    integer comes out as the nearest double, which is what a number field makes of it. Where
    orjson refuses a document json.loads may read (NaN or Infinity literals, numbers past the
    doubles, lone surrogates, other encodings), json.loads reads it or words the error, as
    FastAPI would."""
    try:
        return orjson.loads(raw)
    except orjson.JSONDecodeError:
        pass
    try:
        return json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        where = f" at character {exc.pos}" if isinstance(exc, json.JSONDecodeError) else ""
        reason = exc.msg if isinstance(exc, json.JSONDecodeError) else "invalid JSON"
        raise MalformedJson(f"The body is not valid JSON: {reason}{where}.") from None


# ----------------------------------------------------------------------------- the split

def _loads(piece: bytes | memoryview) -> Any:
    """A piece of a split body as parse_json reads a document: by orjson, or where orjson
    declines it by json.loads (NaN and Infinity literals, numbers past the doubles, lone
    surrogates); _Unsplit when neither reads it (the whole body then words the error)."""
    try:
        return orjson.loads(piece)
    except orjson.JSONDecodeError:
        pass
    try:
        return json.loads(bytes(piece).decode("utf-8"))
    except (ValueError, RecursionError):
        raise _Unsplit from None


_QUOTE, _BACKSLASH, _COMMA = 34, 92, 44
_OPEN, _CLOSE = 123, 125          # "{" and "}"; with bit 5 set, "[" and "]" become these
_NONE = np.zeros(0, dtype=np.intp)
# JSON's whitespace (what may stand between the brackets of an empty list)
_BLANK = re.compile(rb"[ \t\n\r]*")


def _escaped(block: np.ndarray, run_before: int) -> tuple[np.ndarray, int]:
    """Positions in ``block`` of the quotes escaped by an odd run of backslashes (a run
    ``run_before`` backslashes long ended the block before), and the length of the run of
    backslashes that ends this block."""
    at = np.flatnonzero(block == _BACKSLASH)
    lead = np.zeros(1 if run_before % 2 and block[0] == _QUOTE else 0, dtype=np.intp)
    if not len(at):
        return lead, 0
    starts = np.flatnonzero(np.diff(at, prepend=-2) != 1)       # first backslash of each run
    ends = np.append(starts[1:], len(at)) - 1                  # its last
    lengths = ends - starts + 1
    if at[0] == 0:
        lengths[0] += run_before
        lead = lead[:0]
    after = at[ends] + 1
    tail = int(lengths[-1]) if after[-1] == len(block) else 0
    odd = (after < len(block)) & (lengths % 2 == 1)
    hit = after[odd]
    return np.concatenate((lead, hit[block[hit] == _QUOTE])), tail


def _events(raw: bytes, cap: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The structural bytes of ``raw`` outside strings at which the depth is at most 2,
    brackets of either kind counted alike: the positions of the brackets that open to depth
    1 or 2 or close to depth 0 or 1, and of the commas at depth 2; with the depth after each.
    None when the brackets do not balance, a string does not end, or there are more than
    ``cap`` such bytes. Scanned ``BLOCK`` bytes at a time (numpy's compare, cumulative xor and
    sum), carrying the depth, whether a string is open and the run of backslashes before."""
    data = np.frombuffer(raw, dtype=np.uint8)
    depth, in_string, run = 0, 0, 0
    positions: list[np.ndarray] = []
    depths: list[np.ndarray] = []
    count = 0
    for s in range(0, len(data), BLOCK):
        e = min(s + BLOCK, len(data))
        block = data[s:e]
        quotes = raw.find(b'"', s, e) >= 0
        hit = _NONE
        if run or raw.find(b"\\", s, e) >= 0:
            hit, run = _escaped(block, run)
        if not quotes:
            if in_string:          # all of it inside one string
                continue
            strings = None
        else:
            q = (block == _QUOTE).view(np.uint8)
            if len(hit):
                q = q.copy()
                q[hit] = 0
            strings = np.bitwise_xor.accumulate(q)
            if in_string:
                strings ^= 1
            in_string = int(strings[-1])
        folded = block | 32
        delta = (folded == _OPEN).view(np.int8) - (folded == _CLOSE).view(np.int8)
        if strings is not None:
            delta[strings.view(bool)] = 0
        level = np.cumsum(delta, dtype=np.int32)
        if depth:
            level += depth
        if int(level.min(initial=depth)) < 0:
            return None
        depth = int(level[-1])
        shallow = (((delta == 1) & (level <= 2)) | ((delta == -1) & (level <= 1))
                   | ((block == _COMMA) & (level == 2)))
        if strings is not None:
            shallow &= strings == 0
        at = np.flatnonzero(shallow)
        count += len(at)
        if count > cap:
            return None
        positions.append(at + s)
        depths.append(level[at])
    if depth or in_string or not positions:
        return None
    return np.concatenate(positions), np.concatenate(depths)


@dataclass
class Items:
    """A list of a body, split at its items but not parsed: ``bounds[i]:bounds[i+1]``
    minus its separator is item i (``raw[bounds[i] + 1 : bounds[i + 1]]``)."""

    raw: bytes
    bounds: np.ndarray          # the list's "[", its commas at depth 2, its "]"

    def __len__(self) -> int:
        return len(self.bounds) - 1

    def parsed(self, start: int, stop: int) -> list[Any]:
        """Items ``start:stop`` as Python objects (_loads); _Unsplit when they are not
        exactly that many JSON values."""
        a, b = int(self.bounds[start]) + 1, int(self.bounds[stop])
        out = _loads(b"".join((b"[", memoryview(self.raw)[a:b], b"]")))
        if len(out) != stop - start:
            raise _Unsplit
        return out  # type: ignore[no-any-return]


def split_body(raw: bytes, fields: Sequence[str], cap: int) -> dict[str, Any] | None:
    """The object ``raw`` (which begins with "{") as a dict whose ``fields`` that are
    non-empty lists are Items, not parsed, and whose other values are parsed; None when the
    scan cannot split it (not one balanced object, more than ``cap`` items in all, a piece
    orjson declines), which parse_json then reads whole.

    Every byte is read by orjson: the object with each of its lists replaced by a marker
    ``[k]``, the lists that are not ``fields`` whole, and the items of each of ``fields``
    in slices (Items.parsed). The scan only says where to cut, and a cut anywhere but
    between two items leaves a piece that is not JSON, or of the wrong count."""
    found = _events(raw, cap)
    if found is None:
        return None
    at, level = found
    chars = np.frombuffer(raw, dtype=np.uint8)[at]
    bracket = chars != _COMMA
    opening = (chars | 32) == _OPEN
    opens = np.flatnonzero(opening & (level == 2))      # the object's values that are
    closes = np.flatnonzero(bracket & ~opening & (level == 1))   # lists or objects
    if (int(np.count_nonzero(opening & (level == 1))) != 1 or chars[0] != _OPEN
            or int(np.count_nonzero(bracket & (level == 0))) != 1
            or len(opens) != len(closes) or not np.all(closes > opens)):
        return None
    pieces: list[bytes | memoryview] = []
    lists: list[tuple[int, int]] = []
    view = memoryview(raw)
    end = 0
    for o, c in zip(opens.tolist(), closes.tolist(), strict=True):
        if int(chars[c]) - int(chars[o]) != 2:       # "[" ... "]" or "{" ... "}"
            return None
        if chars[o] == _OPEN:                        # an object: kept as it is
            continue
        pieces += [view[end:int(at[o])], b"[%d]" % len(lists)]
        lists.append((o, c))
        end = int(at[c]) + 1
    pieces.append(view[end:])
    try:
        doc = _loads(b"".join(pieces))
    except _Unsplit:
        return None
    if not isinstance(doc, dict):
        return None
    used = {value[0] for value in doc.values() if isinstance(value, list)}
    for k, (o, c) in enumerate(lists):
        if k not in used:        # a key given twice: the list it no longer holds is JSON too
            try:
                for start in range(0, c - o, CHUNK):
                    Items(raw, at[o:c + 1]).parsed(start, min(start + CHUNK, c - o))
            except _Unsplit:
                return None
    for key, value in doc.items():
        if not isinstance(value, list):
            continue
        o, c = lists[value[0]]
        a, z = int(at[o]), int(at[c])
        if key in fields:
            blank = _BLANK.match(raw, a + 1)
            empty = c == o + 1 and blank is not None and blank.end() == z
            doc[key] = [] if empty else Items(raw, at[o:c + 1])
            continue
        try:
            doc[key] = _loads(view[a:z + 1])
        except _Unsplit:
            return None
    return doc


# ----------------------------------------------------------------------------- validation

@cache
def _items_adapter(model: type[BaseModel], field: str) -> TypeAdapter[Any]:
    """Validates the items of ``model.field`` (a list) as the model does, strict, without
    the list's own length bounds (the service's limit is TRIFOCAL_MAX_BATCH_ITEMS)."""
    annotation: Any = model.model_fields[field].annotation
    return TypeAdapter(annotation, config=ConfigDict(strict=True))


def check_deadline(deadline: float | None) -> None:
    if deadline is not None and time.monotonic() > deadline:
        raise DeadlineExceeded("the request ran past its deadline")


def _slice(items: Any, start: int, stop: int) -> list[Any]:
    return items.parsed(start, stop) if isinstance(items, Items) else items[start:stop]


def decode_json(model: type[BaseModel], raw: bytes, fields: tuple[str, ...], limit: int,
                deadline: float | None,
                shapes: dict[str, tuple[int, ...]] | None = None) -> Any:
    """The request model of the JSON body ``raw`` (module docstring): split at the items of
    ``fields`` when the scan can (split_body), else parsed whole; then validate_bulk."""
    doc = split_body(raw, fields, len(fields) * (limit + 1) + 4096) if raw[:1] == b"{" else None
    if doc is not None:
        try:
            return validate_bulk(model, doc, fields, limit, deadline, shapes)
        except _Unsplit:
            pass
    return validate_bulk(model, parse_json(raw), fields, limit, deadline, shapes)


def validate_bulk(model: type[BaseModel], doc: Any, fields: tuple[str, ...], limit: int,
                  deadline: float | None,
                  shapes: dict[str, tuple[int, ...]] | None = None) -> Any:
    """``doc`` (parsed JSON, its lists possibly Items) validated as ``model``, whose
    ``fields`` are lists of items.

    Each list is first counted (RequestLimitError past ``limit``, before any validation),
    then validated ``CHUNK`` items at a time: of the errors only the first
    MAX_LISTED_ERRORS are built, the others counted (CappedValidationError), and the
    deadline is looked at between chunks. A field of ``shapes`` becomes a float64 array of
    items of its shape, filled a chunk at a time (the route computes on arrays); the others
    stay lists. The other fields are validated by the model itself, with each list cut to
    one item; the model is then assembled from the parts, each validated once. A body of
    100,000 tensors whose 2.7 million entries are strings is answered in about as long as
    a valid one takes to validate, and holds one chunk's errors at a time (before: 2.7
    million errors built, 45-75 s, 5 GB)."""
    if not isinstance(doc, dict):
        return _whole(model, doc)
    shapes = shapes or {}
    lists = [f for f in fields if isinstance(doc.get(f), (list, Items)) and len(doc[f])]
    for f in lists:
        if len(doc[f]) > limit:
            raise RequestLimitError(f"{f} has {len(doc[f])} items; this service accepts at "
                                    f"most {limit}", field=f)
    listed: dict[str, list[Any]] = {}            # the first errors of each list
    total = 0
    validated: dict[str, Any] = {}
    firsts: dict[str, list[Any]] = {}
    for f in lists:
        adapter = _items_adapter(model, f)
        items = doc[f]
        n = len(items)
        shape = shapes.get(f)
        out: Any = np.empty((n, *shape)) if shape is not None else []
        mine = listed[f] = []
        for start in range(0, n, CHUNK):
            check_deadline(deadline)
            part = _slice(items, start, min(start + CHUNK, n))
            if not start:
                firsts[f] = part[:1]
            try:
                chunk = adapter.validate_python(part)
            except ValidationError as exc:
                total += exc.error_count()
                out = None                         # no answer: its memory goes now
                room = MAX_LISTED_ERRORS - len(mine)
                if room > 0:
                    for e in exc.errors(include_url=False, include_input=False)[:room]:
                        index = start + int(e["loc"][0])
                        mine.append({**e, "loc": ("body", f, index, *e["loc"][1:])})
                continue
            if total:
                continue
            if shape is not None:
                out[start:start + len(chunk)] = chunk
            else:
                out.extend(chunk)
        validated[f] = out
    others: list[Any] = []
    try:
        small = model.model_validate({**doc, **firsts})
    except ValidationError as exc:
        # the lists' items were counted above: only the other fields' errors count here
        others = [{**e, "loc": ("body", *e["loc"])}
                  for e in exc.errors(include_url=False, include_input=False)
                  if not (e["loc"] and e["loc"][0] in validated and len(e["loc"]) > 1)]
        total += len(others)
        small = None
    if total or small is None:
        errors = _in_field_order(model, listed, others)
        raise CappedValidationError(errors, max(total, len(errors)))
    values = {name: getattr(small, name) for name in small.model_fields_set}
    values.update(validated)
    return model.model_construct(_fields_set=small.model_fields_set, **values)


def _in_field_order(model: type[BaseModel], listed: dict[str, list[Any]],
                    others: list[Any]) -> list[Any]:
    """The first MAX_LISTED_ERRORS errors, in the order in which the model validating the
    whole body lists them: by field, as declared, then the others (unknown fields)."""
    by_field: dict[str, list[Any]] = {name: list(errors) for name, errors in listed.items()}
    rest: list[Any] = []
    for e in others:
        name = e["loc"][1] if len(e["loc"]) > 1 else None
        (by_field.setdefault(name, []) if name in model.model_fields else rest).append(e)
    ordered = [e for name in model.model_fields for e in by_field.get(name, ())]
    return (ordered + rest)[:MAX_LISTED_ERRORS]


def _whole(model: type[BaseModel], doc: Any) -> Any:
    """A body that is no object: the model's own (single) error."""
    try:
        return model.model_validate(doc)
    except ValidationError as exc:
        errors = [{**e, "loc": ("body", *e["loc"])}
                  for e in exc.errors(include_url=False, include_input=False)]
        raise CappedValidationError(errors[:MAX_LISTED_ERRORS], exc.error_count()) from None
