"""Error bodies: RFC 9457 problem+json on /v1 (and everything outside /v2), the OIP `{"error": ...}` under /v2.

Every error leaves through `error_response`, whichever layer raises it (a route, FastAPI's parameter validation,
Starlette's 404/405, the body-size middleware, or an unexpected exception, which is logged and answered 500).
"""

from __future__ import annotations

import logging
from http import HTTPStatus
from typing import Any

import orjson
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import ClientDisconnect
from starlette.responses import Response

from neckhead.inference.logs import request_id

PROBLEM_JSON = "application/problem+json"
log = logging.getLogger("neckhead.inference.errors")


class ApiError(Exception):
    """An error with its HTTP status and a message that says exactly what is wrong."""

    def __init__(
        self, status: int, detail: str, *, extra: dict[str, Any] | None = None, headers: dict[str, str] | None = None
    ) -> None:
        super().__init__(detail)
        self.status, self.detail, self.extra, self.headers = status, detail, extra or {}, headers


def is_oip_path(path: str) -> bool:
    return path == "/v2" or path.startswith("/v2/")


def error_response(
    path: str, status: int, detail: str, *, extra: dict[str, Any] | None = None, headers: dict[str, str] | None = None
) -> Response:
    if is_oip_path(path):
        return Response(
            orjson.dumps({"error": detail}), status_code=status, media_type="application/json", headers=headers
        )
    try:
        title = HTTPStatus(status).phrase
    except ValueError:
        title = "Error"
    body: dict[str, Any] = {"type": "about:blank", "title": title, "status": status, "detail": detail, "instance": path}
    rid = request_id()
    if rid:
        body["request_id"] = rid
    body.update(extra or {})
    return Response(orjson.dumps(body), status_code=status, media_type=PROBLEM_JSON, headers=headers)


def _validation_message(exc: RequestValidationError) -> str:
    parts = []
    for error in exc.errors():
        where = ".".join(str(p) for p in error.get("loc", ()))
        parts.append(f"{where}: {error.get('msg', 'invalid')}")
    return "; ".join(parts) or "invalid request"


async def _api_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, ApiError)
    return error_response(request.url.path, exc.status, exc.detail, extra=exc.extra, headers=exc.headers)


async def _http_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, StarletteHTTPException)
    path = request.url.path
    detail = str(exc.detail)
    if exc.status_code == 404 and detail == "Not Found":
        detail = f"no such endpoint: {request.method} {path} (see /docs)"
    elif exc.status_code == 405:
        detail = f"{request.method} is not allowed on {path}"
    return error_response(path, exc.status_code, detail, headers=dict(exc.headers) if exc.headers else None)


async def _validation_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, RequestValidationError)
    path = request.url.path
    return error_response(path, 400 if is_oip_path(path) else 422, _validation_message(exc))


CLIENT_CLOSED = 499
"""nginx's status for a client that hung up before its request was read: logged and counted, never sent."""


def client_gone(path: str) -> Response:
    log.info("client disconnected before its request was read", extra={"path": path})
    return Response(status_code=CLIENT_CLOSED)


def unexpected(path: str, exc: BaseException) -> Response:
    log.error("unhandled error", exc_info=exc, extra={"path": path})
    return error_response(
        path, 500, f"internal error ({type(exc).__name__}); see the server log for request {request_id() or '?'}"
    )


async def _client_gone(request: Request, exc: Exception) -> Response:
    return client_gone(request.url.path)


async def _unexpected(request: Request, exc: Exception) -> Response:
    return unexpected(request.url.path, exc)


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(ApiError, _api_error)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(ClientDisconnect, _client_gone)
    app.add_exception_handler(Exception, _unexpected)
