"""The per-tick routes answered straight from ASGI messages, in front of FastAPI's stack.

`POST /v1/activations` and the OIP `infer` routes get here what the middleware stack and their Starlette routes give
them (request id, metrics, access log, rate limit, body limit, the same answers and error bodies), from the same
functions, in one call: the framework layers a request otherwise passes (error and telemetry middleware, the
exception middleware, the exit stack, the router, the route's request/response wrappers) cost about as much as ONNX
Runtime's own batch-1 run here (docs/inference-api.md). Anything else, these paths under a `root_path`, and every
request while OpenTelemetry is on (its spans live in that stack) go through the stack, where the same routes still
answer (`app._hot_routes`, which call the handlers below).
"""

from __future__ import annotations

import time
from collections.abc import Awaitable, Callable
from typing import Any

from starlette.datastructures import QueryParams
from starlette.requests import ClientDisconnect
from starlette.responses import Response
from starlette.routing import compile_path
from starlette.types import Message, Receive, Scope, Send

from neckhead.inference.errors import ApiError, client_gone, error_response, unexpected
from neckhead.inference.logs import reset_request_id, set_request_id
from neckhead.inference.metrics import Metrics
from neckhead.inference.middleware import content_length, length_refusal, over_limit, record_request, request_id_bytes
from neckhead.inference.oip import HEADER_LENGTH
from neckhead.inference.ratelimit import RateLimiter
from neckhead.inference.service import InferenceService

RawHeaders = list[tuple[bytes, bytes]]
Answer = tuple[bytes, RawHeaders]
"""A hot route's answer: the body and its headers (content-type among them; content-length is added on sending)."""
Handler = Callable[[InferenceService, Scope, dict[str, Any], bytes], Awaitable[Answer]]

ACTIVATIONS = "/v1/activations"
INFER = "/v2/models/{name}/infer"
INFER_VERSION = "/v2/models/{name}/versions/{version}/infer"
_JSON = (b"content-type", b"application/json")
_HEADER_LENGTH = HEADER_LENGTH.encode()
_TRUE, _FALSE = frozenset({"1", "true", "yes", "on"}), frozenset({"0", "false", "no", "off"})


def query_flag(query_string: bytes, name: str) -> bool:
    """A boolean query parameter (absent: False), parsed as Starlette parses it (the last value wins); 422 when it
    is not a boolean."""
    if not query_string:
        return False
    value = QueryParams(query_string).get(name)
    if value is None:
        return False
    if value.lower() in _TRUE:
        return True
    if value.lower() in _FALSE:
        return False
    raise ApiError(422, f"query.{name}: {value!r} is not a boolean (true/false)")


def _header(headers: RawHeaders, name: bytes) -> str | None:
    """The first value of a header (names are lower case in ASGI), as Starlette's Headers.get gives it."""
    for key, value in headers:
        if key == name:
            return value.decode("latin-1")
    return None


async def activations(service: InferenceService, scope: Scope, params: dict[str, Any], body: bytes) -> Answer:
    content = await service.activations(body, query_flag(scope.get("query_string", b""), "muscles"))
    return content, [_JSON]


async def infer(service: InferenceService, scope: Scope, params: dict[str, Any], body: bytes) -> Answer:
    headers = scope["headers"]
    length, encoding = _header(headers, _HEADER_LENGTH), _header(headers, b"content-encoding")
    content, out = await service.infer(params["name"], params.get("version"), body, length, encoding)
    return content, [(k.encode("latin-1"), v.encode("latin-1")) for k, v in out.items()]


class HotRoute:
    def __init__(self, template: str, handler: Handler) -> None:
        self.template = template
        """The route's path template: its metrics label, as on the routed path."""
        self.handler = handler
        self.regex, _, self.convertors = compile_path(template)

    def params(self, path: str) -> dict[str, Any] | None:
        """The path parameters when `path` is this route's (Starlette's own regex and convertors), else None."""
        match = self.regex.match(path)
        if match is None:
            return None
        return {key: self.convertors[key].convert(value) for key, value in match.groupdict().items()}


HOT_ROUTES = (HotRoute(INFER, infer), HotRoute(INFER_VERSION, infer), HotRoute(ACTIVATIONS, activations))
"""In the router's order (the first that matches answers)."""


async def read_body(receive: Receive, limit: int | None) -> bytes:
    """The whole request body; with `limit` (a body without Content-Length), 413 as soon as it passes the limit;
    ClientDisconnect if the client goes away first."""
    message = await receive()
    if message["type"] == "http.request" and not message.get("more_body", False):  # the usual: one message
        body: bytes = message.get("body", b"")
        if limit is not None and len(body) > limit:
            raise over_limit(limit)
        return body
    chunks: list[bytes] = []
    received = 0
    while True:
        if message["type"] == "http.request":
            chunk = message.get("body", b"")
            received += len(chunk)
            if limit is not None and received > limit:
                raise over_limit(limit)
            if chunk:
                chunks.append(chunk)
            if not message.get("more_body", False):
                return b"".join(chunks)
        elif message["type"] == "http.disconnect":
            raise ClientDisconnect()
        message = await receive()


class HotPath:
    """Matches and answers the hot routes of one app (its service, metrics and rate limiter)."""

    def __init__(
        self,
        service: InferenceService,
        metrics: Metrics,
        limiter: RateLimiter,
        max_body_bytes: int,
        access_log_enabled: bool,
    ) -> None:
        self.service, self.metrics, self.limiter = service, metrics, limiter
        self.max_body_bytes, self.access_log = max_body_bytes, access_log_enabled

    @staticmethod
    def match(scope: Scope) -> tuple[HotRoute, dict[str, Any]] | None:
        """The hot route of a request and its path parameters; None for anything the full stack answers."""
        if scope["type"] != "http" or scope["method"] != "POST" or scope.get("root_path"):
            return None
        path: str = scope["path"]
        if path != ACTIVATIONS and not path.startswith("/v2/models/"):
            return None
        for route in HOT_ROUTES:
            params = route.params(path)
            if params is not None:
                return route, params
        return None

    async def __call__(
        self, route: HotRoute, params: dict[str, Any], scope: Scope, receive: Receive, send: Send
    ) -> None:
        rid_bytes = request_id_bytes(scope["headers"])
        rid = rid_bytes.decode()
        token = set_request_id(rid)
        status = 500
        start = time.perf_counter()
        self.metrics.in_flight_count += 1
        try:
            status = await self._respond(route, params, scope, receive, send, rid_bytes)
        finally:
            seconds = time.perf_counter() - start
            self.metrics.in_flight_count -= 1
            record_request(self.metrics, self.access_log, scope, rid, route.template, status, seconds)
            reset_request_id(token)

    async def _respond(
        self, route: HotRoute, params: dict[str, Any], scope: Scope, receive: Receive, send: Send, rid: bytes
    ) -> int:
        """Answer one request (the middleware's checks in their order, then the route); the status sent."""
        path: str = scope["path"]
        length = content_length(scope["headers"])
        started = False
        try:
            refusal = self.limiter.refusal(scope)
            if refusal is None and length is not None:
                refusal = length_refusal(path, length, self.max_body_bytes)
            if refusal is None:
                body = await read_body(receive, None if length is not None else self.max_body_bytes)
                content, raw = await route.handler(self.service, scope, params, body)
                raw = [*raw, (b"content-length", str(len(content)).encode()), (b"x-request-id", rid)]
                started = True
                await send({"type": "http.response.start", "status": 200, "headers": raw})
                await send({"type": "http.response.body", "body": content})
                return 200
        except ApiError as exc:
            refusal = error_response(path, exc.status, exc.detail, extra=exc.extra, headers=exc.headers)
        except ClientDisconnect:
            refusal = client_gone(path)
        except Exception as exc:
            # as ServerErrorMiddleware does: answer 500 (unless an answer has started), then re-raise for the server
            if not started:
                await _send(unexpected(path, exc), scope, receive, send, rid)
            raise
        await _send(refusal, scope, receive, send, rid)
        return refusal.status_code


async def _send(response: Response, scope: Scope, receive: Receive, send: Send, rid: bytes) -> None:
    async def send_with_id(message: Message) -> None:
        if message["type"] == "http.response.start":
            message["headers"] = [*message.get("headers", ()), (b"x-request-id", rid)]
        await send(message)

    await response(scope, receive, send_with_id)
