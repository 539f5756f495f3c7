"""Where a session's driver runs: a worker process (the default: sessions run in parallel on the machine's cores,
free of the server's GIL) or a thread of the server process (tests, one-core use). Framework-free.

Both speak the driver's inbox/emit items (`session.Driver`); the handle dispatches what the driver emits to the
server's callbacks: `on_frame(bytes)` for every published frame, `on_message(client_id | None, bytes)` for
errors (to one client) and notices (to all). Measured on the 2-core box: 4 loops in threads of one process reach
~1.1x real time each unpaced (the GIL), too little headroom; in processes each gets its own core share.
"""

from __future__ import annotations

import contextlib
import itertools
import multiprocessing as mp
import queue
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any, Literal

from neckhead.simulation.service.session import Driver, Session, SessionConfig

RunnerKind = Literal["process", "thread"]
OnFrame = Callable[[bytes], None]
OnMessage = Callable[["int | None", bytes], None]


class SessionStartError(RuntimeError):
    """The session could not start (its model, scenario or controller failed to build)."""


class SessionHandle(ABC):
    """A running session, as the server sees it."""

    def __init__(self, config: SessionConfig, on_frame: OnFrame, on_message: OnMessage) -> None:
        self.config = config
        self.on_frame, self.on_message = on_frame, on_message
        self.scene = b""
        self._ready: Future[bytes] = Future()
        self._calls: dict[int, Future[Any]] = {}
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self.closed = False

    # the transport (a thread or a worker process: the subclasses)
    @abstractmethod
    def _send(self, item: tuple[Any, ...]) -> None: ...

    def _dispatch(self, item: tuple[Any, ...]) -> None:
        kind = item[0]
        if kind == "frame":
            self.on_frame(item[1])
        elif kind == "msg":
            self.on_message(item[1], item[2])
        elif kind == "reply":
            fut = self._calls.pop(item[1], None)
            if fut is not None and not fut.done():
                if isinstance(item[2], BaseException):
                    fut.set_exception(item[2])
                else:
                    fut.set_result(item[2])
        elif kind == "ready":
            self.scene = item[1]
            self._ready.set_result(item[1])
        elif kind == "failed" and not self._ready.done():
            self._ready.set_exception(SessionStartError(item[1]))

    def wait_ready(self, timeout_s: float) -> bytes:
        try:
            return self._ready.result(timeout_s)
        except TimeoutError as exc:
            raise SessionStartError(f"the session did not start within {timeout_s:g} s") from exc

    def command(self, client_id: int, data: bytes) -> None:
        self._send(("cmd", client_id, data))

    def set_publish_rate(self, hz: float) -> None:
        self._send(("rate", hz))

    def call(self, name: str, arg: Any = None, timeout_s: float = 10.0) -> Any:
        req = next(self._ids)
        fut: Future[Any] = Future()
        self._calls[req] = fut
        self._send(("call", req, name, arg))
        return fut.result(timeout_s)

    @property
    @abstractmethod
    def alive(self) -> bool: ...

    @abstractmethod
    def close(self) -> None: ...


def _drive(
    config: SessionConfig, emit: Callable[[tuple[Any, ...]], None], inbox_get: Callable[[float], tuple[Any, ...] | None]
) -> None:
    try:
        session = Session(config)
    except Exception as exc:
        emit(("failed", f"{type(exc).__name__}: {exc}"))
        return
    emit(("ready", session.scene_bytes))
    Driver(session, emit).run(inbox_get)


class ThreadSession(SessionHandle):
    def __init__(self, config: SessionConfig, on_frame: OnFrame, on_message: OnMessage) -> None:
        super().__init__(config, on_frame, on_message)
        self._inbox: queue.Queue[tuple[Any, ...]] = queue.Queue()

        def get(timeout: float) -> tuple[Any, ...] | None:
            try:
                return self._inbox.get(timeout=timeout) if timeout > 0 else self._inbox.get_nowait()
            except queue.Empty:
                return None

        self._thread = threading.Thread(
            target=_drive, args=(config, self._dispatch, get), name=f"session-{config.session_id}", daemon=True
        )
        self._thread.start()

    def _send(self, item: tuple[Any, ...]) -> None:
        self._inbox.put(item)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def close(self) -> None:
        self.closed = True
        self._inbox.put(("stop",))
        self._thread.join(5.0)


def _child_main(conn: Any, config: SessionConfig) -> None:
    """A worker process: one session, driven until "stop" or until the server's end of the pipe closes."""
    import os
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the server stops its sessions itself
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    def emit(item: tuple[Any, ...]) -> None:
        try:
            conn.send(item)
        except (BrokenPipeError, EOFError, OSError):
            raise SystemExit(0) from None

    def get(timeout: float) -> tuple[Any, ...] | None:
        try:
            if conn.poll(timeout):
                item: tuple[Any, ...] = conn.recv()
                return item
        except (EOFError, OSError):
            return ("stop",)
        return None

    _drive(config, emit, get)


class ProcessSession(SessionHandle):
    def __init__(self, config: SessionConfig, on_frame: OnFrame, on_message: OnMessage) -> None:
        super().__init__(config, on_frame, on_message)
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(
            target=_child_main, args=(child, config), name=f"session-{config.session_id}", daemon=True
        )
        self._proc.start()
        child.close()
        self._send_lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, name=f"session-reader-{config.session_id}", daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    @property
    def alive(self) -> bool:
        return self._proc.is_alive()

    def _read(self) -> None:
        while True:
            try:
                item = self._conn.recv()
            except (EOFError, OSError):
                break
            self._dispatch(item)
        if not self._ready.done():
            self._ready.set_exception(SessionStartError(f"the session process exited ({self._proc.exitcode})"))
        for fut in list(self._calls.values()):
            if not fut.done():
                fut.set_exception(SessionStartError("the session process exited"))

    def _send(self, item: tuple[Any, ...]) -> None:
        with self._send_lock:
            try:
                self._conn.send(item)
            except (BrokenPipeError, OSError) as exc:
                raise SessionStartError("the session process is gone") from exc

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        with contextlib.suppress(SessionStartError):
            self._send(("stop",))
        self._proc.join(5.0)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(2.0)
        self._conn.close()


def start_session(kind: RunnerKind, config: SessionConfig, on_frame: OnFrame, on_message: OnMessage) -> SessionHandle:
    cls = ProcessSession if kind == "process" else ThreadSession
    return cls(config, on_frame, on_message)
