"""The console's HTTP API: `create_app(settings)`; `neckhead console` serves it (docs/architecture.md §4).

Reads: `GET /v1/health`, `/v1/jobs` (cheap: manifests, record names, the farm's counters), `/v1/jobs/{id}` (the
shard records: dead letters with reasons), `/v1/runs`, `/v1/runs/{id}`, `/v1/models`, `/v1/workers`, and
the server push `GET /v1/events` (SSE). Actions (the admin key outside NECKHEAD_ENV=dev): `POST /v1/jobs`,
`POST /v1/jobs/{id}/resume`, `POST /v1/runs`, `POST /v1/runs/{id}/cancel`, `POST /v1/models/{name}/promote` (through
the inference API). Every error is problem+json naming the field at fault; a refused action changes nothing.
`/console` serves the built dashboard (web/dist) once it exists.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import json
import math
import re
import time
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import httpx
import redis
from fastapi import Depends, FastAPI, Request
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response, StreamingResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field

from neckhead import __version__
from neckhead.console.errors import ApiError, install_error_handlers
from neckhead.console.farm import FarmReader, dataset_listing, dataset_summary, job_view
from neckhead.console.hub import Hub, Subscriber
from neckhead.console.jobs import JobLauncher
from neckhead.console.settings import ConsoleSettings
from neckhead.data.grid import GRIDS, GridError, GridSpec, parse_grid
from neckhead.errors import NeckheadError
from neckhead.modelcard.registry import Registry, RegistryError, check_name
from neckhead.ratelimit import TokenBuckets
from neckhead.trainer_service.runs import FINAL, Runs, runs_store
from neckhead.trainer_service.settings import TrainServiceSettings
from neckhead.trainer_service.spec import RunRequest, RunSpecError, check_aggregate, check_config
from neckhead.trainer_service.submit import RunConflictError, SubmitError, cancel_run, submit_run

NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$"
_NAME_RE = re.compile(NAME_PATTERN)


class ModelIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    mjcf: str = Field(min_length=1, description="a third-party MJCF file (on the coordinator's machine)")
    head_body: str = Field(min_length=1)
    base_body: str = Field(min_length=1)


class JobIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(pattern=NAME_PATTERN, description="the dataset's directory under data_root (the job's id here)")
    grid: str = Field(min_length=1, description="tiny, small, paper or inline head=A:B:S,shoulders=A:B:S,shard=K")
    model: ModelIn | None = Field(None, description="default: the built-in neck72")


class RegisterIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str


class RunIn(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)
    id: str = Field(pattern=NAME_PATTERN, description="the run directory's name under runs_root")
    data: str = Field(pattern=NAME_PATTERN, description="a dataset id (directory under data_root)")
    config: dict[str, Any] = Field(default_factory=dict, description="TrainConfig fields: arch, preset, overrides")
    resume: bool = False
    verify_data: bool = True
    register_as: RegisterIn | None = Field(None, alias="register", description="add the model to the registry")
    aggregate: dict[str, Any] | None = Field(
        None,
        description="then DAgger rounds (rounds, scenarios_per_round, scenario_duration_s, seed, ...); with resume "
        "on a trained run: only the rounds",
    )


class PromoteIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    version: int | None = Field(None, ge=1)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _read_events(path: Path) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    try:
        with open(path, "rb") as fh:
            for line in fh:
                with contextlib.suppress(ValueError):
                    event = json.loads(line)
                    if isinstance(event, dict):
                        out.append(event)
    except OSError:
        pass
    return out


class Console:
    """What the routes share: settings, stores, the hub."""

    def __init__(self, settings: ConsoleSettings) -> None:
        self.settings = settings
        self.train_settings = TrainServiceSettings(broker_url=settings.broker_url, embedded_dir=settings.embedded_dir)
        self.runs: Runs = runs_store(self.train_settings)
        self.farm = FarmReader(settings.broker_url, settings.embedded_dir)
        self.launcher = JobLauncher(settings)
        self.hub = Hub(settings, self.run_dirs, self.run_records, self.job_figures)
        self.http = httpx.AsyncClient(timeout=httpx.Timeout(5.0, connect=2.0))

    # --- sources ---
    def broker_up(self) -> bool:
        return self.hub.broker != "down"

    def run_records(self) -> list[dict[str, Any]]:
        return self.runs.records()

    def run_dirs(self) -> list[Path]:
        dirs: dict[str, Path] = {}
        root = self.settings.runs_root
        if root.is_dir():
            for entry in root.iterdir():
                if entry.is_dir():
                    dirs[str(entry)] = entry
        if self.broker_up():
            with contextlib.suppress(redis.RedisError, OSError):
                for record in self.runs.records():
                    if record.get("run_dir"):
                        dirs[str(record["run_dir"])] = Path(record["run_dir"])
        return list(dirs.values())

    def dataset_dirs(self) -> list[Path]:
        root = self.settings.data_root
        if not root.is_dir():
            return []
        return sorted(p for p in root.iterdir() if p.is_dir() and (p / "manifest.json").is_file())

    def job_figures(self) -> dict[str, Any]:
        """Live figures of the datasets under data_root (cheap: the farm's bookkeeping, not the shards)."""
        out: dict[str, Any] = {}
        for path in self.dataset_dirs():
            manifest = _read_json(path / "manifest.json")
            if not isinstance(manifest, dict) or "job_id" not in manifest:
                continue
            live = self.farm.live(str(manifest["job_id"]))
            meta = live.get("meta", {})
            out[path.name] = {
                "job_id": manifest["job_id"],
                "manifest_status": manifest.get("status"),
                "state": meta.get("state"),
                "shards_done": live["shards_done"],
                "shards_dead": live["shards_dead"],
                "running": live["running"],
                "queued": meta.get("queued"),
                "poses_done": live["poses_done"],
                "poses_per_s": meta.get("poses_per_s"),
                "eta_s": meta.get("eta_s"),
                "workers_alive": meta.get("workers_alive"),
                "shard_ids": live.get("ids"),
            }
        return out

    # --- views ---
    def job(self, path: Path, detail: bool = True, workers: int | None = None) -> dict[str, Any]:
        """A job's view: with `detail`, from its shard records (dead letters with their reasons); without, from the
        manifest and the record names (the list: no per-shard read). Either way with the farm's live figures."""
        summary = dataset_summary(path) if detail else dataset_listing(path)
        if summary is None:
            raise ApiError(404, f"no dataset {path.name!r} under {self.settings.data_root}", field="id")
        live = None
        if self.broker_up():
            with contextlib.suppress(redis.RedisError, OSError):
                live = self.farm.live(summary["job_id"])
                if workers is None:
                    workers = len(self.farm.workers())
        view = job_view(summary, live, workers)
        view["process"] = self.launcher.view(path.name)
        return view

    def jobs(self) -> list[dict[str, Any]]:
        workers = None
        if self.broker_up():
            with contextlib.suppress(redis.RedisError, OSError):
                workers = len(self.farm.workers())
        out = []
        for path in self.dataset_dirs():
            with contextlib.suppress(ApiError):  # removed meanwhile
                out.append(self.job(path, detail=False, workers=workers))
        return out

    def run_dir_of(self, run_id: str, record: dict[str, Any] | None) -> Path:
        if record is not None and record.get("run_dir"):
            return Path(record["run_dir"])
        return self.settings.runs_root / run_id

    def record(self, run_id: str) -> dict[str, Any] | None:
        if not self.broker_up():
            return None
        try:
            return self.runs.get(run_id)
        except (redis.RedisError, OSError):
            return None

    def run_summary(self, run_id: str, run_dir: Path, record: dict[str, Any] | None) -> dict[str, Any]:
        aggregated = (run_dir / "aggregated" / "metrics.json").is_file()
        metrics = _read_json(run_dir / ("aggregated" if aggregated else ".") / "metrics.json")
        status = (record or {}).get("status")
        if status is None:
            status = (
                "done"
                if (run_dir / "model.json").is_file()
                else ("stopped" if (run_dir / "checkpoint.pt").is_file() else "unknown")
            )
        last = self.hub.last_train.get(run_id)
        return {
            "id": run_id,
            "run_dir": str(run_dir),
            "status": status,
            "attempts": (record or {}).get("attempts"),
            "error": (record or {}).get("error"),
            "registered": (record or {}).get("registered"),
            "cancel_requested": (record or {}).get("cancel_requested", False),
            "test_rmse": metrics.get("test_rmse") if isinstance(metrics, dict) else None,
            "aggregated": aggregated,
            "last_event": last,
        }


def _check_admin(console: Console, request: Request) -> None:
    s = console.settings
    if not s.admin_required:
        return
    assert s.api_key is not None
    challenge = {"WWW-Authenticate": "Bearer"}
    auth, key = request.headers.get("authorization"), request.headers.get("x-api-key")
    if auth is None and key is None:
        raise ApiError(
            401,
            "this action needs the admin key: send 'Authorization: Bearer KEY' or 'X-API-Key: KEY'",
            headers=challenge,
        )
    expected = s.api_key.get_secret_value().encode()
    presented = []
    if auth is not None:
        scheme, _, token = auth.partition(" ")
        presented.append(token.strip().encode() if scheme.lower() == "bearer" else b"")
    if key is not None:
        presented.append(key.encode())
    if not all([hmac.compare_digest(p, expected) for p in presented]):
        raise ApiError(401, "invalid admin key", headers=challenge)


def _web_entry(web_dir: Path) -> Path | None:
    for candidate in (web_dir / "console.html", web_dir / "console" / "index.html"):
        if candidate.is_file():
            return candidate
    return None


PLACEHOLDER = """<!doctype html><html><head><meta charset="utf-8"><title>neckhead console</title></head><body>
<h1>neckhead console</h1><p>The dashboard is not built. Build the web app (<code>cd web && npm ci && npm run build
</code>) so that <code>{web}/console.html</code> or <code>{web}/console/index.html</code> exists, then restart
<code>neckhead console</code>. The API is live meanwhile: <a href="/docs">/docs</a>, <a href="/v1/health">/v1/health
</a>, <a href="/v1/events">/v1/events</a>.</p></body></html>"""


def create_app(settings: ConsoleSettings) -> FastAPI:
    console = Console(settings)
    app = FastAPI(
        title="neckhead console",
        version=__version__,
        lifespan=_lifespan(console),
        description="The data farm's and the trainer's dashboard backend.",
    )
    app.state.console = console
    install_error_handlers(app)

    rate = settings.action_rate_per_s
    buckets = TokenBuckets(rate, settings.action_burst) if rate > 0 else None

    def admin(request: Request) -> None:
        """Every action: the rate limit per client address first (it counts refused attempts too), then the key."""
        if buckets is not None:
            wait = buckets.take(request.client.host if request.client else "-")
            if wait > 0:
                retry = max(1, math.ceil(wait))
                raise ApiError(
                    429,
                    f"too many actions from this address: at most {rate:g} a second (bursts of "
                    f"{settings.action_burst}); retry in {retry} s",
                    headers={"Retry-After": str(retry)},
                )
        _check_admin(console, request)

    guard = [Depends(admin)]
    _add_health_route(app, console)
    _add_job_routes(app, console, guard)
    _add_run_routes(app, console, guard)
    _add_model_routes(app, console, guard)
    _add_worker_route(app, console)
    _add_events_route(app, console)
    _mount_web(app, settings.web_dir)
    return app


def _lifespan(console: Console) -> Callable[[FastAPI], contextlib.AbstractAsyncContextManager[None]]:
    """The hub runs while the app does; the HTTP client to the inference API closes with it."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        await console.hub.start()
        try:
            yield
        finally:
            await console.hub.stop()
            await console.http.aclose()

    return lifespan


def _add_health_route(app: FastAPI, console: Console) -> None:
    @app.get("/v1/health", tags=["ops"])
    def health() -> dict[str, Any]:
        return {
            "status": "ok",
            "version": __version__,
            "env": console.settings.env,
            "broker_url": console.train_settings.describe_broker(),
            **console.hub.health(),
        }


# --- datagen jobs ---
def _add_job_routes(app: FastAPI, console: Console, guard: list[Any]) -> None:
    """/v1/jobs: the datasets under data_root (and jobs still starting), start one, resume one."""
    settings = console.settings

    @app.get("/v1/jobs", tags=["jobs"])
    def list_jobs() -> dict[str, Any]:
        jobs = console.jobs()
        known = {j["id"] for j in jobs}
        starting = [
            {"id": name, "process": console.launcher.view(name), "manifest_status": None}
            for name in console.launcher.procs
            if name not in known
        ]
        return {"jobs": jobs + starting, "broker": console.hub.broker}

    @app.get("/v1/jobs/{job_id}", tags=["jobs"])
    def get_job(job_id: str) -> dict[str, Any]:
        if not _NAME_RE.fullmatch(job_id):
            raise ApiError(404, f"no dataset {job_id!r}", field="id")
        path = settings.data_root / job_id
        if not (path / "manifest.json").is_file() and job_id in console.launcher.procs:
            return {"id": job_id, "process": console.launcher.view(job_id), "manifest_status": None}
        return console.job(path)

    @app.post("/v1/jobs", tags=["jobs"], status_code=202, dependencies=guard)
    def start_job(body: JobIn) -> dict[str, Any]:
        grid, out = _check_job(console, body)
        _require_broker(console)
        settings.data_root.mkdir(parents=True, exist_ok=True)
        proc = console.launcher.start(body.name, out, body.grid, body.model.model_dump() if body.model else None)
        return {
            "id": body.name,
            "out": str(out),
            "grid": grid.name,
            "poses": grid.n_poses,
            "shards": len(grid.shards()),
            "process": proc.view(),
        }

    @app.post("/v1/jobs/{job_id}/resume", tags=["jobs"], status_code=202, dependencies=guard)
    def resume_job(job_id: str) -> dict[str, Any]:
        path = settings.data_root / job_id
        if not _NAME_RE.fullmatch(job_id) or dataset_summary(path) is None:
            raise ApiError(404, f"no dataset {job_id!r} under {settings.data_root}", field="id")
        if console.launcher.running(job_id):
            raise ApiError(409, f"job {job_id} already has a running coordinator", field="id")
        _require_broker(console)
        proc = console.launcher.resume(job_id, path)
        return {"id": job_id, "out": str(path), "process": proc.view()}


def _check_job(console: Console, body: JobIn) -> tuple[GridSpec, Path]:
    """A new job's grid and output directory, or the ApiError that refuses it (nothing changed)."""
    if body.grid not in GRIDS and "=" not in body.grid:
        raise ApiError(
            422,
            f"unknown grid {body.grid!r}: choose {', '.join(sorted(GRIDS))} or an inline "
            "head=A:B:S,shoulders=A:B:S,shard=K",
            field="grid",
        )
    try:
        grid = parse_grid(body.grid)
    except (GridError, NeckheadError, ValueError) as exc:
        raise ApiError(422, str(exc), field="grid") from exc
    if body.model is not None and not Path(body.model.mjcf).is_file():
        raise ApiError(422, f"MJCF file not found: {body.model.mjcf}", field="model.mjcf")
    out = console.settings.data_root / body.name
    if out.exists() and any(out.iterdir()):
        raise ApiError(
            409,
            f"{out} already holds data: resume it (POST /v1/jobs/{body.name}/resume) or choose another name",
            field="name",
        )
    if console.launcher.running(body.name):
        raise ApiError(409, f"job {body.name} is already starting", field="name")
    return grid, out


# --- training runs ---
def _add_run_routes(app: FastAPI, console: Console, guard: list[Any]) -> None:
    """/v1/runs: the runs (queue records and run directories), one run's detail, submit, cancel."""

    @app.get("/v1/runs", tags=["runs"])
    def list_runs() -> dict[str, Any]:
        return _list_runs(console)

    @app.get("/v1/runs/{run_id}", tags=["runs"])
    def get_run(run_id: str) -> dict[str, Any]:
        if not _NAME_RE.fullmatch(run_id):
            raise ApiError(404, f"no run {run_id!r}", field="id")
        record = console.record(run_id)
        run_dir = console.run_dir_of(run_id, record)
        if record is None and not run_dir.is_dir():
            raise ApiError(
                404,
                f"no run {run_id!r} (not in the queue's records, not under {console.settings.runs_root})",
                field="id",
            )
        return _run_detail(console, run_id, run_dir, record)

    @app.post("/v1/runs", tags=["runs"], status_code=202, dependencies=guard)
    def submit(body: RunIn) -> dict[str, Any]:
        request = _run_request(console, body)
        try:
            console.settings.runs_root.mkdir(parents=True, exist_ok=True)
            record = submit_run(console.train_settings, request, console.runs)
        except RunConflictError as exc:
            raise ApiError(409, str(exc), field="id") from exc
        except SubmitError as exc:
            raise ApiError(503, str(exc)) from exc
        return record

    @app.post("/v1/runs/{run_id}/cancel", tags=["runs"], status_code=202, dependencies=guard)
    def cancel(run_id: str) -> dict[str, Any]:
        _require_broker(console)
        record = console.record(run_id) if _NAME_RE.fullmatch(run_id) else None
        if record is None:
            raise ApiError(404, f"no run {run_id!r} in the queue's records", field="id")
        if record.get("status") in FINAL:
            raise ApiError(409, f"run {run_id} is already {record['status']}: nothing to cancel", field="id")
        try:
            return cancel_run(console.train_settings, run_id, console.runs)
        except SubmitError as exc:
            raise ApiError(409, str(exc), field="id") from exc


def _list_runs(console: Console) -> dict[str, Any]:
    runs_root = console.settings.runs_root
    records: dict[str, dict[str, Any]] = {}
    if console.broker_up():
        with contextlib.suppress(redis.RedisError, OSError):
            records = {r["id"]: r for r in console.runs.records() if isinstance(r.get("id"), str)}
    dirs = {p.name: p for p in (runs_root.iterdir() if runs_root.is_dir() else []) if p.is_dir()}
    ids = sorted(set(records) | set(dirs))
    runs = [console.run_summary(i, console.run_dir_of(i, records.get(i)), records.get(i)) for i in ids]
    return {"runs": runs, "broker": console.hub.broker}


def _run_detail(console: Console, run_id: str, run_dir: Path, record: dict[str, Any] | None) -> dict[str, Any]:
    events = _read_events(run_dir / "progress.jsonl")
    history = [e for e in events if e.get("event") == "epoch"]
    phase = next((e.get("phase") for e in reversed(events) if e.get("phase")), None)
    config = _read_json(run_dir / "config.json")
    return {
        **console.run_summary(run_id, run_dir, record),
        "record": record,
        "phase": phase,
        "config": (config or {}).get("config") if isinstance(config, dict) else (record or {}).get("config"),
        "dataset": (config or {}).get("dataset") if isinstance(config, dict) else (record or {}).get("data"),
        "history": history,
        "aggregation": [e for e in events if e.get("event") == "aggregate_round"],
        "events": events[-50:],
        "metrics": _read_json(run_dir / "metrics.json"),
        "card": _read_json(run_dir / "model.json"),
    }


def _run_request(console: Console, body: RunIn) -> RunRequest:
    """What a submitted run asks the train queue for, or the ApiError that refuses it (nothing changed)."""
    settings = console.settings
    data = settings.data_root / body.data
    if dataset_summary(data) is None:
        raise ApiError(422, f"no dataset {body.data!r} under {settings.data_root}", field="data")
    try:
        config = check_config(body.config)
    except RunSpecError as exc:
        raise ApiError(422, str(exc), field=exc.field) from exc
    aggregate = _check_aggregate(body.aggregate)
    if body.register_as is not None:
        try:
            check_name(body.register_as.name)
        except RegistryError as exc:
            raise ApiError(422, str(exc), field="register.name") from exc
    run_dir = settings.runs_root / body.id
    holds = run_dir.is_dir() and any(run_dir.iterdir())
    if holds and not body.resume:
        raise ApiError(409, f"run {body.id} exists: pass resume: true to continue it, or choose another id", field="id")
    if body.resume and not (run_dir / "checkpoint.pt").is_file():
        raise ApiError(409, f"resume: run {body.id} has no checkpoint to continue from", field="resume")
    _require_broker(console)
    return RunRequest(
        run_dir=str(run_dir.resolve()),
        data=str(data.resolve()),
        config=config,
        verify_data=body.verify_data,
        register_dir=settings.registry_location if body.register_as else None,
        register_name=body.register_as.name if body.register_as else None,
        aggregate=aggregate,
    )


def _check_aggregate(fields: dict[str, Any] | None) -> dict[str, Any] | None:
    if fields is None:
        return None
    try:
        checked = check_aggregate(fields)
    except RunSpecError as exc:
        raise ApiError(422, str(exc), field=exc.field) from exc
    model = checked.get("model")
    if model is not None and not Path(model["mjcf"]).is_file():
        raise ApiError(422, f"MJCF file not found: {model['mjcf']}", field="aggregate.model.mjcf")
    return checked


# --- models ---
def _add_model_routes(app: FastAPI, console: Console, guard: list[Any]) -> None:
    """/v1/models: the registry with what the inference API serves; promote through the inference API."""

    @app.get("/v1/models", tags=["models"])
    async def list_models() -> dict[str, Any]:
        settings = console.settings
        registry = Registry(settings.registry_dir)
        served, inference = await _served(console)
        models = [_model_entry(registry, name, served) for name in registry.list()]
        return {"models": models, "registry": str(settings.registry_dir), "inference": inference}

    @app.post("/v1/models/{name}/promote", tags=["models"], dependencies=guard)
    async def promote(name: str, request: Request, body: PromoteIn | None = None) -> Response:
        body = body or PromoteIn()
        _check_promotion(console, name, body.version)
        payload = await _forward_promotion(console, name, body.version, request.headers.get("authorization"))
        return JSONResponse(payload)


def _model_entry(registry: Registry, name: str, served: dict[str, int | None]) -> dict[str, Any]:
    try:
        versions = registry.versions(name)
        promoted = registry.promoted(name)
    except RegistryError as exc:
        return {"name": name, "error": str(exc)}
    return {
        "name": name,
        "promoted": promoted,
        "served": served.get(name),
        "versions": [
            {
                "version": v.version,
                "arch": v.card.get("arch"),
                "preset": v.card.get("preset"),
                "created_utc": v.card.get("created_utc"),
                "metrics": v.card.get("metrics", {}),
                "dataset": v.card.get("dataset", {}).get("id"),
            }
            for v in versions
        ],
    }


def _check_promotion(console: Console, name: str, version: int | None) -> None:
    """A 404 naming the field unless the registry holds the model (and the version asked for)."""
    registry_dir = console.settings.registry_dir
    try:
        numbers = Registry(registry_dir).list().get(check_name(name))
    except RegistryError as exc:
        raise ApiError(404, str(exc), field="name") from exc
    if not numbers:
        raise ApiError(404, f"no model {name!r} in the registry at {registry_dir}", field="name")
    if version is not None and version not in numbers:
        raise ApiError(
            404, f"model {name!r} has no v{version} (versions: {', '.join(f'v{n}' for n in numbers)})", field="version"
        )


async def _forward_promotion(console: Console, name: str, version: int | None, forwarded: str | None) -> Any:
    """POST the promotion to the inference API (with the console's admin key, else the caller's); its JSON body,
    or the ApiError that says why it did not happen (its 5xx and no answer are a 502)."""
    settings = console.settings
    headers = {"Content-Type": "application/json"}
    key = settings.api_key.get_secret_value() if settings.api_key is not None else None
    if key:
        headers["Authorization"] = f"Bearer {key}"
    elif forwarded:
        headers["Authorization"] = forwarded
    url = f"{settings.inference_url.rstrip('/')}/v1/models/{name}/promote"
    try:
        upstream = await console.http.post(url, content=json.dumps({"version": version}), headers=headers)
    except httpx.HTTPError as exc:
        raise ApiError(502, f"the inference API at {settings.inference_url} did not answer: {exc}") from exc
    try:
        payload = upstream.json()
    except ValueError:
        payload = {"detail": upstream.text[:500]}
    if not isinstance(payload, dict):  # an answer that is not a JSON object must not become a 500 here
        payload = {"detail": upstream.text[:500]}
    if upstream.status_code >= 400:
        status = upstream.status_code if upstream.status_code < 500 else 502
        raise ApiError(
            status,
            f"the inference API refused the promotion: {payload.get('detail', payload)}",
            field="version" if upstream.status_code in (404, 409) else None,
        )
    return payload


# --- workers ---
def _add_worker_route(app: FastAPI, console: Console) -> None:
    @app.get("/v1/workers", tags=["ops"])
    def workers() -> dict[str, Any]:
        out: dict[str, Any] = {"broker": console.hub.broker, "queues": {}}
        if not console.broker_up():
            return out
        try:
            datagen = console.farm.workers()
            train = console.runs.workers()
        except (redis.RedisError, OSError) as exc:
            return {**out, "error": str(exc)}
        out["queues"] = {
            "datagen": {"alive": len(datagen), "workers": datagen},
            "train": {"alive": len(train), "workers": train},
        }
        return out


# --- server push ---
def _add_events_route(app: FastAPI, console: Console) -> None:
    @app.get("/v1/events", tags=["events"], response_class=StreamingResponse)
    async def events(request: Request) -> StreamingResponse:
        hub = console.hub
        sub = hub.subscribe(request.headers.get("last-event-id") or request.query_params.get("last_event_id"))
        return StreamingResponse(
            _event_stream(hub, sub, request),
            media_type="text/event-stream",
            headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
        )


async def _event_stream(hub: Hub, sub: Subscriber, request: Request) -> AsyncIterator[str]:
    """One SSE client's frames: the retry hint, the health now, then the hub's events (a ping every 15 s of
    quiet); ends when the client goes, the hub stops, or the client fell behind its queue."""
    try:
        yield "retry: 1000\n\n"
        yield hub.frame("health", hub.health())
        for missed in sub.backlog:  # what it missed while reconnecting (or a reset), before anything live
            yield missed
        sub.backlog = []
        while True:
            try:
                item = await asyncio.wait_for(sub.queue.get(), 15.0)
            except TimeoutError:
                if await request.is_disconnected():
                    return
                yield f": ping {time.time():.0f}\n\n"
                continue
            if item is None:
                return
            yield item
            if sub.overflowed and sub.queue.empty():
                return
    finally:
        hub.unsubscribe(sub)


def _require_broker(console: Console) -> None:
    if console.hub.broker == "down":
        raise ApiError(
            503,
            f"the broker at {console.train_settings.describe_broker()} is unreachable; nothing was "
            "changed: retry once GET /v1/health says broker up",
            headers={"Retry-After": "2"},
        )


async def _served(console: Console) -> tuple[dict[str, int | None], dict[str, Any]]:
    url = f"{console.settings.inference_url.rstrip('/')}/v1/models"
    try:
        response = await console.http.get(url, timeout=2.0)
        response.raise_for_status()
        body = response.json()
    except (httpx.HTTPError, ValueError) as exc:
        return {}, {"url": console.settings.inference_url, "status": "down", "error": str(exc)}
    served: dict[str, int | None] = {
        str(m.get("name")): m.get("version") for m in body.get("models", []) if isinstance(m, dict)
    }
    return served, {"url": console.settings.inference_url, "status": "up", "default": body.get("default")}


def _mount_web(app: FastAPI, web_dir: Path) -> None:
    entry = _web_entry(web_dir)

    @app.get("/console", include_in_schema=False)
    @app.get("/console/", include_in_schema=False)
    def console_page() -> Response:
        if entry is None:
            return HTMLResponse(PLACEHOLDER.format(web=web_dir), status_code=200)
        return FileResponse(entry)

    if entry is not None:
        app.mount("/console", StaticFiles(directory=entry.parent), name="console")
        if (web_dir / "assets").is_dir():
            app.mount("/assets", StaticFiles(directory=web_dir / "assets"), name="assets")
