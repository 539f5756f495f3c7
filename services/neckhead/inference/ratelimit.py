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

from starlette.responses import Response
from starlette.types import ASGIApp, Receive, Scope, Send

from neckhead.inference.errors import error_response
from neckhead.ratelimit import TokenBuckets

__all__ = ["RateLimitMiddleware", "RateLimiter", "TokenBuckets"]

EXEMPT_PREFIXES = ("/v2/health/", "/metrics")


class RateLimiter:
    """The buckets of one app, shared by the middleware and the hot path (`neckhead.inference.hotpath`)."""

    def __init__(self, rate: float, burst: int, clock: Callable[[], float] = time.monotonic) -> None:
        self.buckets = TokenBuckets(rate, burst, clock) if rate > 0 else None

    def refusal(self, scope: Scope) -> Response | None:
        """The 429 for a request over its client's limit; None when it may go on (or is never limited)."""
        path: str = scope.get("path", "")
        b = self.buckets
        if b is None or scope["type"] != "http" or path.startswith(EXEMPT_PREFIXES):
            return None
        client = scope.get("client")
        wait = b.take(client[0] if client else "-")
        if wait <= 0.0:
            return None
        retry = max(1, math.ceil(wait))
        return error_response(
            path,
            429,
            f"too many requests from this client address: at most {b.rate:g} "
            f"a second (bursts of {b.burst:g}); retry in {retry} s",
            headers={"Retry-After": str(retry)},
        )


class RateLimitMiddleware:
    def __init__(
        self,
        app: ASGIApp,
        rate: float = 0.0,
        burst: int = 1,
        clock: Callable[[], float] = time.monotonic,
        limiter: RateLimiter | None = None,
    ) -> None:
        self.app = app
        self.limiter = limiter if limiter is not None else RateLimiter(rate, burst, clock)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        refusal = self.limiter.refusal(scope)
        if refusal is None:
            await self.app(scope, receive, send)
            return
        await refusal(scope, receive, send)
