"""The per-client token bucket of the inference API: 429 with Retry-After and the error body of the path's API,
separate buckets per client address, never on the probes or /metrics, and off with a rate of 0."""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.testclient import TestClient
from inference_fixtures import DEEP, ModelSet, make_settings

from neckhead.inference.app import create_app
from neckhead.inference.ratelimit import TokenBuckets
from neckhead.inference.settings import InferenceSettings


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_a_bucket_allows_its_burst_then_the_rate_and_says_how_long_to_wait() -> None:
    clock = FakeClock()
    buckets = TokenBuckets(rate=2.0, burst=3, clock=clock)
    assert [buckets.take("a") for _ in range(3)] == [0.0, 0.0, 0.0]
    assert buckets.take("a") == 0.5  # one token comes back every 0.5 s
    assert buckets.take("b") == 0.0  # another address has its own bucket
    clock.t += 0.5
    assert buckets.take("a") == 0.0 and buckets.take("a") > 0
    clock.t += 10
    assert [buckets.take("a") for _ in range(4)] == [0.0, 0.0, 0.0, 0.5]  # refilled to the burst, no more


def test_idle_buckets_are_dropped_so_many_addresses_cannot_grow_memory() -> None:
    clock = FakeClock()
    buckets = TokenBuckets(rate=10.0, burst=1, clock=clock, max_clients=100)
    for i in range(1000):
        clock.t += 0.5  # each bucket is full again long before the next prune
        assert buckets.take(f"10.0.{i // 256}.{i % 256}") == 0.0
    assert len(buckets._buckets) <= 100


def _limited_app(client: TestClient, models: ModelSet, rate: float, burst: int) -> FastAPI:
    manager = client.app.state.service.manager  # type: ignore[attr-defined]
    return create_app(make_settings(models.registry, rate_limit_per_s=rate, rate_limit_burst=burst), manager)


def _limited_client(client: TestClient, models: ModelSet, rate: float, burst: int, address: str) -> TestClient:
    return TestClient(_limited_app(client, models, rate, burst), client=(address, 50000))


def test_over_the_limit_is_429_problem_json_with_retry_after(client: TestClient, models: ModelSet) -> None:
    with _limited_client(client, models, 0.01, 2, "192.0.2.1") as c:
        assert [c.get(f"/v1/models/{DEEP}").status_code for _ in range(2)] == [200, 200]
        r = c.get(f"/v1/models/{DEEP}")
        assert r.status_code == 429 and r.headers["content-type"] == "application/problem+json"
        assert int(r.headers["retry-after"]) >= 1
        body = r.json()
        assert body["status"] == 429 and "too many requests" in body["detail"] and body["request_id"]
        oip = c.post(f"/v2/models/{DEEP}/infer", json={"inputs": []})
        assert oip.status_code == 429 and "error" in oip.json() and "retry-after" in oip.headers
        # the probes and the metrics are never limited
        assert c.get("/v2/health/live").status_code == 200 and c.get("/v2/health/ready").status_code == 200
        assert c.get("/metrics").status_code == 200


def test_each_client_address_has_its_own_bucket(client: TestClient, models: ModelSet) -> None:
    app = _limited_app(client, models, 0.01, 1)
    with TestClient(app, client=("192.0.2.2", 50000)) as a, TestClient(app, client=("192.0.2.3", 50000)) as b:
        assert a.get("/v1/models").status_code == 200 and a.get("/v1/models").status_code == 429
        assert b.get("/v1/models").status_code == 200 and b.get("/v1/models").status_code == 429


def test_the_defaults_are_generous_and_zero_turns_the_limit_off(client: TestClient, models: ModelSet) -> None:
    defaults = InferenceSettings(models=["x"])
    assert defaults.rate_limit_per_s >= 10_000 and defaults.rate_limit_burst >= 10_000  # above any bench's rate
    with _limited_client(client, models, 0.0, 1, "192.0.2.4") as c:
        assert {c.get("/v1/models").status_code for _ in range(20)} == {200}
