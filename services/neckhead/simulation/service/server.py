"""The simulation service's HTTP edge (FastAPI on uvicorn): thin routes over the session core.

    POST   /v1/sessions {model?, controller?, scenario?}   201 {"id", "model", "controller", "scenario", "stream"}
    GET    /v1/sessions, /v1/sessions/{id}                  controller state, scenario, sim time, clients
    DELETE /v1/sessions/{id}
    GET    /v1/sessions/{id}/recording?format=parquet|csv   the per-tick table (the last recording_s seconds)
    WS     /v1/sessions/{id}/stream                         binary protobuf (see stream.py)
    GET    /v1/scenarios, /v1/controllers, /v1/models/{name}/meshes, /v1/health/live, /v1/health/ready
    GET    /                                                the browser viewer (web/dist) when built

Errors are application/problem+json naming the field. Each session runs in its own worker process (runner.py);
the server only relays bytes: the newest frame into each client's single-slot mailbox, sent when that client's
socket is ready and its stream rate allows (latest frame wins).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import math
import os
import secrets
import time
import uuid
from collections import deque
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from typing import Any

from fastapi import FastAPI, Request, WebSocket
from fastapi.responses import JSONResponse, PlainTextResponse, Response
from pydantic import BaseModel, ConfigDict, ValidationError
from starlette.websockets import WebSocketDisconnect

from neckhead.ratelimit import TokenBuckets
from neckhead.simulation.scenario import scenario_names
from neckhead.simulation.service import stream
from neckhead.simulation.service.runner import SessionHandle, SessionStartError, start_session
from neckhead.simulation.service.session import DEFAULT_SCENARIO, CommandError, Mailbox, SessionConfig, check_stream_hz
from neckhead.simulation.service.settings import SimSettings
from neckhead.simulation.wire import sim_pb2 as pb

log = logging.getLogger("neckhead.sim")
PROBLEM = "application/problem+json"
CLOSE_UNSUPPORTED, CLOSE_INVALID, CLOSE_TOO_BIG, CLOSE_POLICY = 1003, 1007, 1009, 1008


class ApiError(Exception):
    def __init__(self, status: int, title: str, detail: str, field: str | None = None) -> None:
        super().__init__(detail)
        self.status, self.title, self.detail, self.field = status, title, detail, field


def problem(status: int, title: str, detail: str, field: str | None = None) -> JSONResponse:
    body: dict[str, Any] = {"type": "about:blank", "title": title, "status": status, "detail": detail}
    if field is not None:
        body["field"] = field
    return JSONResponse(body, status_code=status, media_type=PROBLEM)


def same_api_controller(spec: str, named: dict[str, str]) -> str | None:
    """A name for `spec` when it is another model on an inference API that a named controller already uses (the
    dashboard's "open in viewer" on a registry version), else None: a session never calls an arbitrary URL."""
    from urllib.parse import urlsplit

    parts = urlsplit(spec)
    model = parts.path.strip("/")
    if parts.scheme not in ("http", "https") or not model or "/" in model:
        return None
    bases = {
        urlsplit(v)._replace(path="", query="", fragment="").geturl()
        for v in named.values()
        if v.startswith(("http://", "https://"))
    }
    if parts._replace(path="", query="", fragment="").geturl() not in bases:
        return None
    return model if model not in named else spec


class CreateSession(BaseModel):
    model_config = ConfigDict(extra="forbid")
    model: str | None = None
    controller: str | None = None
    scenario: str | None = None


@dataclass
class Client:
    id: int
    rate_hz: float
    event: asyncio.Event = field(default_factory=asyncio.Event)
    frames: Mailbox[bytes] = field(default_factory=Mailbox)
    messages: deque[bytes] = field(default_factory=lambda: deque(maxlen=64))
    sent: int = 0


@dataclass
class Entry:
    id: str
    handle: SessionHandle
    model: str
    controller: str
    scenario: str
    created: float
    clients: dict[int, Client] = field(default_factory=dict)
    last_client_s: float = field(default_factory=time.monotonic)
    latest: bytes = b""
    frames_in: int = 0
    _scheduled: bool = False


class Hub:
    """The sessions of this server and their clients (event-loop side)."""

    def __init__(self, settings: SimSettings) -> None:
        self.settings = settings
        self.sessions: dict[str, Entry] = {}
        self.loop: asyncio.AbstractEventLoop | None = None
        self._client_ids = itertools.count(1)
        self._creating = 0

    # called from the runner's reader thread
    def _on_frame(self, entry: Entry, data: bytes) -> None:
        entry.latest = data
        entry.frames_in += 1
        if not entry._scheduled and self.loop is not None:
            entry._scheduled = True
            self.loop.call_soon_threadsafe(self._fan_out, entry)

    def _fan_out(self, entry: Entry) -> None:
        entry._scheduled = False
        data = entry.latest
        for c in entry.clients.values():
            c.frames.put(data)
            c.event.set()

    def _on_message(self, entry: Entry, client_id: int | None, data: bytes) -> None:
        if self.loop is not None:
            self.loop.call_soon_threadsafe(self._deliver, entry, client_id, data)

    def _deliver(self, entry: Entry, client_id: int | None, data: bytes) -> None:
        for c in entry.clients.values():
            if client_id is None or c.id == client_id:
                c.messages.append(data)
                c.event.set()

    async def create(self, body: CreateSession) -> Entry:
        s = self.settings
        named = s.named_controllers()
        model = body.model or s.model
        controller = body.controller or s.default_controller_name()
        scenario = body.scenario or DEFAULT_SCENARIO
        from neckhead.biomech.registry import REGISTRY

        if model not in REGISTRY:
            raise ApiError(404, "unknown model", f"unknown model {model!r}; one of {', '.join(REGISTRY)}", "model")
        if controller not in named:
            extra = same_api_controller(controller, named)
            if extra is None:
                raise ApiError(
                    422,
                    "unknown controller",
                    f"unknown controller {controller!r}; one of "
                    f"{', '.join(named)}, or http://HOST:PORT/MODEL[@vN] on an inference API of theirs",
                    "controller",
                )
            named = {**named, extra: controller}
            controller = extra
        if scenario not in scenario_names():
            raise ApiError(
                404,
                "unknown scenario",
                f"unknown scenario {scenario!r}; one of {', '.join(scenario_names())}",
                "scenario",
            )
        if len(self.sessions) + self._creating >= s.max_sessions:
            raise ApiError(
                429,
                "too many sessions",
                f"this server runs at most {s.max_sessions} sessions; delete "
                "one (DELETE /v1/sessions/{id}) or wait for an idle one to close",
            )
        sid = uuid.uuid4().hex[:12]
        config = SessionConfig(
            session_id=sid,
            model=model,
            controller=controller,
            controllers={k: v for k, v in named.items() if k not in ("oracle", "reflex")},
            scenario=scenario,
            stream_hz=s.stream_hz,
            paced=s.paced,
            api_timeout_s=s.api_timeout_s,
            retry_s=s.retry_s,
            recording_s=s.recording_s,
            meshes_url=f"/v1/models/{model}/meshes",
        )
        holder: dict[str, Entry] = {}
        handle = start_session(
            s.runner, config, lambda d: self._on_frame(holder["e"], d), lambda c, d: self._on_message(holder["e"], c, d)
        )
        entry = Entry(sid, handle, model, controller, scenario, time.time())
        holder["e"] = entry
        self._creating += 1
        try:
            await asyncio.to_thread(handle.wait_ready, s.start_timeout_s)
        except SessionStartError as exc:
            await asyncio.to_thread(handle.close)
            raise ApiError(422, "session failed to start", str(exc)) from exc
        finally:
            self._creating -= 1
        self.sessions[sid] = entry
        log.info("session %s started (model %s, controller %s, scenario %s)", sid, model, controller, scenario)
        return entry

    def get(self, sid: str) -> Entry:
        entry = self.sessions.get(sid)
        if entry is None:
            raise ApiError(404, "no such session", f"no session {sid!r}", "id")
        return entry

    async def delete(self, sid: str) -> None:
        entry = self.sessions.pop(sid, None)
        if entry is None:
            raise ApiError(404, "no such session", f"no session {sid!r}", "id")
        await asyncio.to_thread(entry.handle.close)
        log.info("session %s closed", sid)

    async def describe(self, entry: Entry) -> dict[str, Any]:
        try:
            status = await asyncio.to_thread(entry.handle.call, "status", None, 5.0)
        except Exception as exc:
            status = {"error": str(exc)}
        return {
            "id": entry.id,
            "model": entry.model,
            "controller": status.get("controller"),
            "scenario": status.get("scenario", entry.scenario),
            "sim_time_s": status.get("sim_time_s"),
            "paused": status.get("paused"),
            "time_scale": status.get("time_scale"),
            "realtime_factor": status.get("realtime_factor"),
            "collapsed": status.get("collapsed"),
            "clients": len(entry.clients),
            "frames": entry.frames_in,
            "stream": f"/v1/sessions/{entry.id}/stream",
        }

    def publish_rate(self, entry: Entry) -> None:
        rate = max((c.rate_hz for c in entry.clients.values()), default=self.settings.stream_hz)
        with contextlib.suppress(SessionStartError):
            entry.handle.set_publish_rate(rate)

    async def reap_idle(self) -> None:
        while True:
            await asyncio.sleep(min(1.0, self.settings.idle_timeout_s / 4))
            now = time.monotonic()
            for sid, entry in list(self.sessions.items()):
                dead = not getattr(entry.handle, "alive", True)
                if dead or (not entry.clients and now - entry.last_client_s > self.settings.idle_timeout_s):
                    log.info("session %s: %s, closing", sid, "worker exited" if dead else "idle")
                    with contextlib.suppress(ApiError):
                        await self.delete(sid)

    async def close_all(self) -> None:
        for sid in list(self.sessions):
            with contextlib.suppress(ApiError):
                await self.delete(sid)


def _token_of(request_headers: Any, query: Any) -> str | None:
    auth = request_headers.get("authorization", "")
    if auth.lower().startswith("bearer "):
        return str(auth[7:].strip())
    token = query.get("token")
    return str(token) if token else None


def _authorized(settings: SimSettings, headers: Any, query: Any) -> bool:
    want = settings.token_value
    if want is None:
        return True
    got = _token_of(headers, query)
    return got is not None and secrets.compare_digest(got.encode(), want.encode())


def create_app(settings: SimSettings | None = None) -> FastAPI:
    settings = settings or SimSettings()
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # inherited by the session processes (spawned)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    hub = Hub(settings)
    app = FastAPI(title="neckhead simulation", version="1", lifespan=_lifespan(hub))
    app.state.hub = hub
    app.state.settings = settings
    _add_errors_and_auth(app, settings)
    _add_health_routes(app, hub, settings)
    _add_session_routes(app, hub)
    _add_catalogue_routes(app, settings)
    _add_stream_route(app, hub, settings)
    _add_viewer(app, settings)
    return app


def _lifespan(hub: Hub) -> Callable[[FastAPI], contextlib.AbstractAsyncContextManager[None]]:
    """The app's lifespan: the hub on the running loop with its idle reaper; every session closed at the end."""

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        hub.loop = asyncio.get_running_loop()
        reaper = asyncio.create_task(hub.reap_idle())
        try:
            yield
        finally:
            reaper.cancel()
            await hub.close_all()

    return lifespan


def _add_errors_and_auth(app: FastAPI, settings: SimSettings) -> None:
    """ApiError as problem+json; the access token on /v1/ (health aside)."""

    @app.exception_handler(ApiError)
    async def _api_error(_: Request, exc: ApiError) -> JSONResponse:
        return problem(exc.status, exc.title, exc.detail, exc.field)

    @app.middleware("http")
    async def _auth(request: Request, call_next: Any) -> Response:
        path = request.url.path
        if (
            path.startswith("/v1/")
            and not path.startswith("/v1/health/")
            and not _authorized(settings, request.headers, request.query_params)
        ):
            return problem(401, "unauthorized", "an access token is required: Authorization: Bearer TOKEN")
        response: Response = await call_next(request)
        return response


def _add_health_routes(app: FastAPI, hub: Hub, settings: SimSettings) -> None:
    @app.get("/v1/health/live")
    async def live() -> dict[str, Any]:
        return {"status": "live"}

    @app.get("/v1/health/ready")
    async def ready() -> dict[str, Any]:
        return {"status": "ready", "sessions": len(hub.sessions), "max_sessions": settings.max_sessions}


def _add_session_routes(app: FastAPI, hub: Hub) -> None:
    """/v1/sessions: create (rate-limited per client address), list, describe, delete, and a session's recording."""
    rate = hub.settings.session_rate_per_s
    buckets = TokenBuckets(rate, hub.settings.session_burst) if rate > 0 else None

    @app.post("/v1/sessions", status_code=201)
    async def create(request: Request) -> JSONResponse:
        if buckets is not None:
            wait = buckets.take(request.client.host if request.client else "-")
            if wait > 0:
                retry = max(1, math.ceil(wait))
                response = problem(
                    429,
                    "too many new sessions",
                    f"at most {rate:g} new sessions a second from one "
                    f"address (bursts of {hub.settings.session_burst}); retry in {retry} s",
                )
                response.headers["Retry-After"] = str(retry)
                return response
        raw = await request.body()
        try:
            body = CreateSession.model_validate_json(raw or b"{}")
        except ValidationError as exc:
            err = exc.errors()[0]
            where = ".".join(str(p) for p in err.get("loc", ())) or "body"
            raise ApiError(422, "invalid request", f"{where}: {err.get('msg')}", where) from None
        entry = await hub.create(body)
        return JSONResponse(
            {
                "id": entry.id,
                "model": entry.model,
                "controller": entry.controller,
                "scenario": entry.scenario,
                "stream": f"/v1/sessions/{entry.id}/stream",
            },
            status_code=201,
        )

    @app.get("/v1/sessions")
    async def list_sessions() -> list[dict[str, Any]]:
        return [await hub.describe(e) for e in list(hub.sessions.values())]

    @app.get("/v1/sessions/{sid}")
    async def get_session(sid: str) -> dict[str, Any]:
        return await hub.describe(hub.get(sid))

    @app.delete("/v1/sessions/{sid}", status_code=204)
    async def delete_session(sid: str) -> Response:
        await hub.delete(sid)
        return Response(status_code=204)

    @app.get("/v1/sessions/{sid}/recording")
    async def recording(sid: str, format: str = "parquet") -> Response:
        entry = hub.get(sid)
        if format not in ("parquet", "csv"):
            raise ApiError(422, "invalid format", f"format must be parquet or csv, got {format!r}", "format")
        data = await asyncio.to_thread(entry.handle.call, "recording", format, 30.0)
        media = "application/vnd.apache.parquet" if format == "parquet" else "text/csv"
        return Response(
            data, media_type=media, headers={"Content-Disposition": f'attachment; filename="session-{sid}.{format}"'}
        )


def _add_catalogue_routes(app: FastAPI, settings: SimSettings) -> None:
    """What a client may pick from: scenarios, controllers, and a model's meshes (cached per model)."""

    @app.get("/v1/scenarios")
    async def scenarios() -> list[dict[str, Any]]:
        from neckhead.simulation.scenario import library_scenarios

        return [
            {
                "name": sc.name,
                "duration_s": sc.duration_s,
                "description": sc.description,
                "tags": list(sc.tags),
                "default": sc.name == DEFAULT_SCENARIO,
            }
            for sc in library_scenarios()
        ]

    @app.get("/v1/controllers")
    async def controllers() -> list[dict[str, Any]]:
        default = settings.default_controller_name()
        return [
            {
                "name": n,
                "spec": spec,
                "kind": "builtin" if n == spec else ("api" if spec.startswith("http") else "onnx"),
                "default": n == default,
            }
            for n, spec in settings.named_controllers().items()
        ]

    mesh_cache: dict[str, list[dict[str, Any]]] = {}

    @app.get("/v1/models/{name}/meshes")
    async def meshes(name: str) -> dict[str, Any]:
        from neckhead.biomech.model import ModelError
        from neckhead.biomech.registry import REGISTRY, load_registered

        if name not in REGISTRY:
            raise ApiError(404, "unknown model", f"unknown model {name!r}; one of {', '.join(REGISTRY)}", "name")
        if name not in mesh_cache:
            try:
                model = await asyncio.to_thread(load_registered, name)
            except ModelError as exc:
                raise ApiError(404, "model unavailable", str(exc), "name") from exc
            mesh_cache[name] = stream.mesh_data(model)
        return {"model": name, "meshes": mesh_cache[name]}


def _add_stream_route(app: FastAPI, hub: Hub, settings: SimSettings) -> None:
    """WS /v1/sessions/{sid}/stream: a client of the session until either side closes."""

    @app.websocket("/v1/sessions/{sid}/stream")
    async def ws_stream(ws: WebSocket, sid: str) -> None:
        entry = await _admit(ws, hub, settings, sid)
        if entry is None:
            return
        await ws.accept()
        client = Client(next(hub._client_ids), settings.stream_hz)
        entry.clients[client.id] = client
        hub.publish_rate(entry)
        sender = asyncio.create_task(_send_loop(ws, entry, client))
        try:
            await _receive_loop(ws, hub, entry, client, settings.max_message_bytes)
        finally:
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await sender
            entry.clients.pop(client.id, None)
            entry.last_client_s = time.monotonic()
            hub.publish_rate(entry)


async def _admit(ws: WebSocket, hub: Hub, settings: SimSettings, sid: str) -> Entry | None:
    """The session a stream socket may join; None once the socket is closed (origin, token, no such session)."""
    origin = ws.headers.get("origin")
    if settings.allowed_origins and origin is not None and origin not in settings.allowed_origins:
        await ws.close(CLOSE_POLICY, "origin not allowed")
        return None
    if not _authorized(settings, ws.headers, ws.query_params):
        await ws.close(CLOSE_POLICY, "an access token is required (?token= or Authorization: Bearer)")
        return None
    entry = hub.sessions.get(sid)
    if entry is None:
        await ws.close(4404, f"no session {sid}")
    return entry


def _add_viewer(app: FastAPI, settings: SimSettings) -> None:
    """GET /: the browser viewer (web/dist) when built, else a line saying how to build it."""
    web = settings.web_dir
    if web.is_dir() and (web / "index.html").is_file():
        from fastapi.staticfiles import StaticFiles

        app.mount("/", StaticFiles(directory=str(web), html=True), name="web")
    else:

        @app.get("/", response_class=PlainTextResponse)
        async def index() -> str:
            return (
                f"neckhead simulation service. The browser viewer is not built ({web} is missing): run "
                "`npm ci && npm run build` in web/, then restart. API: /v1/sessions, /docs.\n"
            )


async def _send_loop(ws: WebSocket, entry: Entry, client: Client) -> None:
    await ws.send_bytes(entry.handle.scene)
    last = 0.0
    while True:
        await client.event.wait()
        client.event.clear()
        while client.messages:
            await ws.send_bytes(client.messages.popleft())
        wait = last + 1.0 / client.rate_hz - time.monotonic()
        if wait > 0:
            await asyncio.sleep(wait)
        frame = client.frames.take()  # the newest, whatever came meanwhile
        if frame is None:
            continue
        await ws.send_bytes(frame)
        client.sent += 1
        last = time.monotonic()


async def _receive_loop(ws: WebSocket, hub: Hub, entry: Entry, client: Client, max_bytes: int) -> None:
    while True:
        try:
            message = await ws.receive()
        except (WebSocketDisconnect, RuntimeError):
            return
        if message["type"] == "websocket.disconnect":
            return
        data = message.get("bytes")
        if data is None:
            await ws.close(CLOSE_UNSUPPORTED, "binary protobuf ClientMessage only")
            return
        if len(data) > max_bytes:
            await ws.close(CLOSE_TOO_BIG, f"message over {max_bytes} bytes")
            return
        try:
            msg = pb.ClientMessage.FromString(data)
        except Exception:
            await ws.close(CLOSE_INVALID, "not a ClientMessage")
            return
        if msg.WhichOneof("command") == "set_stream_rate":
            try:
                client.rate_hz = check_stream_hz(float(msg.set_stream_rate.hz))
            except CommandError as exc:
                client.messages.append(stream.error_message(msg.seq, exc.field, exc.message))
                client.event.set()
                continue
            hub.publish_rate(entry)
        if entry.id not in hub.sessions:
            await ws.close(1001, "session closed")
            return
        entry.handle.command(client.id, data)


def run(
    host: str | None = None,
    port: int | None = None,
    controller: str | None = None,
    model: str | None = None,
    **overrides: Any,
) -> int:
    """`neckhead sim`: serve until interrupted; 0 on a clean stop, 2 on bad settings."""
    import uvicorn

    values: dict[str, Any] = {
        k: v
        for k, v in {"host": host, "port": port, "controller": controller, "model": model, **overrides}.items()
        if v is not None
    }
    try:
        settings = SimSettings(**values)
    except ValidationError as exc:
        print(f"neckhead sim: bad settings:\n{exc}")
        return 2
    logging.basicConfig(level=settings.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s %(message)s")
    app = create_app(settings)
    uvicorn.run(
        app,
        host=settings.host,
        port=settings.port,
        ws="websockets",
        ws_max_size=settings.max_message_bytes,
        log_level=settings.log_level,
        access_log=False,
    )
    return 0
