"""What the routes do, as plain functions over the model manager: parse, check, run, answer.

The hot paths (`activations`, `infer`) parse the raw body with orjson and check it by hand (no per-request
pydantic model: it costs more than the network's own run at batch 1); every refusal is an `ApiError` whose
message names the field and the problem.
"""

from __future__ import annotations

import asyncio
import gc
import hmac
import logging
import time
from collections.abc import Callable
from typing import Any

import anyio
import numpy as np
import orjson
from pydantic import ValidationError
from starlette.responses import Response

from neckhead import __version__
from neckhead.inference import oip
from neckhead.inference.errors import ApiError
from neckhead.inference.fields import BatchTooLargeError, FieldError, assemble
from neckhead.inference.metrics import Metrics
from neckhead.inference.models import LoadedModel, ModelLoadError, ModelManager, UnknownModelError
from neckhead.inference.schemas import PromoteRequest
from neckhead.inference.settings import InferenceSettings

log = logging.getLogger("neckhead.inference")
_NUMPY = orjson.OPT_SERIALIZE_NUMPY
SERVER_NAME = "neckhead"
EXTENSIONS = ["binary_tensor_data"]


def freeze_heap() -> None:
    """Move everything alive after start-up (frameworks, sessions, cards) out of the garbage collector's sight, so
    its collections during requests scan only what requests allocate: shorter pauses in the latency tail."""
    gc.collect()
    gc.freeze()


def json_response(obj: Any, status: int = 200) -> Response:
    return Response(orjson.dumps(obj, option=_NUMPY), status_code=status, media_type="application/json")


class InferenceService:
    def __init__(
        self,
        settings: InferenceSettings,
        manager: ModelManager,
        metrics: Metrics,
        on_fatal: Callable[[BaseException], None] | None = None,
    ) -> None:
        self.settings, self.manager, self.metrics, self.on_fatal = settings, manager, metrics, on_fatal
        self.max_batch, self.inline_max_batch = settings.max_batch, settings.inline_max_batch
        self.limiter = anyio.CapacityLimiter(settings.large_batch_workers)
        self._promote_lock = asyncio.Lock()
        if manager.ready:
            self.publish_models()

    # ---- lifecycle -----------------------------------------------------------------------------------------
    async def load_models(self) -> None:
        """Load and warm every configured model in a worker thread; then ready. A failure is fatal."""
        try:
            await anyio.to_thread.run_sync(self.manager.load_all, list(self.settings.models))
        except Exception as exc:
            log.error("model loading failed; the server cannot become ready", extra={"error": str(exc)})
            self.manager.load_error = str(exc)
            if self.on_fatal is not None:
                self.on_fatal(exc)
            return
        self.publish_models()
        freeze_heap()
        log.info("ready", extra={"models": [f"{m.name}@{m.oip_version}" for m in self.manager.serving()]})

    def publish_models(self) -> None:
        manager = self.manager
        loaded = [(m.name, m.version, m.arch, m.sha256) for n in manager.names for m in manager.loaded_versions(n)]
        self.metrics.set_models(loaded, {m.name: m.version for m in manager.serving()})
        self.metrics.ready.set(1 if manager.ready and not manager.draining else 0)

    def not_ready_reason(self) -> str | None:
        if self.manager.draining:
            return "shutting down"
        if self.manager.load_error:
            return f"model loading failed: {self.manager.load_error}"
        if not self.manager.ready:
            return "loading and warming up models"
        return None

    def _require_loaded(self) -> None:
        """Inference needs the models loaded (while draining, requests already on a connection still run)."""
        if not self.manager.ready:
            raise ApiError(503, f"not ready: {self.not_ready_reason()}", headers={"Retry-After": "1"})

    def model(self, name: str | None, version: int | str | None = None) -> LoadedModel:
        self._require_loaded()
        try:
            return self.manager.get(name, version)
        except UnknownModelError as exc:
            raise ApiError(404, str(exc)) from exc

    async def run(self, model: LoadedModel, x: np.ndarray) -> np.ndarray:
        rows = x.shape[0]
        start = time.perf_counter()
        if rows <= self.inline_max_batch:
            y = model.run(x)
        else:
            y = await anyio.to_thread.run_sync(model.run, x, limiter=self.limiter)
        self.metrics.observe_inference(model.name, rows, time.perf_counter() - start)
        if not np.isfinite(y).all():
            raise ApiError(
                422,
                f"model {model.label} gives non-finite activations for these inputs (values far "
                "outside what it was trained on?)",
            )
        return y

    # ---- /v1 -----------------------------------------------------------------------------------------------
    async def activations(self, body: bytes, muscles: bool) -> bytes:
        """A `/v1/activations` body -> the JSON answer's bytes (ApiError for everything refused)."""
        try:
            request = orjson.loads(body)
        except orjson.JSONDecodeError as exc:
            raise ApiError(400, f"malformed JSON: {exc}" + _nan_hint(body)) from exc
        if not isinstance(request, dict):
            raise ApiError(400, "the body must be a JSON object with the model's input fields")
        name, version = request.get("model"), request.get("version")
        if name is not None and not isinstance(name, str):
            raise ApiError(422, "model must be a string (a served model name)")
        if version is not None and (not isinstance(version, int) or isinstance(version, bool) or version < 1):
            raise ApiError(422, "version must be an integer >= 1")
        model = self.model(name, version)
        if model.plan is None:
            raise ApiError(422, f"model {model.label} has no /v1 fields: {model.plan_error}")
        try:
            x, batched = assemble(model.plan, request, model.label, self.max_batch)
        except BatchTooLargeError as exc:
            raise ApiError(413, str(exc)) from exc
        except FieldError as exc:
            raise ApiError(422, str(exc), extra={"fields": model.plan.to_dict()}) from exc
        y = await self.run(model, x)
        out: dict[str, Any] = {"model": model.name, "version": model.version, "activations": y if batched else y[0]}
        if muscles:
            out["muscles"] = model.output_columns
        return orjson.dumps(out, option=_NUMPY)

    def models_info(self, admin: bool = False) -> dict[str, Any]:
        registry = self.manager.registry_listing()
        return {
            "default": self.manager.default_name,
            "ready": self.not_ready_reason() is None,
            "models": [self._info(m, registry, admin) for m in self.manager.serving()],
        }

    def model_info(self, name: str, admin: bool = False) -> dict[str, Any]:
        model = self.model(name)
        registry = self.manager.registry_listing()
        return self._info(model, registry, admin)

    def _info(self, model: LoadedModel, registry: dict[str, list[int]], admin: bool) -> dict[str, Any]:
        loaded = self.manager.loaded_versions(model.name)
        info = {
            **model.info(),
            "loaded_versions": [m.version for m in loaded],
            "registry_versions": registry.get(model.name, []) if model.version is not None else [],
        }
        return info if admin else public_info(info)

    def is_admin(self, authorization: str | None, api_key: str | None) -> bool:
        """True with the right admin key, False with none (or with admin routes disabled: nothing to check it
        against); a wrong key is 401, as on the admin routes."""
        if (authorization is None and api_key is None) or not self.settings.admin_enabled:
            return False
        self.check_admin(authorization, api_key)
        return True

    def check_admin(self, authorization: str | None, api_key: str | None) -> None:
        """The admin key, as `Authorization: Bearer KEY` or `X-API-Key: KEY`; every credential sent must be right."""
        key = self.settings.api_key
        if key is None or not self.settings.admin_enabled:
            raise ApiError(403, "the admin routes are disabled: no NECKHEAD_API_KEY is set")
        challenge = {"WWW-Authenticate": "Bearer"}
        if authorization is None and api_key is None:
            raise ApiError(
                401,
                "this route needs the admin API key: send 'Authorization: Bearer KEY' or 'X-API-Key: KEY'",
                headers=challenge,
            )
        expected = key.get_secret_value().encode()
        presented = []
        if authorization is not None:
            scheme, _, token = authorization.partition(" ")
            presented.append(token.strip().encode() if scheme.lower() == "bearer" else b"")
        if api_key is not None:
            presented.append(api_key.encode())
        valid = [hmac.compare_digest(value, expected) for value in presented]  # constant time, each one
        if not all(valid):
            raise ApiError(401, "invalid API key", headers=challenge)

    @staticmethod
    def promote_version(body: bytes) -> int | None:
        """The version a promote body asks for (None: the newest), whatever its Content-Type (curl -d sends form)."""
        if not body.strip():
            return None
        try:
            request = PromoteRequest.model_validate_json(body)
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(str(p) for p in first.get("loc", ())) or "body"
            status = 400 if first.get("type") == "json_invalid" else 422
            raise ApiError(status, f"{where}: {first.get('msg', 'invalid')}") from exc
        return request.version

    async def promote(self, name: str, version: int | None) -> dict[str, Any]:
        self._require_loaded()
        async with self._promote_lock:
            try:
                new, previous = await anyio.to_thread.run_sync(self.manager.promote, name, version)
            except UnknownModelError as exc:
                raise ApiError(404, str(exc)) from exc
            except ModelLoadError as exc:
                raise ApiError(409, str(exc)) from exc
        self.metrics.swaps.labels(name).inc()
        self.publish_models()
        return {
            "model": new.name,
            "version": new.version,
            "previous_version": previous.version if previous else None,
            "sha256": new.sha256,
            "loaded_utc": new.loaded_utc,
        }

    # ---- /v2 (Open Inference Protocol) ---------------------------------------------------------------------
    def server_metadata(self) -> dict[str, Any]:
        return {"name": SERVER_NAME, "version": __version__, "extensions": EXTENSIONS}

    def model_metadata(self, name: str, version: str | None) -> dict[str, Any]:
        model = self.model(name, version)
        return oip.model_metadata(self.manager.loaded_versions(name), model)

    async def infer(
        self, name: str, version: str | None, body: bytes, header_length: str | None, content_encoding: str | None
    ) -> tuple[bytes, dict[str, str]]:
        """An OIP inference body -> the answer's bytes and headers (its content-type among them)."""
        model = self.model(name, version)
        try:
            body = oip.decode_body(body, content_encoding, self.settings.max_body_bytes)
            request = oip.parse_infer(body, header_length, model, self.max_batch)
        except oip.OipError as exc:
            raise ApiError(exc.status, str(exc)) from exc
        y = await self.run(model, request.x)
        return oip.encode_infer(model, request, y)


ADMIN_ONLY_FIELDS = ("ref",)
"""`GET /v1/models` fields that reveal storage, shown only with the admin key: the reference the model was loaded
by (a registry path or a model directory) and, inside `dataset`, its URL (ADMIN_ONLY_DATASET_FIELDS)."""
ADMIN_ONLY_DATASET_FIELDS = ("url",)


def public_info(info: dict[str, Any]) -> dict[str, Any]:
    """A model's info without what reveals where the model and its training data are stored."""
    out = {k: v for k, v in info.items() if k not in ADMIN_ONLY_FIELDS}
    if isinstance(out.get("dataset"), dict):
        out["dataset"] = {k: v for k, v in out["dataset"].items() if k not in ADMIN_ONLY_DATASET_FIELDS}
    return out


def _nan_hint(body: bytes) -> str:
    return " (JSON has no NaN or Infinity: send finite numbers)" if b"NaN" in body or b"Infinity" in body else ""
