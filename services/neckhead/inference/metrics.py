"""Prometheus metrics of one app (its own registry, so several apps in one process never collide)."""

from __future__ import annotations

from typing import Any

from prometheus_client import CONTENT_TYPE_LATEST, CollectorRegistry, Counter, Gauge, Histogram, generate_latest

_LATENCY_BUCKETS = (
    0.0001,
    0.00025,
    0.0005,
    0.00075,
    0.001,
    0.0015,
    0.002,
    0.003,
    0.005,
    0.0075,
    0.01,
    0.025,
    0.05,
    0.1,
    0.25,
    0.5,
    1.0,
    2.5,
    5.0,
)
_BATCH_BUCKETS = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 2048, 4096, 8192, 16384)


class Metrics:
    content_type = CONTENT_TYPE_LATEST

    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        r = self.registry
        self.requests = Counter(
            "neckhead_http_requests",
            "HTTP requests by route template, method and status",
            ["route", "method", "status"],
            registry=r,
        )
        self.latency = Histogram(
            "neckhead_http_request_duration_seconds",
            "HTTP request latency by route",
            ["route"],
            buckets=_LATENCY_BUCKETS,
            registry=r,
        )
        self.in_flight_count = 0
        """Requests being handled; read by the gauge at scrape time (no lock per request)."""
        self.in_flight = Gauge("neckhead_http_requests_in_flight", "HTTP requests being handled", registry=r)
        self.in_flight.set_function(lambda: self.in_flight_count)
        self.inference = Histogram(
            "neckhead_inference_duration_seconds",
            "ONNX Runtime time per request",
            ["model"],
            buckets=_LATENCY_BUCKETS,
            registry=r,
        )
        self.batch = Histogram(
            "neckhead_inference_batch_size", "rows per inference", ["model"], buckets=_BATCH_BUCKETS, registry=r
        )
        self.serving_version = Gauge(
            "neckhead_model_serving_version", "the version each model name serves", ["model"], registry=r
        )
        self.loaded = Gauge(
            "neckhead_model_loaded",
            "1 for every loaded model version",
            ["model", "version", "arch", "sha256"],
            registry=r,
        )
        self.swaps = Counter("neckhead_model_swaps", "hot swaps (promotions) applied", ["model"], registry=r)
        self.ready = Gauge("neckhead_ready", "1 when every model is loaded and warmed up", registry=r)
        self._request_children: dict[tuple[str, str, int], Any] = {}
        self._latency_children: dict[str, Any] = {}
        self._model_children: dict[str, tuple[Any, Any]] = {}

    def observe_request(self, route: str, method: str, status: int, seconds: float) -> None:
        key = (route, method, status)
        counter = self._request_children.get(key)
        if counter is None:
            counter = self._request_children[key] = self.requests.labels(route, method, str(status))
        counter.inc()
        hist = self._latency_children.get(route)
        if hist is None:
            hist = self._latency_children[route] = self.latency.labels(route)
        hist.observe(seconds)

    def observe_inference(self, model: str, rows: int, seconds: float) -> None:
        """ONNX Runtime time and rows per run (the batch histogram's _sum counts the states inferred)."""
        children = self._model_children.get(model)
        if children is None:
            children = self._model_children[model] = (self.inference.labels(model), self.batch.labels(model))
        children[0].observe(seconds)
        children[1].observe(rows)

    def set_models(self, loaded: list[tuple[str, int | None, str, str]], serving: dict[str, int | None]) -> None:
        self.loaded.clear()
        for name, version, arch, sha in loaded:
            self.loaded.labels(name, "0" if version is None else str(version), arch, sha).set(1)
        for name, version in serving.items():
            self.serving_version.labels(name).set(0 if version is None else version)

    def render(self) -> bytes:
        data: bytes = generate_latest(self.registry)
        return data
