"""A small WebSocket client of the stream for the tests (websockets' sync client + the generated code)."""

from __future__ import annotations

import time
from typing import Any

import httpx
from websockets.sync.client import ClientConnection, connect

from neckhead.simulation.wire import sim_pb2 as pb


def create(base: str, **body: Any) -> dict[str, Any]:
    r = httpx.post(f"{base}/v1/sessions", json=body, timeout=60.0)
    assert r.status_code == 201, r.text
    out: dict[str, Any] = r.json()
    return out


def open_stream(ws_base: str, session: dict[str, Any], **kw: Any) -> ClientConnection:
    return connect(ws_base + session["stream"], max_size=None, open_timeout=10, **kw)


def recv(ws: ClientConnection, timeout: float = 5.0) -> pb.ServerMessage:
    data = ws.recv(timeout=timeout)
    assert isinstance(data, bytes), "the server sends binary messages only"
    return pb.ServerMessage.FromString(data)


def next_of(ws: ClientConnection, kind: str, timeout: float = 5.0) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = recv(ws, max(0.01, deadline - time.monotonic()))
        if msg.WhichOneof("kind") == kind:
            return getattr(msg, kind)
    raise AssertionError(f"no {kind} within {timeout} s")


def send(ws: ClientConnection, seq: int, **command: Any) -> None:
    ws.send(pb.ClientMessage(seq=seq, **command).SerializeToString())
