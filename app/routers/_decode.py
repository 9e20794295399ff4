"""JSON bodies of the batch routes: parsed by orjson, validated in chunks with errors capped.

The lists of a batch body are counted before any item is validated, then validated a chunk
at a time, with the deadline looked at between chunks and only the first MAX_LISTED_ERRORS
errors built (``validate_bulk``): a body of 100,000 tensors of strings is refused in about
as long as a valid one takes to validate.
"""

from __future__ import annotations

import json
import time
from functools import cache
from typing import Any

import orjson
from pydantic import BaseModel, ConfigDict, TypeAdapter, ValidationError

from app.errors import MAX_LISTED_ERRORS, CappedValidationError, RequestLimitError
from app.geometry.errors import DeadlineExceeded

# Items validated per pydantic call: the errors of one chunk are all that is ever built
# beyond the listed ones (at most 256 x 27 for tensors of strings).
CHUNK = 256


class MalformedJson(Exception):
    """A body sent as JSON that is not JSON (answered 400 malformed_json)."""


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


@cache
def _items_adapter(model: type[BaseModel], field: str) -> TypeAdapter[Any]:
    """Validates the items of ``model.field`` (a list) as the model does, strict, without
    the list's own length bounds (the service's limit is TRIFOCAL_MAX_BATCH_ITEMS)."""
    annotation: Any = model.model_fields[field].annotation
    return TypeAdapter(annotation, config=ConfigDict(strict=True))


def check_deadline(deadline: float | None) -> None:
    if deadline is not None and time.monotonic() > deadline:
        raise DeadlineExceeded("the request ran past its deadline")


def validate_bulk(model: type[BaseModel], doc: Any, fields: tuple[str, ...], limit: int,
                  deadline: float | None) -> Any:
    """``doc`` (parsed JSON) validated as ``model``, whose ``fields`` are lists of items.

    Each list is first counted (RequestLimitError past ``limit``, before any validation),
    then validated ``CHUNK`` items at a time: of the errors only the first
    MAX_LISTED_ERRORS are built, the others counted (CappedValidationError), and the
    deadline is looked at between chunks. The other fields are validated by the model
    itself, with each list cut to one item; the model is then assembled from the parts, each
    validated once. A body of 100,000 tensors whose 2.7 million entries are strings is
    answered in about as long as a valid one takes to validate, and holds one chunk's
    errors at a time (before: 2.7 million errors built, 45-75 s, 5 GB)."""
    if not isinstance(doc, dict):
        return _whole(model, doc)
    lists = [f for f in fields if isinstance(doc.get(f), list) and doc[f]]
    for f in lists:
        if len(doc[f]) > limit:
            raise RequestLimitError(f"{f} has {len(doc[f])} items; this service accepts at "
                                    f"most {limit}", field=f)
    errors: list[Any] = []
    total = 0
    validated: dict[str, list[Any]] = {}
    for f in lists:
        adapter = _items_adapter(model, f)
        items = doc[f]
        out: list[Any] = []
        for start in range(0, len(items), CHUNK):
            check_deadline(deadline)
            try:
                chunk = adapter.validate_python(items[start:start + CHUNK])
            except ValidationError as exc:
                total += exc.error_count()
                room = MAX_LISTED_ERRORS - len(errors)
                if room > 0:
                    for e in exc.errors(include_url=False, include_input=False)[:room]:
                        index = start + int(e["loc"][0])
                        errors.append({**e, "loc": ("body", f, index, *e["loc"][1:])})
                continue
            if not total:
                out.extend(chunk)
        validated[f] = out
    try:
        small = model.model_validate({**doc, **{f: doc[f][:1] for f in lists}})
    except ValidationError as exc:
        # the lists' items were counted above: only the other fields' errors count here
        others = [{**e, "loc": ("body", *e["loc"])}
                  for e in exc.errors(include_url=False, include_input=False)
                  if not (e["loc"] and e["loc"][0] in validated and len(e["loc"]) > 1)]
        total += len(others)
        errors += others[:MAX_LISTED_ERRORS - len(errors)]
        small = None
    if total or small is None:
        raise CappedValidationError(errors, max(total, len(errors)))
    values = {name: getattr(small, name) for name in small.model_fields_set}
    values.update(validated)
    return model.model_construct(_fields_set=small.model_fields_set, **values)


def _whole(model: type[BaseModel], doc: Any) -> Any:
    """A body that is no object: the model's own (single) error."""
    try:
        return model.model_validate(doc)
    except ValidationError as exc:
        errors = [{**e, "loc": ("body", *e["loc"])}
                  for e in exc.errors(include_url=False, include_input=False)]
        raise CappedValidationError(errors[:MAX_LISTED_ERRORS], exc.error_count()) from None
