"""The bench's phases, declared as data: what each one sends (route, batch), over how many connections, open loop
at a rate or closed loop, and for how long. `run.py` runs these lists; nothing else decides what is measured."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from neckhead.bench.api.config import ApiBenchConfig
from neckhead.bench.api.payloads import Requests

Route = Literal["v1_json", "oip_json", "oip_binary"]
"""`/v1/activations` (JSON fields), OIP `/v2/models/NAME/infer` with JSON tensors, or with the binary extension."""

OPEN_LOOP_CONNECTIONS = 8


@dataclass(frozen=True)
class PhaseSpec:
    name: str
    route: Route
    batch: int
    connections: int
    rate: float | None = None
    """Requests per second of an open loop (latency from each request's intended send time); None: a closed loop
    (each connection sends its next request when the answer to the last one is in)."""
    duration_s: float | None = None
    """None: the config's `duration_s`."""
    warmup: bool = False
    """Run once before the measured phases, never repeated or reported."""

    @property
    def kind(self) -> str:
        return "closed" if self.rate is None else "open"

    def to_loadgen(self, requests: Requests, cfg: ApiBenchConfig) -> dict[str, Any]:
        """The dict the load generator process takes (pickled: plain data and the pre-serialized requests)."""
        out: dict[str, Any] = {
            "name": self.name,
            "kind": self.kind,
            "requests": payload(requests, self.route, self.batch),
            "duration_s": cfg.duration_s if self.duration_s is None else self.duration_s,
            "max_requests": cfg.max_requests,
            "connections": self.connections,
        }
        if self.rate is not None:
            out["rate"] = self.rate
        return out


def payload(requests: Requests, route: Route, batch: int) -> list[bytes]:
    big = batch > 1
    table = {
        ("v1_json", False): requests.v1_b1,
        ("oip_binary", False): requests.oip_bin_b1,
        ("v1_json", True): requests.v1_big,
        ("oip_json", True): requests.oip_json_big,
        ("oip_binary", True): requests.oip_bin_big,
    }
    if (route, big) not in table:
        raise ValueError(f"no prepared requests for {route} at batch {batch}")
    return table[(route, big)]


def open_rate_name(rate: float) -> str:
    return f"open_{rate:g}_v1_json"


def big_name(big: int, route: Route) -> str:
    return f"b{big}_{route}"


def server_phases(cfg: ApiBenchConfig) -> list[PhaseSpec]:
    """The one-thread server, busy-polling generator: batch-1 latency at `rate`, closed loops over 1..8 connections,
    OIP binary, the open loop at the sustained target, and batch `big` on each route."""
    big, conns = cfg.big_batch, cfg.big_batch_connections
    return [
        PhaseSpec("warmup", "v1_json", 1, 2, duration_s=1.0, warmup=True),
        PhaseSpec(
            open_rate_name(cfg.rate), "v1_json", 1, OPEN_LOOP_CONNECTIONS, rate=cfg.rate, duration_s=2 * cfg.duration_s
        ),
        *(PhaseSpec(f"closed_{c}_v1_json", "v1_json", 1, c) for c in cfg.connections),
        PhaseSpec("closed_4_oip_binary_b1", "oip_binary", 1, 4),
        PhaseSpec(open_rate_name(cfg.sustained_rate), "v1_json", 1, OPEN_LOOP_CONNECTIONS, rate=cfg.sustained_rate),
        *(PhaseSpec(big_name(big, r), r, big, conns) for r in ("oip_json", "oip_binary", "v1_json")),
    ]


def sleeping_generator_phases(cfg: ApiBenchConfig) -> list[PhaseSpec]:
    """One closed loop with a generator that sleeps in epoll (for comparison with the busy-polling one)."""
    return [PhaseSpec("closed_4_v1_json_sleeping_generator", "v1_json", 1, 4)]


def two_thread_phases(cfg: ApiBenchConfig) -> list[PhaseSpec]:
    """The server with 2 spinning ONNX Runtime threads: batch `big` on each route, and batch 1 at `rate`."""
    big, conns = cfg.big_batch, cfg.big_batch_connections
    return [
        PhaseSpec("warmup", "oip_binary", big, conns, duration_s=1.0, warmup=True),
        *(PhaseSpec(big_name(big, r), r, big, conns) for r in ("oip_json", "oip_binary", "v1_json")),
        PhaseSpec(open_rate_name(cfg.rate), "v1_json", 1, OPEN_LOOP_CONNECTIONS, rate=cfg.rate),
    ]
