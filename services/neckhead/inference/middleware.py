"""Pure ASGI middleware (no BaseHTTPMiddleware: it costs tens of microseconds a request).

* `RequestContextMiddleware`: takes the client's `X-Request-ID` (when it is a sane token) or makes one, sets it
  for the logs of the request, echoes it in the response, counts the request and its latency by route template,
  and writes one structured access-log line.
* `BodyLimitMiddleware`: refuses a body over the limit with 413 before reading it (by Content-Length), and stops
  reading a chunked body as soon as it passes the limit.

Their pieces (`request_id_bytes`, `record_request`, `content_length`, `length_refusal`, `over_limit`) are plain
functions, which the hot routes' path in front of the stack (neckhead.inference.hotpath) calls too.
"""

from __future__ import annotations

import logging
import os
import re
import time

from starlette.responses import Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from neckhead.inference.errors import ApiError, error_response
from neckhead.inference.logs import reset_request_id, set_request_id
from neckhead.inference.metrics import Metrics

access_log = logging.getLogger("neckhead.inference.access")
_ID_RE = re.compile(rb"[A-Za-z0-9._:\-]{1,128}")
_METHODS = frozenset({"GET", "POST", "PUT", "PATCH", "DELETE", "HEAD", "OPTIONS"})


def request_id_bytes(headers: list[tuple[bytes, bytes]]) -> bytes:
    """The client's `X-Request-ID` when it is a sane token, else a new one (32 hex digits)."""
    for key, value in headers:
        if key == b"x-request-id":
            if _ID_RE.fullmatch(value):
                return value
            break
    return os.urandom(16).hex().encode()  # as random as uuid4().hex, without building a UUID


def method_label(method: str) -> str:
    return method if method in _METHODS else "OTHER"


def record_request(
    metrics: Metrics, log_enabled: bool, scope: Scope, rid: str, template: str, status: int, seconds: float
) -> None:
    """Count one finished request by route template (and its latency), and write its access-log line."""
    method = method_label(scope["method"])
    metrics.observe_request(template, method, status, seconds)
    if log_enabled and access_log.isEnabledFor(logging.INFO):
        client = scope.get("client")
        # makeRecord + handle, not .info(): .info() walks the (deep) stack to find its caller, which cost more than
        # the rest of the request's logging together
        access_log.handle(
            access_log.makeRecord(
                access_log.name,
                logging.INFO,
                "access",
                0,
                "request",
                (),
                None,
                extra={
                    "request_id": rid,
                    "method": method,
                    "path": scope["path"],
                    "route": template,
                    "status": status,
                    "duration_ms": round(seconds * 1e3, 3),
                    "client": client[0] if client else None,
                },
            )
        )


class RequestContextMiddleware:
    def __init__(self, app: ASGIApp, metrics: Metrics, access_log_enabled: bool = True) -> None:
        self.app, self.metrics, self.access_log = app, metrics, access_log_enabled

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        rid_bytes = request_id_bytes(scope["headers"])
        rid = rid_bytes.decode()
        token = set_request_id(rid)
        status = 500
        start = time.perf_counter()

        async def send_with_id(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
                message["headers"] = [*message.get("headers", ()), (b"x-request-id", rid_bytes)]
            await send(message)

        self.metrics.in_flight_count += 1
        try:
            await self.app(scope, receive, send_with_id)
        finally:
            seconds = time.perf_counter() - start
            self.metrics.in_flight_count -= 1
            route = scope.get("route")
            template = getattr(route, "path", None) or "unmatched"
            record_request(self.metrics, self.access_log, scope, rid, template, status, seconds)
            reset_request_id(token)


def content_length(headers: list[tuple[bytes, bytes]]) -> bytes | None:
    """The first Content-Length header's value, if any."""
    for key, value in headers:
        if key == b"content-length":
            return value
    return None


def length_refusal(path: str, length: bytes, max_bytes: int) -> Response | None:
    """400 for a malformed Content-Length, 413 for one over `max_bytes`; None when it is fine."""
    if not length.isdigit():
        return error_response(path, 400, f"invalid Content-Length {length.decode('latin-1')!r}")
    if int(length) > max_bytes:
        return error_response(path, 413, f"the body is {int(length)} bytes; the limit is {max_bytes} bytes")
    return None


def over_limit(limit: int) -> ApiError:
    """What a chunked body that passes the limit gets (413), as soon as it does."""
    return ApiError(413, f"the body exceeds the limit of {limit} bytes")


class BodyLimitMiddleware:
    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = content_length(scope["headers"])
        if length is not None:
            refusal = length_refusal(scope["path"], length, self.max_bytes)
            if refusal is not None:
                await refusal(scope, receive, send)
                return
            await self.app(scope, receive, send)
            return
        received = 0
        limit = self.max_bytes

        async def limited_receive() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise over_limit(limit)
            return message

        await self.app(scope, limited_receive, send)
