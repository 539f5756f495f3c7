"""Pure ASGI middleware (no BaseHTTPMiddleware: it costs tens of microseconds a request).

* `RequestContextMiddleware`: takes the client's `X-Request-ID` (when it is a sane token) or makes one, sets it
  for the logs of the request, echoes it in the response, counts the request and its latency by route template,
  and writes one structured access-log line.
* `BodyLimitMiddleware`: refuses a body over the limit with 413 before reading it (by Content-Length), and stops
  reading a chunked body as soon as it passes the limit.
"""

from __future__ import annotations

import logging
import re
import time
import uuid

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from neckhead.inference.errors import ApiError, error_response
from neckhead.inference.logs import reset_request_id, set_request_id
from neckhead.inference.metrics import Metrics

access_log = logging.getLogger("neckhead.inference.access")
_ID_RE = re.compile(rb"[A-Za-z0-9._:\-]{1,128}")
_METHODS = frozenset({"GET", "POST", "PUT", "PATCH", "DELETE", "HEAD", "OPTIONS"})


class RequestContextMiddleware:
    def __init__(self, app: ASGIApp, metrics: Metrics, access_log_enabled: bool = True) -> None:
        self.app, self.metrics, self.access_log = app, metrics, access_log_enabled

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        rid_bytes = b""
        for key, value in scope["headers"]:
            if key == b"x-request-id":
                if _ID_RE.fullmatch(value):
                    rid_bytes = value
                break
        if not rid_bytes:
            rid_bytes = uuid.uuid4().hex.encode()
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
            method = scope["method"] if scope["method"] in _METHODS else "OTHER"
            self.metrics.observe_request(template, method, status, seconds)
            if self.access_log and access_log.isEnabledFor(logging.INFO):
                client = scope.get("client")
                # makeRecord + handle, not .info(): .info() walks the (deep) stack to find its caller, which cost
                # more than the rest of the request's logging together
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
            reset_request_id(token)


class BodyLimitMiddleware:
    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length: bytes | None = None
        for key, value in scope["headers"]:
            if key == b"content-length":
                length = value
                break
        if length is not None:
            if not length.isdigit():
                await error_response(scope["path"], 400, f"invalid Content-Length {length.decode('latin-1')!r}")(
                    scope, receive, send
                )
                return
            if int(length) > self.max_bytes:
                await error_response(
                    scope["path"], 413, f"the body is {int(length)} bytes; the limit is {self.max_bytes} bytes"
                )(scope, receive, send)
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
                    raise ApiError(413, f"the body exceeds the limit of {limit} bytes")
            return message

        await self.app(scope, limited_receive, send)
