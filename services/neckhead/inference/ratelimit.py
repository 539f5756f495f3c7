"""Per-client rate limit of the inference API: a token bucket per client address (pure ASGI, about a microsecond).

Each address may send `rate` requests a second on average and `burst` at once; a request over the limit gets 429
with `Retry-After` (whole seconds until a token is back) and the usual error body (problem+json on /v1, the OIP
`{"error"}` shape under /v2). The probes (`/v2/health/...`) and `/metrics` are never limited: a kubelet or a
scraper must not be locked out by a busy client on the same node. Behind the web front's reverse proxy the address
is the one uvicorn's proxy-headers handling puts in the scope (NECKHEAD_PROXY_HEADERS, NECKHEAD_FORWARDED_ALLOW_IPS).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from starlette.types import ASGIApp, Receive, Scope, Send

from neckhead.inference.errors import error_response
from neckhead.ratelimit import TokenBuckets

__all__ = ["RateLimitMiddleware", "TokenBuckets"]

EXEMPT_PREFIXES = ("/v2/health/", "/metrics")


class RateLimitMiddleware:
    def __init__(self, app: ASGIApp, rate: float, burst: int, clock: Callable[[], float] = time.monotonic) -> None:
        self.app = app
        self.buckets = TokenBuckets(rate, burst, clock) if rate > 0 else None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path: str = scope.get("path", "")
        if self.buckets is None or scope["type"] != "http" or path.startswith(EXEMPT_PREFIXES):
            await self.app(scope, receive, send)
            return
        client = scope.get("client")
        wait = self.buckets.take(client[0] if client else "-")
        if wait <= 0.0:
            await self.app(scope, receive, send)
            return
        retry = max(1, math.ceil(wait))
        b = self.buckets
        response = error_response(
            path,
            429,
            f"too many requests from this client address: at most {b.rate:g} "
            f"a second (bursts of {b.burst:g}); retry in {retry} s",
            headers={"Retry-After": str(retry)},
        )
        await response(scope, receive, send)
