"""The load generator (its own process): pre-serialized HTTP/1.1 requests over keep-alive connections, asyncio
protocols on uvloop, open loops at a fixed rate and closed loops over N connections."""

from __future__ import annotations

import asyncio
import multiprocessing
import os
import socket
import time
from collections import deque
from collections.abc import Sequence
from multiprocessing.connection import Connection
from typing import Any, cast

import numpy as np

from neckhead.bench.api.config import ApiBenchError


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
                length = int(head[at + 17 : stop if stop >= 0 else len(head)])
            self.total = end + 4 + length
        if len(self.buf) >= self.total:
            done = time.perf_counter()
            del self.buf[: self.total]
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


def summary(lat_s: Sequence[float], errors: int, wall_s: float, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    lat = np.asarray(lat_s, dtype=np.float64) * 1e3
    out: dict[str, Any] = {
        "requests": int(lat.size),
        "errors": errors,
        "wall_s": round(wall_s, 3),
        "achieved_rps": round(lat.size / wall_s, 1) if wall_s > 0 else 0.0,
    }
    if lat.size:
        out.update({f"p{q}_ms": round(float(np.percentile(lat, q)), 4) for q in (50, 90, 99)})
        out.update({"mean_ms": round(float(lat.mean()), 4), "max_ms": round(float(lat.max()), 4)})
    out.update(extra or {})
    return out


async def _open_loop(
    port: int, requests: list[bytes], rate: float, duration_s: float, max_requests: int, connections: int = 8
) -> tuple[dict[str, Any], list[float]]:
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
    return summary(
        lat,
        errors,
        wall,
        {
            "offered_rps": rate,
            "connections": connections,
            "latency_from": "intended send time",
            "service_p50_ms": round(float(np.percentile(service_ms, 50)), 4) if service_ms.size else None,
            "service_p99_ms": round(float(np.percentile(service_ms, 99)), 4) if service_ms.size else None,
        },
    ), lat


async def _closed_loop(
    port: int, requests: list[bytes], connections: int, duration_s: float, max_requests: int
) -> tuple[dict[str, Any], list[float]]:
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
    return summary(lat, errors, wall, {"connections": connections}), lat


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
            summary, lat = await _open_loop(
                port,
                phase["requests"],
                phase["rate"],
                phase["duration_s"],
                phase["max_requests"],
                phase.get("connections", 8),
            )
        else:
            summary, lat = await _closed_loop(
                port, phase["requests"], phase["connections"], phase["duration_s"], phase["max_requests"]
            )
        summary["name"] = phase["name"]
        results.append({"summary": summary, "latencies_ms": (np.asarray(lat) * 1e3).astype(np.float32)})
    return results


def _loadgen_main(port: int, phases: list[dict[str, Any]], cpu: int | None, busy_poll: bool, conn: Connection) -> None:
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


def run_loadgen(
    port: int, phases: list[dict[str, Any]], cpu: int | None, timeout_s: float, busy_poll: bool = False
) -> list[dict[str, Any]]:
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
