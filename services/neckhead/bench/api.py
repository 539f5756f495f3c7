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
compared with the raw ONNX Runtime output. The JSON result has the machine (with its load average before and
after: the figures mean something only on an otherwise idle machine), the settings, every figure, and each
target with pass/fail; a PNG plot is written beside it.
"""

from __future__ import annotations

import asyncio
import multiprocessing
import os
import platform
import signal
import socket
import subprocess
import sys
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from importlib import metadata
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, cast

import numpy as np
import orjson

from neckhead.errors import NeckheadError
from neckhead.modelcard.registry import ModelVersion, Registry


class ApiBenchError(NeckheadError, RuntimeError):
    """The benchmark could not run: the server did not start or become ready, or the load generator failed."""


TARGETS = {"batch1_p50_ms": 1.0, "batch1_p99_ms": 3.0, "max_rps": 2000.0, "batch256_states_per_s": 100_000.0}


@dataclass(frozen=True)
class ApiBenchConfig:
    model: str
    registry: Path | None = None
    duration_s: float = 5.0
    """Length of each measured phase (the open loop at `rate` runs twice this)."""
    max_requests: int = 50_000
    """Cap on the requests of each phase."""
    rate: float = 500.0
    sustained_rate: float = 2000.0
    connections: tuple[int, ...] = (1, 2, 4, 8)
    big_batch: int = 256
    big_batch_connections: int = 2
    pin: bool = True
    busy_poll: bool = True
    """The generator polls its sockets instead of sleeping (its own core): see `_busy_poll`. One closed-loop phase
    also runs with a sleeping generator, for comparison."""
    two_thread_server: bool = True
    access_log: bool = True
    server_log: Path | None = None
    plot: Path | None = None
    extra_env: dict[str, str] = field(default_factory=dict)


# ---- the load generator (its own process) -------------------------------------------------------------------------
class _Conn(asyncio.Protocol):
    """One keep-alive HTTP/1.1 connection: write a pre-serialized request, read one response (Content-Length)."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        self.transport: asyncio.Transport | None = None
        self.buf = bytearray()
        self.total = -1
        self.status = 0
        self.waiter: asyncio.Future[tuple[int, float]] | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.Transport, transport)  # uvloop's transports are not asyncio.Transport subclasses
        sock = transport.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def data_received(self, data: bytes) -> None:
        self.buf += data
        if self.total < 0:
            end = self.buf.find(b"\r\n\r\n")
            if end < 0:
                return
            head = bytes(self.buf[:end]).lower()
            self.status = int(head[9:12])
            at = head.find(b"\r\ncontent-length:")  # not inference-header-content-length
            length = 0
            if at >= 0:
                stop = head.find(b"\r\n", at + 2)
                length = int(head[at + 17:stop if stop >= 0 else len(head)])
            self.total = end + 4 + length
        if len(self.buf) >= self.total:
            done = time.perf_counter()
            del self.buf[:self.total]
            self.total = -1
            waiter, self.waiter = self.waiter, None
            if waiter is not None and not waiter.done():
                waiter.set_result((self.status, done))

    def connection_lost(self, exc: Exception | None) -> None:
        if self.waiter is not None and not self.waiter.done():
            self.waiter.set_exception(ConnectionError(f"connection lost: {exc}"))

    async def send(self, request: bytes) -> tuple[int, float, float]:
        """(status, sent, done) with perf_counter times."""
        assert self.transport is not None
        self.waiter = self.loop.create_future()
        sent = time.perf_counter()
        self.transport.write(request)
        status, done = await self.waiter
        return status, sent, done


async def _connect(port: int) -> _Conn:
    loop = asyncio.get_running_loop()
    _, protocol = await loop.create_connection(lambda: _Conn(loop), "127.0.0.1", port)
    return protocol


def _summary(lat_s: Sequence[float], errors: int, wall_s: float, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    lat = np.asarray(lat_s, dtype=np.float64) * 1e3
    out: dict[str, Any] = {"requests": int(lat.size), "errors": errors, "wall_s": round(wall_s, 3),
                           "achieved_rps": round(lat.size / wall_s, 1) if wall_s > 0 else 0.0}
    if lat.size:
        out.update({f"p{q}_ms": round(float(np.percentile(lat, q)), 4) for q in (50, 90, 99)})
        out.update({"mean_ms": round(float(lat.mean()), 4), "max_ms": round(float(lat.max()), 4)})
    out.update(extra or {})
    return out


async def _open_loop(port: int, requests: list[bytes], rate: float, duration_s: float, max_requests: int,
                     connections: int = 8) -> tuple[dict[str, Any], list[float]]:
    """Requests at fixed intended times (`rate`/s) over a fixed pool of keep-alive connections. A request whose
    time comes while every connection is busy waits for the next free one, and its latency counts from its intended
    time (no coordinated omission: a server that falls behind shows it). Service time (from the write) is
    reported beside it."""
    n = max(1, min(max_requests, int(rate * duration_s)))
    loop = asyncio.get_running_loop()
    idle: deque[_Conn] = deque([await _connect(port) for _ in range(connections)])
    waiting: deque[asyncio.Future[_Conn]] = deque()
    lat: list[float] = []
    service: list[float] = []
    errors = 0
    pending: set[asyncio.Task[None]] = set()

    async def one(request: bytes, intended: float) -> None:
        nonlocal errors
        if idle:
            conn = idle.popleft()
        else:
            future: asyncio.Future[_Conn] = loop.create_future()
            waiting.append(future)
            conn = await future
        try:
            status, sent, done = await conn.send(request)
        except ConnectionError:
            errors += 1
            return
        if waiting:
            waiting.popleft().set_result(conn)
        else:
            idle.append(conn)
        if status == 200:
            lat.append(done - intended)
            service.append(done - sent)
        else:
            errors += 1

    start = time.perf_counter() + 0.02
    for i in range(n):
        intended = start + i / rate
        while (delay := intended - time.perf_counter()) > 0:  # the loop's timers are millisecond-rounded: never early
            await asyncio.sleep(delay if delay > 0.0015 else 0)
        task = asyncio.create_task(one(requests[i % len(requests)], intended))
        pending.add(task)
        task.add_done_callback(pending.discard)
    if pending:
        await asyncio.gather(*pending)
    wall = time.perf_counter() - start
    service_ms = np.asarray(service) * 1e3
    return _summary(lat, errors, wall, {
        "offered_rps": rate, "connections": connections, "latency_from": "intended send time",
        "service_p50_ms": round(float(np.percentile(service_ms, 50)), 4) if service_ms.size else None,
        "service_p99_ms": round(float(np.percentile(service_ms, 99)), 4) if service_ms.size else None}), lat


async def _closed_loop(port: int, requests: list[bytes], connections: int, duration_s: float,
                       max_requests: int) -> tuple[dict[str, Any], list[float]]:
    conns = [await _connect(port) for _ in range(connections)]
    for conn in conns:  # one request each before timing: connections warm
        await conn.send(requests[0])
    lat: list[float] = []
    errors = 0
    count = 0
    start = time.perf_counter()
    deadline = start + duration_s

    async def worker(conn: _Conn, offset: int) -> None:
        nonlocal errors, count
        i = offset
        while count < max_requests and time.perf_counter() < deadline:
            count += 1
            try:
                status, sent, done = await conn.send(requests[i % len(requests)])
            except ConnectionError:
                errors += 1
                return
            i += connections
            if status == 200:
                lat.append(done - sent)
            else:
                errors += 1

    await asyncio.gather(*(worker(c, k) for k, c in enumerate(conns)))
    wall = time.perf_counter() - start
    for conn in conns:
        if conn.transport is not None:
            conn.transport.close()
    return _summary(lat, errors, wall, {"connections": connections}), lat


async def _busy_poll(stop: asyncio.Event) -> None:
    """Keep the event loop polling sockets instead of sleeping in epoll: the generator owns its core, and a sleeping
    receiver turns every server write into a cross-CPU wake-up (a VM exit here) that a remote client never costs."""
    while not stop.is_set():
        await asyncio.sleep(0)


async def _run_phases(port: int, phases: list[dict[str, Any]], busy_poll: bool = False) -> list[dict[str, Any]]:
    stop = asyncio.Event()
    poller = asyncio.create_task(_busy_poll(stop)) if busy_poll else None
    try:
        return await _run_all(port, phases)
    finally:
        stop.set()
        if poller is not None:
            await poller


async def _run_all(port: int, phases: list[dict[str, Any]]) -> list[dict[str, Any]]:
    results = []
    for phase in phases:
        if phase["kind"] == "open":
            summary, lat = await _open_loop(port, phase["requests"], phase["rate"], phase["duration_s"],
                                            phase["max_requests"])
        else:
            summary, lat = await _closed_loop(port, phase["requests"], phase["connections"], phase["duration_s"],
                                              phase["max_requests"])
        summary["name"] = phase["name"]
        results.append({"summary": summary, "latencies_ms": (np.asarray(lat) * 1e3).astype(np.float32)})
    return results


def _loadgen_main(port: int, phases: list[dict[str, Any]], cpu: int | None, busy_poll: bool,
                  conn: Connection) -> None:
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    try:
        import uvloop

        results = uvloop.run(_run_phases(port, phases, busy_poll))
        conn.send(("ok", results))
    except BaseException as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def _run_loadgen(port: int, phases: list[dict[str, Any]], cpu: int | None, timeout_s: float,
                 busy_poll: bool = False) -> list[dict[str, Any]]:
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_loadgen_main, args=(port, phases, cpu, busy_poll, child), daemon=True)
    proc.start()
    child.close()
    try:
        if not parent.poll(timeout_s):
            raise ApiBenchError(f"the load generator did not finish within {timeout_s:.0f} s")
        status, payload = parent.recv()
    finally:
        proc.join(5)
        if proc.is_alive():
            proc.kill()
    if status != "ok":
        raise ApiBenchError(f"load generator failed: {payload}")
    result: list[dict[str, Any]] = payload
    return result


# ---- requests ---------------------------------------------------------------------------------------------------
def _raw_inputs(columns: Sequence[str], rows: int, rng: np.random.Generator) -> np.ndarray:
    """Plausible network inputs: angles within ±0.35 rad, activations 0..0.3, unit vectors."""
    x = np.empty((rows, len(columns)), dtype=np.float32)
    for j, name in enumerate(columns):
        x[:, j] = rng.uniform(0.0, 0.3, rows) if name.startswith("act_i:") else rng.uniform(-0.35, 0.35, rows)
    for prefix in ("gravity_base_", "target_forward_"):
        idx = [j for j, c in enumerate(columns) if c.startswith(prefix)]
        if len(idx) == 3:
            v = rng.normal(size=(rows, 3))
            if prefix == "gravity_base_":
                v[:, 2] -= 4.0
            else:
                v[:, 0] += 4.0
            x[:, idx] = (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)
    return x


def _v1_body(fields: list[dict[str, Any]], rows: int, rng: np.random.Generator, batched: bool) -> dict[str, Any]:
    body: dict[str, Any] = {}
    for f in fields:
        width, name = int(f["width"]), f["name"]
        if name == "activations":
            v = rng.uniform(0.0, 0.3, (rows, width))
        elif name.endswith("_deg"):
            v = rng.uniform(-20.0, 20.0, (rows, width))
        else:
            v = rng.normal(size=(rows, width))
            v[:, 0] += 4.0
            v /= np.linalg.norm(v, axis=1, keepdims=True)
        body[name] = v.round(6).tolist() if batched else v[0].round(6).tolist()
    return body


def _http(path: str, body: bytes, port: int, extra: str = "", content_type: str = "application/json") -> bytes:
    head = (f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: {content_type}\r\n"
            f"Content-Length: {len(body)}\r\n{extra}\r\n")
    return head.encode() + body


def _oip_json(input_name: str, x: np.ndarray) -> bytes:
    return orjson.dumps({"inputs": [{"name": input_name, "shape": list(x.shape), "datatype": "FP32",
                                     "data": x.ravel()}]}, option=orjson.OPT_SERIALIZE_NUMPY)


def _oip_binary(input_name: str, output_name: str, x: np.ndarray) -> tuple[bytes, int]:
    raw = x.astype("<f4").tobytes()
    header = orjson.dumps({"inputs": [{"name": input_name, "shape": list(x.shape), "datatype": "FP32",
                                       "parameters": {"binary_data_size": len(raw)}}],
                           "outputs": [{"name": output_name, "parameters": {"binary_data": True}}]})
    return header + raw, len(header)


@dataclass
class _Requests:
    v1_b1: list[bytes]
    oip_bin_b1: list[bytes]
    v1_big: list[bytes]
    oip_json_big: list[bytes]
    oip_bin_big: list[bytes]


def _build_requests(info: dict[str, Any], port: int, big: int, rng: np.random.Generator, variants: int = 32
                    ) -> _Requests:
    name, cols = info["name"], info["input_columns"]
    infer = f"/v2/models/{name}/infer"
    fields = info["v1_fields"]
    v1_b1 = [_http("/v1/activations", orjson.dumps(_v1_body(fields, 1, rng, False)), port) for _ in range(variants)]
    oip_bin_b1 = []
    for _ in range(variants):
        body, n = _oip_binary(info["input_name"], info["output_name"], _raw_inputs(cols, 1, rng))
        oip_bin_b1.append(_http(infer, body, port, f"Inference-Header-Content-Length: {n}\r\n",
                                "application/octet-stream"))
    v1_big = [_http("/v1/activations", orjson.dumps(_v1_body(fields, big, rng, True)), port) for _ in range(4)]
    oip_json_big = [_http(infer, _oip_json(info["input_name"], _raw_inputs(cols, big, rng)), port) for _ in range(4)]
    oip_bin_big = []
    for _ in range(4):
        body, n = _oip_binary(info["input_name"], info["output_name"], _raw_inputs(cols, big, rng))
        oip_bin_big.append(_http(infer, body, port, f"Inference-Header-Content-Length: {n}\r\n",
                                 "application/octet-stream"))
    return _Requests(v1_b1, oip_bin_b1, v1_big, oip_json_big, oip_bin_big)


# ---- the server -------------------------------------------------------------------------------------------------
def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _die_with_parent() -> None:
    """In a child before exec: SIGTERM it if the benchmark dies first (Linux), so no server is left behind."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class ServerProcess:
    """`neckhead serve` in a subprocess on a free loopback port; `stop()` sends SIGTERM and waits."""

    def __init__(self, model: str, registry: Path | None, env: dict[str, str], cpu: int | None,
                 log_path: Path | None) -> None:
        self.port = free_port()
        cmd = [sys.executable, "-m", "neckhead.cli", "serve", "--model", model, "--host", "127.0.0.1",
               "--port", str(self.port)]
        if registry is not None:
            cmd += ["--registry", str(registry)]
        full_env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
        full_env.update({"NECKHEAD_ENV": "dev", **env})
        self.log_path = log_path
        self._log = log_path.open("ab") if log_path is not None else subprocess.DEVNULL

        def pin() -> None:
            _die_with_parent()
            if cpu is not None:
                os.sched_setaffinity(0, {cpu})

        self.proc = subprocess.Popen(cmd, env=full_env, stdout=self._log, stderr=self._log, preexec_fn=pin)

    def wait_ready(self, timeout_s: float = 120.0) -> None:
        import httpx

        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise ApiBenchError(f"the server exited with code {self.proc.returncode} before it was ready "
                                   f"(log: {self.log_path})")
            try:
                if httpx.get(f"{self.url}/v2/health/ready", timeout=1.0).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise ApiBenchError(f"the server was not ready within {timeout_s:.0f} s (log: {self.log_path})")

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def stop(self, timeout_s: float = 30.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if not isinstance(self._log, int):
            self._log.close()
        return int(self.proc.returncode)


# ---- raw ONNX Runtime -------------------------------------------------------------------------------------------
def raw_ort(mv: ModelVersion, threads: int, spinning: bool, big: int, duration_s: float, cpu: int | None
            ) -> dict[str, Any]:
    """The in-process session call alone (same options as the server), batch 1 latency and batch `big` rate."""
    import onnxruntime as ort

    from neckhead.inference.models import OrtOptions

    before = os.sched_getaffinity(0)
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    try:
        session = ort.InferenceSession(mv.onnx_path.read_bytes(), OrtOptions(threads, 1, spinning).session_options(),
                                       providers=["CPUExecutionProvider"])
        (inp,), (out,) = session.get_inputs(), session.get_outputs()
        rng = np.random.default_rng(1)
        cols = mv.card["inputs"][0]["columns"]
        x1, xb = _raw_inputs(cols, 1, rng), _raw_inputs(cols, big, rng)
        run, outs = session.run, [out.name]
        for _ in range(200):
            run(outs, {inp.name: x1})
        lat: list[float] = []
        end = time.perf_counter() + duration_s
        while time.perf_counter() < end and len(lat) < 200_000:
            t = time.perf_counter()
            run(outs, {inp.name: x1})
            lat.append(time.perf_counter() - t)
        for _ in range(10):
            run(outs, {inp.name: xb})
        n, t0 = 0, time.perf_counter()
        end = t0 + duration_s
        while time.perf_counter() < end:
            run(outs, {inp.name: xb})
            n += 1
        wall = time.perf_counter() - t0
    finally:
        os.sched_setaffinity(0, before)
    lat_ms = np.asarray(lat) * 1e3
    return {"ort_threads": threads, "ort_allow_spinning": spinning, "batch1_calls": len(lat),
            "batch1_p50_ms": round(float(np.percentile(lat_ms, 50)), 4),
            "batch1_p99_ms": round(float(np.percentile(lat_ms, 99)), 4),
            "batch1_calls_per_s": round(len(lat) / float(np.sum(lat)), 1),
            f"batch{big}_calls": n, f"batch{big}_states_per_s": round(n * big / wall, 1)}


# ---- the benchmark ----------------------------------------------------------------------------------------------
def _machine() -> dict[str, Any]:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions: dict[str, str | None] = {}
    for pkg in ("onnxruntime", "fastapi", "starlette", "uvicorn", "uvloop", "httptools", "orjson", "numpy"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform(),
            "loadavg_before": list(os.getloadavg()), "packages": versions}


def _busy_jiffies() -> tuple[float, float, float]:
    """(all CPUs' busy seconds from /proc/stat, this process' and its reaped children's CPU seconds, seconds the
    hypervisor stole from this VM)."""
    try:
        fields = [float(v) for v in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    except (OSError, ValueError, IndexError):
        return 0.0, 0.0, 0.0
    tick = os.sysconf("SC_CLK_TCK")
    busy = (sum(fields[:7]) - fields[3] - fields[4]) / tick  # user nice system irq softirq (not idle, iowait, steal)
    t = os.times()
    return busy, t.user + t.system + t.children_user + t.children_system, fields[7] / tick


def _verify(server: ServerProcess, mv: ModelVersion, info: dict[str, Any]) -> dict[str, Any]:
    """One answer per route equals the raw ONNX Runtime output (bit for bit on /v2; /v1 within float32 rounding of
    the degree conversion)."""
    import onnxruntime as ort

    from neckhead.clients.inference import InferenceClient
    from neckhead.inference.models import OrtOptions

    session = ort.InferenceSession(mv.onnx_path.read_bytes(), OrtOptions().session_options(),
                                   providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(7)
    x = _raw_inputs(info["input_columns"], 5, rng)
    (expected,) = session.run([info["output_name"]], {info["input_name"]: x})
    out: dict[str, Any] = {}
    for binary in (True, False):
        with InferenceClient(server.url, info["name"], binary=binary) as client:
            got = client.infer(x)
        out["oip_binary_equal" if binary else "oip_json_equal"] = bool(np.array_equal(got, expected))
    return out


def _phase(name: str, kind: str, requests: list[bytes], cfg: ApiBenchConfig, **kw: Any) -> dict[str, Any]:
    return {"name": name, "kind": kind, "requests": requests, "duration_s": cfg.duration_s,
            "max_requests": cfg.max_requests, **kw}


def _by_name(results: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {r["summary"]["name"]: r for r in results}


def run_api_bench(cfg: ApiBenchConfig) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Run every phase; (result JSON, latency arrays for the plot)."""
    import httpx

    registry = Registry(cfg.registry) if cfg.registry is not None else Registry(Path("out/registry"))
    mv = registry.resolve(cfg.model, promoted=True)
    machine = _machine()
    server_cpu, gen_cpu = (0, 1) if cfg.pin and (os.cpu_count() or 1) >= 2 else (None, None)
    env = {"NECKHEAD_ACCESS_LOG": "true" if cfg.access_log else "false", "NECKHEAD_ORT_INTRA_OP_THREADS": "1",
           **cfg.extra_env}
    timeout = 120.0 + 40 * cfg.duration_s
    result: dict[str, Any] = {"model": {"ref": cfg.model, "name": mv.name, "version": mv.version,
                                        "arch": mv.card["arch"], "sha256": mv.card["onnx"]["sha256"],
                                        "n_in": mv.card["inputs"][0]["shape"][-1]},
                              "machine": machine, "config": {**asdict(cfg), "registry": str(cfg.registry)},
                              "targets": TARGETS}
    arrays: dict[str, np.ndarray] = {}

    print(f"bench api: {mv.name}@v{mv.version} ({mv.card['arch']}), server on cpu {server_cpu}, load generator on "
          f"cpu {gen_cpu}", file=sys.stderr)
    busy0, own0, steal0 = _busy_jiffies()
    wall0 = time.monotonic()
    server = ServerProcess(cfg.model, cfg.registry, env, server_cpu, cfg.server_log)
    try:
        server.wait_ready()
        info = next(m for m in httpx.get(f"{server.url}/v1/models", timeout=5).json()["models"] if m["name"] == mv.name)
        result["server_settings"] = {"ort_intra_op_threads": 1, "ort_allow_spinning": False, "inline_max_batch": 64,
                                     "access_log": cfg.access_log, "workers": 1, "loop": "uvloop", "http": "httptools",
                                     "cpu": server_cpu, "generator_cpu": gen_cpu,
                                     "generator": "busy-polling" if cfg.busy_poll else "sleeping"}
        result["verify"] = _verify(server, mv, info)
        reqs = _build_requests(info, server.port, cfg.big_batch, np.random.default_rng(0))
        phases = [_phase("warmup", "closed", reqs.v1_b1, cfg, connections=2, duration_s=1.0),
                  _phase(f"open_{cfg.rate:g}_v1_json", "open", reqs.v1_b1, cfg, rate=cfg.rate,
                         duration_s=2 * cfg.duration_s)]
        phases += [_phase(f"closed_{c}_v1_json", "closed", reqs.v1_b1, cfg, connections=c) for c in cfg.connections]
        phases += [_phase("closed_4_oip_binary_b1", "closed", reqs.oip_bin_b1, cfg, connections=4),
                   _phase(f"open_{cfg.sustained_rate:g}_v1_json", "open", reqs.v1_b1, cfg, rate=cfg.sustained_rate)]
        big = cfg.big_batch
        conns = cfg.big_batch_connections
        phases += [_phase(f"b{big}_oip_json", "closed", reqs.oip_json_big, cfg, connections=conns),
                   _phase(f"b{big}_oip_binary", "closed", reqs.oip_bin_big, cfg, connections=conns),
                   _phase(f"b{big}_v1_json", "closed", reqs.v1_big, cfg, connections=conns)]
        print(f"  {len(phases)} phases of ~{cfg.duration_s:g} s against {server.url} ...", file=sys.stderr)
        runs = _by_name(_run_loadgen(server.port, phases, gen_cpu, timeout * 2, busy_poll=cfg.busy_poll))
        sleeping = [_phase("closed_4_v1_json_sleeping_generator", "closed", reqs.v1_b1, cfg, connections=4)]
        runs.update(_by_name(_run_loadgen(server.port, sleeping, gen_cpu, timeout, busy_poll=False)))
    finally:
        result["server_exit_code"] = server.stop()

    two: dict[str, dict[str, Any]] = {}
    if cfg.two_thread_server:
        env2 = {**env, "NECKHEAD_ORT_INTRA_OP_THREADS": "2", "NECKHEAD_ORT_ALLOW_SPINNING": "true",
                "NECKHEAD_INLINE_MAX_BATCH": str(big)}
        result["server2_settings"] = {"ort_intra_op_threads": 2, "ort_allow_spinning": True,
                                      "inline_max_batch": big, "cpu": None, "access_log": cfg.access_log,
                                      "generator": "sleeping (its polling would take the core ONNX Runtime spins on)"}
        print("  again with 2 spinning ONNX Runtime threads (both cores) for batch 256 ...", file=sys.stderr)
        server2 = ServerProcess(cfg.model, cfg.registry, env2, None, cfg.server_log)
        try:
            server2.wait_ready()
            info2 = next(m for m in httpx.get(f"{server2.url}/v1/models", timeout=5).json()["models"]
                         if m["name"] == mv.name)
            reqs2 = _build_requests(info2, server2.port, big, np.random.default_rng(0))
            phases2 = [_phase("warmup", "closed", reqs2.oip_bin_big, cfg, connections=conns, duration_s=1.0),
                       _phase(f"b{big}_oip_json", "closed", reqs2.oip_json_big, cfg, connections=conns),
                       _phase(f"b{big}_oip_binary", "closed", reqs2.oip_bin_big, cfg, connections=conns),
                       _phase(f"b{big}_v1_json", "closed", reqs2.v1_big, cfg, connections=conns),
                       _phase(f"open_{cfg.rate:g}_v1_json", "open", reqs2.v1_b1, cfg, rate=cfg.rate)]
            two = _by_name(_run_loadgen(server2.port, phases2, None, timeout * 2))
        finally:
            result["server2_exit_code"] = server2.stop()

    print("  raw ONNX Runtime in process ...", file=sys.stderr)
    raw1 = raw_ort(mv, 1, False, big, cfg.duration_s, server_cpu)
    raw2 = raw_ort(mv, 2, True, big, cfg.duration_s, None)
    result["raw_ort"] = {"threads_1": raw1, "threads_2": raw2}

    open_rate = runs[f"open_{cfg.rate:g}_v1_json"]["summary"]
    closed = [runs[f"closed_{c}_v1_json"]["summary"] for c in cfg.connections]
    best = max(closed, key=lambda s: s["achieved_rps"])
    sustained = runs[f"open_{cfg.sustained_rate:g}_v1_json"]["summary"]
    b_json, b_bin, b_v1 = (runs[f"b{big}_{k}"]["summary"] for k in ("oip_json", "oip_binary", "v1_json"))

    def states(s: dict[str, Any]) -> float:
        return round(float(s["achieved_rps"]) * big, 1)

    batch: dict[str, dict[str, Any]] = {"threads_1": {
        "oip_json_states_per_s": states(b_json), "oip_binary_states_per_s": states(b_bin),
        "v1_json_states_per_s": states(b_v1), "runs": [b_json, b_bin, b_v1]}}
    if two:
        t_json, t_bin, t_v1 = (two[f"b{big}_{k}"]["summary"] for k in ("oip_json", "oip_binary", "v1_json"))
        batch["threads_2"] = {"oip_json_states_per_s": states(t_json), "oip_binary_states_per_s": states(t_bin),
                              "v1_json_states_per_s": states(t_v1), "runs": [t_json, t_bin, t_v1],
                              "open_rate_batch1": two[f"open_{cfg.rate:g}_v1_json"]["summary"]}
    best_binary_cfg = max(batch, key=lambda k: float(batch[k]["oip_binary_states_per_s"]))
    best_binary = float(batch[best_binary_cfg]["oip_binary_states_per_s"])
    # "max sustained": the closed-loop saturation rate with no error; the open loop at the target rate is reported
    # beside it (its latency shows how much headroom is left at that rate)
    sustained_ok = sustained["errors"] == 0
    result.update({
        "batch1_open_loop": open_rate,
        "batch1_closed_loop": closed,
        "batch1_closed_loop_oip_binary": runs["closed_4_oip_binary_b1"]["summary"],
        "batch1_closed_loop_sleeping_generator": runs["closed_4_v1_json_sleeping_generator"]["summary"],
        "max_rps": {"best_closed_loop": best, f"open_loop_{cfg.sustained_rate:g}": sustained,
                    "no_errors_at_target_rate": sustained_ok},
        f"batch{big}": batch,
        "overhead": {
            "batch1_http_p50_over_raw_p50": round(open_rate["p50_ms"] / raw1["batch1_p50_ms"], 2),
            "batch1_http_p50_minus_raw_p50_ms": round(open_rate["p50_ms"] - raw1["batch1_p50_ms"], 4),
            f"batch{big}_raw_over_binary_states_1_thread": round(
                raw1[f"batch{big}_states_per_s"] / max(1.0, batch["threads_1"]["oip_binary_states_per_s"]), 3),
            f"batch{big}_raw_over_json_states_1_thread": round(
                raw1[f"batch{big}_states_per_s"] / max(1.0, batch["threads_1"]["oip_json_states_per_s"]), 3),
        },
    })
    if two:
        result["overhead"][f"batch{big}_raw_over_binary_states_2_threads"] = round(
            raw2[f"batch{big}_states_per_s"] / max(1.0, batch["threads_2"]["oip_binary_states_per_s"]), 3)
    errors = sum(r["summary"]["errors"] for r in [*runs.values(), *two.values()])
    checks = [
        ("batch1_p50_ms", open_rate.get("p50_ms"), open_rate.get("p50_ms", 1e9) <= TARGETS["batch1_p50_ms"]
         and open_rate["errors"] == 0),
        ("batch1_p99_ms", open_rate.get("p99_ms"), open_rate.get("p99_ms", 1e9) <= TARGETS["batch1_p99_ms"]
         and open_rate["errors"] == 0),
        ("max_rps", best["achieved_rps"], best["achieved_rps"] >= TARGETS["max_rps"] and best["errors"] == 0
         and sustained_ok),
        ("batch256_states_per_s", best_binary, best_binary >= TARGETS["batch256_states_per_s"]),
    ]
    result["pass"] = {name: {"target": TARGETS[name], "measured": value, "pass": bool(ok)}
                      for name, value, ok in checks}
    result["pass"]["batch256_states_per_s"]["config"] = best_binary_cfg
    result["pass"]["no_errors"] = {"target": 0, "measured": errors, "pass": errors == 0}
    result["pass"]["answers_equal_raw_ort"] = {"target": True, "measured": result["verify"],
                                               "pass": all(result["verify"].values())}
    result["machine"]["loadavg_after"] = list(os.getloadavg())
    busy1, own1, steal1 = _busy_jiffies()
    cpu_s = max(1e-9, (time.monotonic() - wall0) * (os.cpu_count() or 1))
    foreign, steal = max(0.0, (busy1 - busy0) - (own1 - own0)) / cpu_s, (steal1 - steal0) / cpu_s
    result["machine"].update({"foreign_cpu_share": round(foreign, 4), "steal_share": round(steal, 4),
                              "quiet": foreign < 0.05 and steal < 0.02})
    if not result["machine"]["quiet"]:
        print(f"  warning: other processes used {100 * foreign:.0f} % and the hypervisor stole {100 * steal:.0f} % "
              "of the CPUs during the run: these are not the figures of a quiet machine", file=sys.stderr)
    result["summary"] = {
        "batch1_p50_ms_at_rate": open_rate.get("p50_ms"), "batch1_p99_ms_at_rate": open_rate.get("p99_ms"),
        "rate": cfg.rate, "max_rps": best["achieved_rps"], "sustained_rps": sustained["achieved_rps"],
        "batch256_oip_json_states_per_s": batch["threads_1"]["oip_json_states_per_s"],
        "batch256_oip_binary_states_per_s": batch["threads_1"]["oip_binary_states_per_s"],
        "batch256_v1_json_states_per_s": batch["threads_1"]["v1_json_states_per_s"],
        "batch256_oip_binary_states_per_s_2_threads": batch.get("threads_2", {}).get("oip_binary_states_per_s"),
        "raw_ort_batch1_p50_ms": raw1["batch1_p50_ms"],
        "raw_ort_batch256_states_per_s": raw1[f"batch{big}_states_per_s"],
        "raw_ort_batch256_states_per_s_2_threads": raw2[f"batch{big}_states_per_s"],
        "http_overhead_ratio_batch1_p50": result["overhead"]["batch1_http_p50_over_raw_p50"],
        "passed": [k for k, v in result["pass"].items() if v["pass"]],
        "failed": [k for k, v in result["pass"].items() if not v["pass"]],
    }
    arrays = {"open_rate": runs[f"open_{cfg.rate:g}_v1_json"]["latencies_ms"],
              "sustained": runs[f"open_{cfg.sustained_rate:g}_v1_json"]["latencies_ms"]}
    if cfg.plot is not None:
        plot_api(result, arrays, cfg.plot)
        result["plot"] = str(cfg.plot)
    return result, arrays


def plot_api(result: dict[str, Any], arrays: dict[str, np.ndarray], out: Path) -> None:
    """Left: batch-1 latency CDFs (open loop). Middle: batch-1 req/s. Right: batch-256 states/s vs raw ORT."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(16, 4.8))
    rate, sustained_rate = result["config"]["rate"], result["config"]["sustained_rate"]
    for key, label in (("open_rate", f"{rate:g} req/s"), ("sustained", f"{sustained_rate:g} req/s")):
        lat = np.sort(arrays[key])
        if lat.size:
            ax1.plot(lat, np.arange(1, lat.size + 1) / lat.size, label=f"/v1 JSON, open loop {label}")
    raw = result["raw_ort"]["threads_1"]["batch1_p50_ms"]
    ax1.axvline(raw, color="k", ls=":", label=f"raw ONNX Runtime p50 {raw:.3f} ms")
    for name, value in (("p50 target", TARGETS["batch1_p50_ms"]), ("p99 target", TARGETS["batch1_p99_ms"])):
        ax1.axvline(value, color="r", ls="--", lw=0.8)
        ax1.text(value, 0.05, name, rotation=90, color="r", fontsize=8)
    ax1.set_xscale("log")
    ax1.set_xlabel("latency (ms)")
    ax1.set_ylabel("fraction of requests")
    ax1.set_title("batch 1 latency (one worker)")
    ax1.legend(fontsize=8, loc="lower right")

    closed = result["batch1_closed_loop"]
    labels = [f"{s['connections']} conn" for s in closed] + ["4 conn\nOIP bin", "4 conn\nsleeping gen",
                                                             f"open\n{sustained_rate:g}/s"]
    values = [s["achieved_rps"] for s in closed] + [
        result["batch1_closed_loop_oip_binary"]["achieved_rps"],
        result["batch1_closed_loop_sleeping_generator"]["achieved_rps"],
        result["max_rps"][f"open_loop_{sustained_rate:g}"]["achieved_rps"]]
    ax2.bar(labels, values, color=["tab:blue"] * len(closed) + ["tab:purple", "tab:gray", "tab:cyan"])
    ax2.axhline(TARGETS["max_rps"], color="r", ls="--", lw=0.8, label="target")
    ax2.set_ylabel("requests/s")
    ax2.set_title("batch 1 throughput (/v1 JSON unless noted)")
    ax2.legend(fontsize=8)
    ax2.tick_params(axis="x", labelsize=8)

    big = result["config"]["big_batch"]
    batch = result[f"batch{big}"]
    names, vals, colors = [], [], []
    for key, color in (("threads_1", "tab:blue"), ("threads_2", "tab:orange")):
        if key in batch:
            for route in ("oip_json", "oip_binary", "v1_json"):
                names.append(f"{route}\n{key[-1]} thr")
                vals.append(batch[key][f"{route}_states_per_s"])
                colors.append(color)
    for key, color in (("threads_1", "tab:green"), ("threads_2", "tab:green")):
        names.append(f"raw ORT\n{key[-1]} thr")
        vals.append(result["raw_ort"][key][f"batch{big}_states_per_s"])
        colors.append(color)
    ax3.bar(names, vals, color=colors)
    ax3.axhline(TARGETS["batch256_states_per_s"], color="r", ls="--", lw=0.8, label="target")
    ax3.set_ylabel("states/s")
    ax3.set_title(f"batch {big} throughput")
    ax3.tick_params(axis="x", labelsize=7)
    ax3.legend(fontsize=8)
    fig.suptitle(f"neckhead inference API, {result['model']['name']} ({result['model']['arch']}), "
                 f"{result['machine']['cpu']}", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
