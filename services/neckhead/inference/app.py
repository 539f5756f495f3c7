"""The inference API (FastAPI + ONNX Runtime): `create_app(settings)` builds it; the routes are thin.

Endpoints: `POST /v1/activations` (one state or a batch in user units), `GET /v1/models`, `GET /v1/models/{name}`,
`POST /v1/models/{name}/promote` (admin), the Open Inference Protocol v2 (`/v2`, health, model metadata and
readiness, `infer` with and without `/versions/{v}`, JSON and binary tensors), `GET /metrics` (Prometheus) and
OpenAPI at /docs. Models load and warm up in the background after start-up: live at once, ready when warm.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from http import HTTPStatus
from typing import Any

from fastapi import Depends, FastAPI, Request
from fastapi.openapi.utils import get_openapi
from fastapi.security import APIKeyHeader, HTTPBearer
from fastapi.telemetry import TelemetryConfig
from pydantic.json_schema import models_json_schema
from starlette.responses import Response
from starlette.routing import Match, Route
from starlette.types import Receive, Scope, Send

from neckhead import __version__
from neckhead.inference import schemas
from neckhead.inference.errors import PROBLEM_JSON, install_error_handlers
from neckhead.inference.hotpath import HOT_ROUTES, HotPath, HotRoute
from neckhead.inference.metrics import Metrics
from neckhead.inference.middleware import BodyLimitMiddleware, RequestContextMiddleware
from neckhead.inference.models import ModelManager, OrtOptions
from neckhead.inference.ratelimit import RateLimiter, RateLimitMiddleware
from neckhead.inference.service import InferenceService, freeze_heap, json_response
from neckhead.inference.settings import InferenceSettings
from neckhead.modelcard.registry import Registry

_REF = "#/components/schemas/"
_bearer = HTTPBearer(auto_error=False, description="the admin API key (NECKHEAD_API_KEY)")
_key_header = APIKeyHeader(name="X-API-Key", auto_error=False, description="the admin API key")


def _doc(status: int, schema: str, media: str = "application/json") -> dict[int | str, dict[str, Any]]:
    return {status: {"description": HTTPStatus(status).phrase, "content": {media: {"schema": {"$ref": _REF + schema}}}}}


def _problems(*statuses: int) -> dict[int | str, dict[str, Any]]:
    out: dict[int | str, dict[str, Any]] = {}
    for status in statuses:
        out.update(_doc(status, "Problem", PROBLEM_JSON))
    return out


def _oip_errors(*statuses: int) -> dict[int | str, dict[str, Any]]:
    out: dict[int | str, dict[str, Any]] = {}
    for status in statuses:
        out.update(_doc(status, "OipErrorBody"))
    return out


def _body(schema: dict[str, Any], binary: bool = False) -> dict[str, Any]:
    content: dict[str, Any] = {"application/json": {"schema": schema}}
    if binary:
        content["application/octet-stream"] = {"schema": schemas.BINARY_BODY}
    return {"requestBody": {"required": True, "content": content}}


def _infer_ok() -> dict[int | str, dict[str, Any]]:
    ok = _doc(200, "InferResponse")
    ok[200]["content"]["application/octet-stream"] = {"schema": schemas.BINARY_BODY}
    ok[200]["headers"] = {
        "Inference-Header-Content-Length": {
            "description": "binary outputs: the JSON header's length",
            "schema": {"type": "integer"},
        }
    }
    return ok


def build_manager(settings: InferenceSettings) -> ModelManager:
    return ModelManager(
        Registry(settings.registry_dir),
        OrtOptions(settings.ort_intra_op_threads, settings.ort_inter_op_threads, settings.ort_allow_spinning),
        warmup_iterations=settings.warmup_iterations,
        warmup_batch=max(1, min(settings.max_batch, 256)),
        max_loaded_versions=settings.max_loaded_versions,
    )


class InferenceApp(FastAPI):
    """The FastAPI app, with the hot routes answered in front of its stack when `hot_path` is set (see
    neckhead.inference.hotpath)."""

    hot_path: HotPath | None = None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        hot = self.hot_path
        if hot is not None:
            matched = hot.match(scope)
            if matched is not None:
                await hot(*matched, scope, receive, send)
                return
        await super().__call__(scope, receive, send)


def create_app(
    settings: InferenceSettings,
    manager: ModelManager | None = None,
    *,
    on_fatal: Callable[[BaseException], None] | None = None,
    hot_path: bool = True,
) -> InferenceApp:
    """The ASGI app. `manager` may come loaded already (tests); otherwise the lifespan loads `settings.models` in
    the background (live at once, ready once loaded and warmed up) and calls `on_fatal` if that fails. `hot_path`
    False sends the hot routes through the whole stack too (the tests compare both ways; with OpenTelemetry on
    they always go that way, for their spans)."""
    manager = manager if manager is not None else build_manager(settings)
    metrics = Metrics()
    service = InferenceService(settings, manager, metrics, on_fatal)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        manager.draining = False
        loading = None if manager.ready else asyncio.create_task(service.load_models())
        service.publish_models()
        if loading is None:
            freeze_heap()
        yield
        manager.draining = True
        service.publish_models()
        if loading is not None and not loading.done():
            loading.cancel()

    telemetry: TelemetryConfig | None = (
        None if settings.otel else {"tracing": False, "metrics": False, "logs": False, "operation_spans": False}
    )
    app = InferenceApp(
        title="neckhead inference API",
        version=__version__,
        lifespan=lifespan,
        telemetry=telemetry,
        description=__doc__,
        openapi_url="/openapi.json",
        docs_url="/docs",
        redoc_url=None,
    )
    app.state.service = service
    app.state.metrics = metrics
    install_error_handlers(app)
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_body_bytes)
    limiter = RateLimiter(settings.rate_limit_per_s, settings.rate_limit_burst)
    app.add_middleware(RateLimitMiddleware, limiter=limiter)
    app.add_middleware(RequestContextMiddleware, metrics=metrics, access_log_enabled=settings.access_log)
    if hot_path and not settings.otel:
        app.hot_path = HotPath(service, metrics, limiter, settings.max_body_bytes, settings.access_log)
    _hot_routes(app, service)
    _routes(app, service)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app


ADMIN_FIELDS_DOC = (
    "Where the model and its training data are stored (the dataset's URL, the model's reference "
    "when it is a path) is shown only with the admin key (`Authorization: Bearer KEY` or "
    "`X-API-Key: KEY`); a wrong key is 401."
)


def _admin(service: InferenceService, request: Request) -> bool:
    return service.is_admin(request.headers.get("authorization"), request.headers.get("x-api-key"))


class _HotRoute(Route):
    """A Starlette route that, like FastAPI's, leaves itself in the scope (the metrics label by its template)."""

    def matches(self, scope: Scope) -> tuple[Match, Scope]:
        match, child = super().matches(scope)
        if match is not Match.NONE:
            child["route"] = self
        return match, child


def _hot_routes(app: FastAPI, service: InferenceService) -> None:
    """The per-tick routes as plain Starlette routes first in the router, for the requests the hot path leaves to
    the stack (FastAPI's per-request parameter machinery cost more than ONNX Runtime's own batch-1 run here, and
    these routes parse their bodies by hand anyway). `_HOT_DOCS` documents them in the same OpenAPI."""

    def endpoint(route: HotRoute) -> Callable[[Request], Awaitable[Response]]:
        async def answer(request: Request) -> Response:
            body = await request.body()
            content, raw = await route.handler(service, request.scope, request.path_params, body)
            response = Response(content)
            response.raw_headers = [*raw, *response.raw_headers]
            return response

        return answer

    app.router.routes[:0] = [_HotRoute(r.template, endpoint(r), methods=["POST"]) for r in HOT_ROUTES]


def _path_param(name: str, description: str) -> dict[str, Any]:
    return {"name": name, "in": "path", "required": True, "schema": {"type": "string"}, "description": description}


def _hot_docs() -> dict[str, dict[str, Any]]:
    infer = {
        "tags": ["oip"],
        "requestBody": _body(schemas.INFER_REQUEST, binary=True)["requestBody"],
        "responses": {str(k): v for k, v in {**_infer_ok(), **_oip_errors(400, 404, 413, 415, 422, 503)}.items()},
    }
    name = _path_param("name", "a served model")
    return {
        "/v2/models/{name}/infer": {
            "post": {
                **infer,
                "summary": "OIP v2 inference (JSON or binary tensors)",
                "operationId": "oip_infer",
                "parameters": [name],
            }
        },
        "/v2/models/{name}/versions/{version}/infer": {
            "post": {
                **infer,
                "summary": "OIP v2 inference, one version",
                "operationId": "oip_infer_version",
                "parameters": [name, _path_param("version", "a loaded version")],
            }
        },
        "/v1/activations": {
            "post": {
                "tags": ["v1"],
                "summary": "Muscle activations for one state or a batch",
                "operationId": "activations",
                "parameters": [
                    {
                        "name": "muscles",
                        "in": "query",
                        "required": False,
                        "schema": {"type": "boolean", "default": False},
                        "description": "also return the muscle name of each activation",
                    }
                ],
                "requestBody": _body(schemas.ACTIVATIONS_REQUEST)["requestBody"],
                "responses": {
                    str(k): v
                    for k, v in {**_doc(200, "ActivationsResponse"), **_problems(400, 404, 413, 422, 503)}.items()
                },
            }
        },
    }


def _routes(app: FastAPI, service: InferenceService) -> None:
    _oip_routes(app, service)
    _v1_routes(app, service)
    _metrics_route(app, service)


def _oip_routes(app: FastAPI, service: InferenceService) -> None:
    """OIP v2: server and model metadata, health (inference itself is a hot route)."""

    @app.get("/v2", tags=["oip"], summary="Server metadata", responses=_doc(200, "ServerMetadata"), response_model=None)
    async def server_metadata() -> Response:
        return json_response(service.server_metadata())

    @app.get(
        "/v2/health/live",
        tags=["oip"],
        summary="Liveness: the process serves HTTP",
        responses=_doc(200, "Live"),
        response_model=None,
    )
    async def live() -> Response:
        return json_response({"live": True})

    @app.get(
        "/v2/health/ready",
        tags=["oip"],
        summary="Readiness: every model loaded and warmed up",
        responses={**_doc(200, "Ready"), **_oip_errors(503)},
        response_model=None,
    )
    async def ready() -> Response:
        reason = service.not_ready_reason()
        if reason is None:
            return json_response({"ready": True})
        return json_response({"error": f"not ready: {reason}"}, 503)

    @app.get(
        "/v2/models/{name}",
        tags=["oip"],
        summary="Model metadata (from the ONNX Runtime session)",
        responses={**_doc(200, "ModelMetadata"), **_oip_errors(404, 503)},
        response_model=None,
    )
    async def model_metadata(name: str) -> Response:
        return json_response(service.model_metadata(name, None))

    @app.get(
        "/v2/models/{name}/versions/{version}",
        tags=["oip"],
        summary="Model metadata, one version",
        responses={**_doc(200, "ModelMetadata"), **_oip_errors(404, 503)},
        response_model=None,
    )
    async def model_version_metadata(name: str, version: str) -> Response:
        return json_response(service.model_metadata(name, version))

    @app.get(
        "/v2/models/{name}/ready",
        tags=["oip"],
        summary="Model readiness",
        responses={**_doc(200, "ModelReady"), **_oip_errors(404, 503)},
        response_model=None,
    )
    async def model_ready(name: str) -> Response:
        model = service.model(name)
        return json_response({"name": model.name, "version": model.oip_version, "ready": True})

    @app.get(
        "/v2/models/{name}/versions/{version}/ready",
        tags=["oip"],
        summary="Model readiness, one version",
        responses={**_doc(200, "ModelReady"), **_oip_errors(404, 503)},
        response_model=None,
    )
    async def model_version_ready(name: str, version: str) -> Response:
        model = service.model(name, version)
        return json_response({"name": model.name, "version": model.oip_version, "ready": True})


def _v1_routes(app: FastAPI, service: InferenceService) -> None:
    """v1: the served models and promotion (admin)."""

    @app.get(
        "/v1/models",
        tags=["v1"],
        summary="Served models: cards, columns (muscle order), versions",
        description=ADMIN_FIELDS_DOC,
        responses={**_doc(200, "ModelsResponse"), **_problems(401)},
        response_model=None,
    )
    async def list_models(request: Request) -> Response:
        return json_response(service.models_info(admin=_admin(service, request)))

    @app.get(
        "/v1/models/{name}",
        tags=["v1"],
        summary="One served model",
        description=ADMIN_FIELDS_DOC,
        responses={**_doc(200, "ModelInfo"), **_problems(401, 404, 503)},
        response_model=None,
    )
    async def get_model(name: str, request: Request) -> Response:
        return json_response(service.model_info(name, admin=_admin(service, request)))

    @app.post(
        "/v1/models/{name}/promote",
        tags=["admin"],
        summary="Serve another registry version (hot swap)",
        responses={**_doc(200, "PromoteResponse"), **_problems(400, 401, 403, 404, 409, 413, 422, 503)},
        response_model=None,
        dependencies=[Depends(_bearer), Depends(_key_header)],
        openapi_extra={
            "requestBody": {
                "required": False,
                "content": {"application/json": {"schema": {"$ref": _REF + "PromoteRequest"}}},
            }
        },
    )
    async def promote(name: str, request: Request) -> Response:
        service.check_admin(request.headers.get("authorization"), request.headers.get("x-api-key"))
        version = service.promote_version(await request.body())
        return json_response(await service.promote(name, version))


def _metrics_route(app: FastAPI, service: InferenceService) -> None:
    @app.get(
        "/metrics",
        tags=["ops"],
        summary="Prometheus metrics",
        response_model=None,
        responses={200: {"description": "OK", "content": {"text/plain": {"schema": {"type": "string"}}}}},
    )
    async def prometheus() -> Response:
        return Response(service.metrics.render(), media_type=service.metrics.content_type)


def _openapi(app: FastAPI) -> dict[str, Any]:
    if app.openapi_schema is not None:
        return app.openapi_schema
    spec = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
    spec["paths"] = {**_hot_docs(), **spec.get("paths", {})}
    _, defs = models_json_schema([(m, "serialization") for m in schemas.DOC_MODELS], ref_template=_REF + "{model}")
    components = spec.setdefault("components", {}).setdefault("schemas", {})
    components.update(defs.get("$defs", {}))
    for path, operations in spec.get("paths", {}).items():
        for operation in operations.values():
            responses = operation.get("responses", {})
            auto = responses.get("422", {}).get("content", {}).get("application/json", {}).get("schema", {})
            if auto.get("$ref", "").endswith("/HTTPValidationError"):
                if path.startswith("/v2"):
                    del responses["422"]
                else:
                    responses["422"] = _problems(422)[422]
    for unused in ("HTTPValidationError", "ValidationError"):
        components.pop(unused, None)
    app.openapi_schema = spec
    return spec
