"""A framework-free process supervisor: start a list of service specs in order, each health-checked before the next,
prefix their logs, restart one that crashes (with backoff), and stop them all in reverse order, leaving nothing behind.

Standard library only (a unit test holds this): the `up` edge (`neckhead.stack.up`) builds the specs; this module
knows processes, probes and signals, nothing of the services.

- Each child runs in its own session (so its own process group, and the terminal's Ctrl-C reaches only the
  supervisor, which stops the children in order) with `PR_SET_PDEATHSIG` = SIGTERM: if the supervisor itself is
  killed, every child is told to stop.
- Its stdout and stderr are one pipe, read by a thread that writes `[name] line` to the supervisor's output
  (carriage-return progress bars are shown at most once a second).
- Ready: a probe (a callable, e.g. an HTTP GET of a health route) returns True, and/or a line of the output
  matches `ready_line`; a service that exits or is not ready within `ready_timeout_s` fails the start, and what was
  started is stopped again (reverse order).
- Stop: `stop_signal` to the group leader (the service's own graceful shutdown: a worker's soft shutdown, a
  server's drain), `stop_timeout_s` to exit, then SIGKILL to the whole group; survivors in the group after the
  leader exited get SIGKILL too.
- A service that exits on its own after it was ready is restarted after a backoff that doubles per consecutive
  crash (`Backoff`), reset once it has stayed up `stable_s`.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import subprocess
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import IO

from neckhead.processes import die_with_parent

Probe = Callable[[], bool]

__all__ = [
    "Backoff",
    "Event",
    "ServiceSpec",
    "StartError",
    "Supervisor",
    "free_port",
    "http_probe",
    "port_free",
    "tcp_probe",
]


class StartError(RuntimeError):
    """A service exited or was not ready in time during the start (the message names it and quotes its last lines)."""


# --- probes ------------------------------------------------------------------------------------------------------


def http_probe(url: str, timeout_s: float = 2.0) -> Probe:
    """True when GET `url` answers 200."""

    def probe() -> bool:
        try:
            with urllib.request.urlopen(url, timeout=timeout_s) as response:
                return int(response.status) == 200
        except (urllib.error.URLError, OSError, ValueError):
            return False

    return probe


def tcp_probe(host: str, port: int, timeout_s: float = 1.0) -> Probe:
    """True when a TCP connection to host:port opens."""

    def probe() -> bool:
        try:
            with socket.create_connection((host, port), timeout=timeout_s):
                return True
        except OSError:
            return False

    return probe


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nothing listens on right now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        port: int = s.getsockname()[1]
        return port


def port_free(host: str, port: int) -> bool:
    """True when `port` can be bound on `host` (nothing listens there)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
        return True


# --- specs and policy --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ServiceSpec:
    """One service: a command, how to tell it is ready, how to stop it."""

    name: str
    argv: Sequence[str]
    env: Mapping[str, str] | None = None
    """The child's whole environment (None: the supervisor's)."""
    cwd: str | None = None
    probe: Probe | None = None
    ready_line: str | None = None
    """A regular expression: ready once a line of the output matches it (with `probe`: both must hold)."""
    ready_timeout_s: float = 120.0
    stop_signal: int = signal.SIGTERM
    stop_timeout_s: float = 20.0
    restart: bool = True
    url: str = ""
    """Shown on its ready line."""
    detail: str = ""
    """Shown on its ready line after the URL."""


@dataclass(frozen=True)
class Backoff:
    """Delay before restart n (1, 2, ...) of a service that keeps crashing: initial_s * factor**(n-1), capped."""

    initial_s: float = 1.0
    factor: float = 2.0
    max_s: float = 30.0
    stable_s: float = 30.0
    """A service up this long since its last start has its crash count reset."""

    def delay(self, consecutive: int) -> float:
        return min(self.max_s, self.initial_s * self.factor ** max(0, consecutive - 1))


@dataclass(frozen=True)
class Event:
    """Something the supervisor did or saw, for reports: started, ready, exited, restarting, stopped."""

    t: float
    service: str
    kind: str
    pid: int | None = None
    code: int | None = None
    detail: str = ""


# --- the child process -------------------------------------------------------------------------------------------


def _in_child() -> None:
    """Before exec: SIGTERM this child when the supervisor dies (the process group comes from start_new_session)."""
    die_with_parent()


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _killpg(pgid: int, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, sig)


class _Output:
    """Writes prefixed lines to one stream under a lock (every service's reader thread shares it)."""

    def __init__(self, stream: IO[str], width: int) -> None:
        self.stream = stream
        self.width = width
        self.lock = threading.Lock()

    def line(self, name: str, text: str) -> None:
        with self.lock:
            try:
                self.stream.write(f"[{name}]".ljust(self.width + 2) + " " + text + "\n")
                self.stream.flush()
            except (ValueError, OSError):  # the stream was closed (the supervisor's output went away)
                pass


class _Service:
    def __init__(self, spec: ServiceSpec, out: _Output, tail_lines: int = 40) -> None:
        self.spec = spec
        self.out = out
        self.proc: subprocess.Popen[bytes] | None = None
        self.reader: threading.Thread | None = None
        self.line_seen = threading.Event()
        self.pattern = re.compile(spec.ready_line) if spec.ready_line else None
        self.tail: list[str] = []
        self.tail_lines = tail_lines
        self.started_at = 0.0
        self.ready = False
        self.crashes = 0
        self.restarts = 0
        self.restart_at: float | None = None

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def spawn(self) -> None:
        self.line_seen.clear()
        self.ready = False
        env = dict(self.spec.env) if self.spec.env is not None else dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        self.proc = subprocess.Popen(
            list(self.spec.argv),
            env=env,
            cwd=self.spec.cwd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=_in_child,
            bufsize=0,
        )
        self.started_at = time.monotonic()
        self.reader = threading.Thread(target=self._read, args=(self.proc,), name=f"log-{self.spec.name}", daemon=True)
        self.reader.start()

    def _emit(self, text: str) -> None:
        text = text.rstrip()
        if not text:
            return
        self.tail.append(text)
        del self.tail[: -self.tail_lines]
        if self.pattern is not None and self.pattern.search(text):
            self.line_seen.set()
        self.out.line(self.spec.name, text)

    def _read(self, proc: subprocess.Popen[bytes]) -> None:
        assert proc.stdout is not None
        buffer = b""
        last_progress = 0.0
        pending = ""
        while True:
            try:
                chunk = proc.stdout.read(65536)
            except (OSError, ValueError):
                break
            if not chunk:
                break
            buffer += chunk
            while True:
                cut = min((i for i in (buffer.find(b"\n"), buffer.find(b"\r")) if i >= 0), default=-1)
                if cut < 0:
                    break
                piece, sep, buffer = buffer[:cut], buffer[cut : cut + 1], buffer[cut + 1 :]
                text = piece.decode(errors="replace")
                if sep == b"\r":  # a progress bar redrawn in place: at most one line a second
                    pending = text
                    now = time.monotonic()
                    if now - last_progress >= 1.0:
                        self._emit(pending)
                        pending, last_progress = "", now
                else:
                    if pending and not text.strip():
                        self._emit(pending)
                    pending = ""
                    self._emit(text)
        if buffer or pending:
            self._emit(pending or buffer.decode(errors="replace"))
        with contextlib.suppress(OSError):
            proc.stdout.close()

    def is_ready(self) -> bool:
        if self.pattern is not None and not self.line_seen.is_set():
            return False
        return self.spec.probe is None or self.spec.probe()

    def stop(self, kill_after_s: float | None = None) -> int | None:
        """Graceful stop of the group leader, then SIGKILL for the group; returns the exit code."""
        proc = self.proc
        if proc is None:
            return None
        timeout = self.spec.stop_timeout_s if kill_after_s is None else kill_after_s
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(self.spec.stop_signal)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                _killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        self.reap_group(grace_s=2.0)
        if self.reader is not None:
            self.reader.join(5.0)
        return proc.returncode

    def reap_group(self, grace_s: float) -> None:
        """What is left of the group after its leader exited: a moment to exit, then SIGKILL."""
        if self.proc is None:
            return
        pgid = self.proc.pid
        deadline = time.monotonic() + grace_s
        while _group_alive(pgid) and time.monotonic() < deadline:
            time.sleep(0.05)
        if _group_alive(pgid):
            _killpg(pgid, signal.SIGKILL)
            deadline = time.monotonic() + 5.0
            while _group_alive(pgid) and time.monotonic() < deadline:
                time.sleep(0.05)


# --- the supervisor ----------------------------------------------------------------------------------------------


@dataclass
class Supervisor:
    """Starts `specs` in order, watches them, stops them in reverse order."""

    specs: Sequence[ServiceSpec]
    stream: IO[str]
    backoff: Backoff = field(default_factory=Backoff)
    poll_s: float = 0.1
    name: str = "up"
    on_event: Callable[[Event], None] | None = None
    events: list[Event] = field(default_factory=list)

    def __post_init__(self) -> None:
        names = [s.name for s in self.specs]
        if len(set(names)) != len(names):
            raise ValueError(f"service names must be unique, got {names}")
        width = max([len(self.name), *(len(n) for n in names)])
        self.out = _Output(self.stream, width)
        self.services = {s.name: _Service(s, self.out) for s in self.specs}
        self._stopping = threading.Event()
        self._started: list[_Service] = []
        self.t0 = time.monotonic()

    # - reporting

    def say(self, text: str) -> None:
        """A line of the supervisor's own, prefixed with its name."""
        self.out.line(self.name, text)

    def _event(self, service: _Service, kind: str, code: int | None = None, detail: str = "") -> None:
        event = Event(round(time.monotonic() - self.t0, 3), service.spec.name, kind, service.pid, code, detail)
        self.events.append(event)
        if self.on_event is not None:
            self.on_event(event)

    def pid(self, name: str) -> int | None:
        return self.services[name].pid

    def restarts(self) -> dict[str, int]:
        return {name: s.restarts for name, s in self.services.items()}

    # - start

    def run_once(self, spec: ServiceSpec, timeout_s: float | None = None) -> int:
        """Run a one-shot command (a setup step) with prefixed output; its exit code (SIGKILLed on timeout or stop)."""
        service = _Service(spec, self.out)
        self._started.append(service)
        try:
            service.spawn()
            assert service.proc is not None
            deadline = None if timeout_s is None else time.monotonic() + timeout_s
            while service.proc.poll() is None:
                if self._stopping.is_set() or (deadline is not None and time.monotonic() > deadline):
                    service.stop(kill_after_s=spec.stop_timeout_s)
                    break
                time.sleep(self.poll_s)
            service.reap_group(grace_s=1.0)
            if service.reader is not None:
                service.reader.join(5.0)
            return int(service.proc.returncode)
        finally:
            self._started.remove(service)

    def start(self) -> None:
        """Every service in order, each ready before the next; on a failure, stop what started and raise StartError."""
        for spec in self.specs:
            if self._stopping.is_set():
                raise StartError("stopped during the start")
            service = self.services[spec.name]
            service.spawn()
            self._started.append(service)
            self._event(service, "started")
            try:
                self._wait_ready(service)
            except StartError:
                self.stop()
                raise
            extra = "  ".join(x for x in (spec.url, spec.detail) if x)
            self.say(
                f"{spec.name:<{self.out.width}} ready in {time.monotonic() - service.started_at:5.1f} s  "
                f"pid {service.pid}" + (f"  {extra}" if extra else "")
            )

    def _wait_ready(self, service: _Service) -> None:
        assert service.proc is not None
        deadline = service.started_at + service.spec.ready_timeout_s
        while True:
            if service.proc.poll() is not None:
                service.reap_group(grace_s=1.0)
                if service.reader is not None:
                    service.reader.join(2.0)
                self._event(service, "exited", service.proc.returncode, "before ready")
                raise StartError(
                    f"{service.spec.name} exited with code {service.proc.returncode} before it was ready"
                    + _quote(service.tail)
                )
            if self._stopping.is_set():
                raise StartError(f"stopped while {service.spec.name} was starting")
            if service.is_ready():
                service.ready = True
                self._event(service, "ready")
                return
            if time.monotonic() > deadline:
                raise StartError(
                    f"{service.spec.name} was not ready within {service.spec.ready_timeout_s:g} s"
                    + _quote(service.tail)
                )
            time.sleep(self.poll_s)

    # - watch

    def request_stop(self) -> None:
        self._stopping.set()

    @property
    def stopping(self) -> bool:
        return self._stopping.is_set()

    def watch(self) -> None:
        """Until `request_stop`: restart services that exit (if their spec says so), with backoff."""
        while not self._stopping.wait(self.poll_s):
            self.check_once()

    def check_once(self) -> None:
        now = time.monotonic()
        for service in self._started:
            if service.proc is None or service.spec.name not in self.services:
                continue
            if service.restart_at is not None:
                if now >= service.restart_at:
                    self._restart(service)
                continue
            if service.alive():
                if not service.ready and service.is_ready():
                    service.ready = True
                    self._event(service, "ready", detail=f"restart {service.restarts}")
                    self.say(f"{service.spec.name} ready again after restart {service.restarts} (pid {service.pid})")
                elif not service.ready and now - service.started_at > service.spec.ready_timeout_s:
                    self.say(
                        f"{service.spec.name} not ready {service.spec.ready_timeout_s:g} s after its restart; "
                        "killing it"
                    )
                    service.stop(kill_after_s=1.0)
                continue
            code = service.proc.returncode
            service.reap_group(grace_s=0.5)
            self._event(service, "exited", code)
            if not service.spec.restart:
                self.say(f"{service.spec.name} exited with code {code} (not restarted)")
                service.restart_at = float("inf")
                continue
            if now - service.started_at >= self.backoff.stable_s:
                service.crashes = 0
            service.crashes += 1
            delay = self.backoff.delay(service.crashes)
            service.restart_at = now + delay
            self.say(
                f"{service.spec.name} exited with code {code}; restarting in {delay:.1f} s "
                f"(restart {service.restarts + 1})"
            )

    def _restart(self, service: _Service) -> None:
        service.restart_at = None
        service.restarts += 1
        service.spawn()
        self._event(service, "restarted", detail=f"restart {service.restarts}")

    # - stop

    def stop(self) -> dict[str, int | None]:
        """Every started service in reverse order (graceful, then SIGKILL); their exit codes."""
        self._stopping.set()
        codes: dict[str, int | None] = {}
        for service in reversed(list(self._started)):
            if service.proc is None:
                continue
            was_alive = service.alive()
            if was_alive:
                how = signal.Signals(service.spec.stop_signal).name
                self.say(
                    f"stopping {service.spec.name} (pid {service.pid}, {how}, up to {service.spec.stop_timeout_s:g} s)"
                )
            t = time.monotonic()
            codes[service.spec.name] = code = service.stop()
            if was_alive:
                self._event(service, "stopped", code)
                self.say(f"{service.spec.name} stopped (code {code}) in {time.monotonic() - t:.1f} s")
        self._started.clear()
        return codes

    def kill_all_now(self) -> None:
        """SIGKILL every group at once (a second Ctrl-C)."""
        for service in list(self._started):
            if service.proc is not None:
                _killpg(service.proc.pid, signal.SIGKILL)


def _quote(tail: Sequence[str]) -> str:
    lines = [line for line in tail if line.strip()][-8:]
    return (": " + " | ".join(lines)) if lines else ""
