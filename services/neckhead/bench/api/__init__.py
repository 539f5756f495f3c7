"""`neckhead bench api`: the inference API under load, against the raw ONNX Runtime call, in one run.

A real `neckhead serve` (uvicorn, one worker, a subprocess) on a free loopback port serves the model; once it is
ready, a load generator in another process sends pre-serialized HTTP/1.1 requests over keep-alive connections
(asyncio protocols on uvloop: no HTTP client library in the loop; it answers over 13,000 req/s against a trivial
ASGI app here, so it is not the bottleneck). With `pin`, the server runs on core 0 and the generator on core 1,
where it busy-polls its sockets: on this VM a sleeping loopback receiver turns each server write into a cross-CPU
wake-up that costs the server tens of microseconds, which a remote client never would (one phase runs with a
sleeping generator too, for comparison). Phases, each bounded by count and duration:

a. batch-1 latency at a steady open-loop rate (default 500 req/s), `POST /v1/activations` (JSON): p50/p90/p99/max,
   errors, achieved rate; 8 keep-alive connections, latency from each request's intended send time to its response
   read (a request finding every connection busy waits, and that wait counts);
b. the most requests per second one worker sustains, batch 1: closed loops over 1..8 connections (`/v1` JSON and
   OIP binary), then an open loop at the target rate (default 2,000 req/s) to show it is sustained;
c. batch-256 states/s over 2 connections: OIP JSON tensors, OIP binary tensor extension, and `/v1` JSON; again
   with a server whose ONNX Runtime uses 2 spinning threads (both cores, unpinned, big batches on the event loop);
d. the raw in-process ONNX Runtime call (same session options) at batch 1 and 256, so the HTTP overhead ratio
   is visible.

Every response's status is checked (any non-200 counts as an error); before the load, one answer per route is
compared with the raw ONNX Runtime output (`/v1/activations` included). With `repeat` N, the measured phases run N
times and each targeted figure is the median of the N, with its spread; pass/fail is judged on the median.
The JSON result has the machine (with its load average before and
after: the figures mean something only on an otherwise idle machine), the settings, every figure, and each
target with pass/fail; a PNG plot is written beside it.

Modules: `config` (settings, targets), `loadgen` (the load generator), `payloads` (the requests), `phases` (the
phases, declared as data), `verify` (answers vs ONNX Runtime, the raw session's speed), `report` (figures, the
median over runs, targets, the plot), `run` (the whole bench); the server is `neckhead.bench.server_process`.
"""

from __future__ import annotations

from neckhead.bench.api.config import TARGETS, ApiBenchConfig, ApiBenchError
from neckhead.bench.api.report import plot_api
from neckhead.bench.api.run import run_api_bench
from neckhead.bench.api.verify import raw_ort
from neckhead.bench.server_process import ServerProcess, free_port

__all__ = [
    "TARGETS",
    "ApiBenchConfig",
    "ApiBenchError",
    "ServerProcess",
    "free_port",
    "plot_api",
    "raw_ort",
    "run_api_bench",
]
