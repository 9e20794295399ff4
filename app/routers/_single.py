"""The route class of the fixed-size JSON routes: one model validated from the bytes.

FastAPI's request handling of a route whose only parameter is its JSON body: read the body,
``json.loads`` it, solve the dependencies (the body is one), validate the model from the
Python objects, call the endpoint. For a route that then computes a single item in a few
tens of microseconds this is a large part of the request. ``SingleBodyRoute`` does the same
in fewer steps when it can: the body's bytes validated straight into the model by pydantic's
own JSON parser (``model_validate_json``), and the endpoint called with it. Anything else
(another content type, an empty body, a body the model refuses, a route with other
parameters) goes to FastAPI's handler, which answers it as before, errors included, so that
the answers do not depend on which way a request went (tests/api/test_single_route.py sends
the same bodies both ways).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import Request, Response
from fastapi.routing import APIRoute
from pydantic import BaseModel, ValidationError

from ._media import is_json, media_type


def single_body_model(route: APIRoute) -> type[BaseModel] | None:
    """The request model of a route that takes nothing but one JSON body, named ``body``,
    in an ``async`` endpoint that returns its own Response; None for any other route."""
    d = route.dependant
    if (d.path_params or d.query_params or d.header_params or d.cookie_params
            or d.dependencies or len(d.body_params) != 1 or d.request_param_name
            or d.http_connection_param_name or d.response_param_name
            or d.background_tasks_param_name or d.security_scopes_param_name
            or not inspect.iscoroutinefunction(route.endpoint)):
        return None
    field = d.body_params[0]
    returns = inspect.signature(route.endpoint).return_annotation
    model = field.field_info.annotation
    if (field.name != "body" or returns not in (Response, "Response")
            or not (isinstance(model, type) and issubclass(model, BaseModel))):
        return None
    return model


class SingleBodyRoute(APIRoute):
    """An APIRoute whose requests with a JSON body the model accepts skip FastAPI's
    generic request handling (module docstring)."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        model = single_body_model(self)
        if model is None:
            return handler
        endpoint = self.endpoint
        validate = model.model_validate_json

        async def single(request: Request) -> Response:
            ctype = b""
            for name, value in request.scope["headers"]:
                if name == b"content-type":
                    ctype = value
                    break
            if is_json(media_type(ctype.decode("latin-1"))):
                raw = await request.body()
                if raw:
                    try:
                        body = validate(raw)
                    except ValidationError:
                        pass                 # FastAPI's path words the errors, as elsewhere
                    else:
                        result: Response = await endpoint(body=body)
                        return result
            return await handler(request)

        return single
