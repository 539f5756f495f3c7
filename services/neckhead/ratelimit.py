"""Token buckets, one per key (a client address): the rate limit every service shares (stdlib only).

Each key may take `rate` tokens a second on average and `burst` at once; `take` answers 0 (allowed) or the seconds
until a token is back (what a 429's Retry-After says). Memory is bounded: past `max_clients` keys the full (idle)
buckets are dropped, a full bucket being the same as a new one.
"""

from __future__ import annotations

import time
from collections.abc import Callable

MAX_CLIENTS = 65_536
"""Buckets kept before idle ones are dropped."""


class TokenBuckets:
    """One bucket per key: `rate` tokens a second up to `burst`; `take` answers 0 (allowed) or the seconds to wait."""

    def __init__(
        self, rate: float, burst: int, clock: Callable[[], float] = time.monotonic, max_clients: int = MAX_CLIENTS
    ) -> None:
        self.rate, self.burst, self.clock, self.max_clients = rate, float(burst), clock, max_clients
        self._buckets: dict[str, tuple[float, float]] = {}  # key -> (tokens, time of that count)

    def take(self, key: str) -> float:
        now = self.clock()
        tokens, then = self._buckets.get(key, (self.burst, now))
        tokens = min(self.burst, tokens + (now - then) * self.rate)
        if tokens >= 1.0:
            if key not in self._buckets and len(self._buckets) >= self.max_clients:
                self._prune(now)
            self._buckets[key] = (tokens - 1.0, now)
            return 0.0
        self._buckets[key] = (tokens, now)
        return (1.0 - tokens) / self.rate

    def _prune(self, now: float) -> None:
        full_after = self.burst / self.rate
        self._buckets = {k: v for k, v in self._buckets.items() if now - v[1] < full_after}
        if len(self._buckets) >= self.max_clients:  # all busy: forget the oldest half rather than grow
            keep = sorted(self._buckets.items(), key=lambda kv: kv[1][1])[len(self._buckets) // 2 :]
            self._buckets = dict(keep)
