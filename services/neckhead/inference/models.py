"""Serving models: ONNX Runtime sessions loaded from the registry, verified, warmed up and hot-swapped.

Framework-free (no FastAPI): `ModelManager` resolves references in the registry (a local directory or an
object store such as s3://, see neckhead.modelcard.registry) or paths, reads each ONNX file once (ONNX Runtime
opens the bytes: nothing is downloaded to disk), checks the bytes it loads against the model card's sha256, checks
the session's interface against the card (one FP32 input and output, dynamic batch, the card's widths), warms it
up, and serves several models side by side. A promotion loads and warms the new version first and then swaps one
reference: a request takes the model once and finishes on it, so in-flight requests complete on the old session
while new ones get the new version, and no request ever sees a half-loaded model.
"""

from __future__ import annotations

import hashlib
import logging
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

from neckhead.errors import NeckheadError
from neckhead.inference.fields import FieldError, InputPlan, plan_inputs
from neckhead.modelcard.card import ModelCard, TensorSpec, utc_now
from neckhead.modelcard.registry import ModelVersion, Registry, RegistryError

log = logging.getLogger("neckhead.inference.models")

PLATFORM = "onnx_onnxv1"
ORT_TO_OIP = {
    "tensor(float)": "FP32",
    "tensor(double)": "FP64",
    "tensor(float16)": "FP16",
    "tensor(int64)": "INT64",
    "tensor(int32)": "INT32",
    "tensor(int8)": "INT8",
    "tensor(uint8)": "UINT8",
    "tensor(bool)": "BOOL",
    "tensor(string)": "BYTES",
    "tensor(bfloat16)": "BF16",
}


class ModelLoadError(NeckheadError, RuntimeError):
    """A model that cannot be served: unknown reference, files that disagree with the card, a bad interface, or a
    failed warm-up."""


class UnknownModelError(NeckheadError, LookupError):
    """No such model or version is served (404)."""


@dataclass(frozen=True)
class OrtOptions:
    intra_op_threads: int = 1
    inter_op_threads: int = 1
    allow_spinning: bool = False

    def session_options(self) -> ort.SessionOptions:
        options = ort.SessionOptions()
        options.intra_op_num_threads = self.intra_op_threads
        options.inter_op_num_threads = self.inter_op_threads
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.log_severity_level = 3
        spin = "1" if self.allow_spinning else "0"
        options.add_session_config_entry("session.intra_op.allow_spinning", spin)
        options.add_session_config_entry("session.inter_op.allow_spinning", spin)
        return options


def _features(spec: TensorSpec) -> int:
    """The feature count of a card's (None, n) tensor (the schema makes every dimension after the batch an int)."""
    return int(spec["shape"][-1] or 0)


def _oip_shape(shape: Sequence[Any]) -> list[int]:
    return [d if isinstance(d, int) and d >= 0 else -1 for d in shape]


@dataclass(eq=False)
class LoadedModel:
    """One model version in an ONNX Runtime session, ready to run."""

    name: str
    version: int | None
    ref: str
    card: ModelCard = field(repr=False)
    session: ort.InferenceSession = field(repr=False)
    sha256: str
    onnx_path: Path
    loaded_utc: str
    warmup_s: float = 0.0

    def __post_init__(self) -> None:
        (inp,), (out,) = self.session.get_inputs(), self.session.get_outputs()
        self.input_name, self.output_name = str(inp.name), str(out.name)
        self.n_in, self.n_out = _features(self.card["inputs"][0]), _features(self.card["outputs"][0])
        self.input_columns: tuple[str, ...] = tuple(self.card["inputs"][0]["columns"])
        self.output_columns: tuple[str, ...] = tuple(self.card["outputs"][0]["columns"])
        self.oip_inputs = [
            {"name": inp.name, "datatype": ORT_TO_OIP.get(inp.type, inp.type), "shape": _oip_shape(inp.shape)}
        ]
        self.oip_outputs = [
            {"name": out.name, "datatype": ORT_TO_OIP.get(out.type, out.type), "shape": _oip_shape(out.shape)}
        ]
        try:
            self.plan: InputPlan | None = plan_inputs(self.input_columns, self.output_columns)
            self.plan_error = ""
        except FieldError as exc:
            self.plan, self.plan_error = None, str(exc)
        self._run = self.session.run
        self._outputs = [self.output_name]

    @property
    def arch(self) -> str:
        return self.card["arch"]

    @property
    def oip_version(self) -> str:
        """The OIP version string: the registry version, "0" for a model loaded from a path."""
        return "0" if self.version is None else str(self.version)

    @property
    def label(self) -> str:
        return f"{self.name!r}" + (f" v{self.version}" if self.version is not None else "")

    def run(self, x: np.ndarray) -> np.ndarray:
        """(B, n_in) float32 -> (B, n_out) float32 (ONNX Runtime releases the GIL while it computes)."""
        out: np.ndarray = self._run(self._outputs, {self.input_name: x})[0]
        return out

    def info(self) -> dict[str, Any]:
        """What `GET /v1/models` says about this version."""
        card = self.card
        return {
            "name": self.name,
            "version": self.version,
            "ref": self.ref,
            "arch": self.arch,
            "preset": card["preset"],
            "anatomy_hash": card["anatomy_hash"],
            "dataset": card["dataset"],
            "platform": PLATFORM,
            "sha256": self.sha256,
            "created_utc": card["created_utc"],
            "loaded_utc": self.loaded_utc,
            "warmup_s": round(self.warmup_s, 4),
            "input_name": self.input_name,
            "output_name": self.output_name,
            "input_units": card["inputs"][0]["units"],
            "output_units": card["outputs"][0]["units"],
            "input_columns": list(self.input_columns),
            "output_columns": list(self.output_columns),
            "v1_fields": self.plan.to_dict() if self.plan is not None else None,
            "v1_unavailable": self.plan_error or None,
            "metrics": card["metrics"],
        }


@dataclass(frozen=True)
class _Slot:
    """One served name: the version answering unversioned requests, and every version loaded (newest last)."""

    serving: LoadedModel
    loaded: dict[int | None, LoadedModel]


class ModelManager:
    """Models served side by side, by name; thread-safe promotion with an atomic swap."""

    def __init__(
        self,
        registry: Registry,
        ort_options: OrtOptions | None = None,
        *,
        warmup_iterations: int = 10,
        warmup_batch: int = 64,
        max_loaded_versions: int = 2,
    ) -> None:
        self.registry = registry
        self.ort_options = ort_options or OrtOptions()
        self.warmup_iterations = warmup_iterations
        self.warmup_batch = max(1, warmup_batch)
        self.max_loaded_versions = max_loaded_versions
        self._slots: dict[str, _Slot] = {}
        self._order: list[str] = []
        self._promote_lock = threading.Lock()
        self.ready = False
        self.draining = False
        self.load_error: str | None = None
        self.swaps = 0
        self._listing: tuple[float, dict[str, list[int]]] = (-float("inf"), {})

    # ---- loading -------------------------------------------------------------------------------------------
    def resolve(self, ref: str) -> ModelVersion:
        """A reference as the server reads it: a bare registry name is its promoted version, else the newest."""
        try:
            return self.registry.resolve(ref, promoted=True)
        except RegistryError as exc:
            raise ModelLoadError(f"cannot serve {ref!r}: {exc}") from exc

    def check_registry(self) -> None:
        """The registry's store is usable (on S3: the bucket exists and the credentials may use it); one
        ModelLoadError before any model is read otherwise."""
        try:
            self.registry.check()
        except RegistryError as exc:
            raise ModelLoadError(f"cannot serve from the registry: {exc}") from exc

    def registry_listing(self, max_age_s: float = 2.0) -> dict[str, list[int]]:
        """The registry's names and versions, cached for `max_age_s` (on an object store a listing is a request);
        empty when the registry cannot be listed now (the served models do not depend on it)."""
        t, listing = self._listing
        now = time.monotonic()
        if now - t > max_age_s:
            try:
                listing = self.registry.list()
            except (RegistryError, OSError) as exc:
                log.warning("cannot list the registry", extra={"registry": self.registry.url, "error": str(exc)})
                listing = {}
            self._listing = (now, listing)
        return listing

    def resolve_all(self, refs: Sequence[str]) -> list[tuple[str, ModelVersion]]:
        """Every reference resolved (cards valid, files hashed), names unique; ModelLoadError otherwise."""
        self.check_registry()
        resolved = [(ref, self.resolve(ref)) for ref in refs]
        names = [mv.name for _, mv in resolved]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ModelLoadError(
                f"model name{'s' if len(twice) > 1 else ''} {', '.join(twice)} given twice: serve "
                "each name once (a promotion switches its version)"
            )
        return resolved

    def load(self, mv: ModelVersion, ref: str) -> LoadedModel:
        """Read, verify, open, check and warm up one model version."""
        t0 = time.perf_counter()
        try:
            data = mv.read_onnx()
        except OSError as exc:
            raise ModelLoadError(f"cannot read {mv.onnx_url}: {exc}") from exc
        digest = hashlib.sha256(data).hexdigest()
        expected = mv.card["onnx"]["sha256"]
        if digest != expected:
            raise ModelLoadError(
                f"{mv.onnx_url}: sha256 {digest} does not match its model card's {expected}; refusing to serve it"
            )
        try:
            session = ort.InferenceSession(data, self.ort_options.session_options(), providers=["CPUExecutionProvider"])
        except Exception as exc:  # ONNX Runtime raises its own exception types
            raise ModelLoadError(f"ONNX Runtime cannot load {mv.onnx_url}: {exc}") from exc
        _check_interface(session, mv)
        model = LoadedModel(mv.name, mv.version, ref, mv.card, session, digest, mv.onnx_path, utc_now())
        self._warm_up(model)
        model.warmup_s = time.perf_counter() - t0
        log.info(
            "loaded model",
            extra={"model": mv.name, "version": mv.version, "sha256": digest, "seconds": round(model.warmup_s, 3)},
        )
        return model

    def _warm_up(self, model: LoadedModel) -> None:
        rng = np.random.default_rng(0)
        for batch in (1, self.warmup_batch):
            x = rng.uniform(-0.5, 0.5, size=(batch, model.n_in)).astype(np.float32)
            for _ in range(self.warmup_iterations):
                try:
                    y = model.run(x)
                except Exception as exc:  # ONNX Runtime raises its own exception types
                    raise ModelLoadError(f"warm-up of {model.label} failed: {exc}") from exc
                if y.shape != (batch, model.n_out) or y.dtype != np.float32 or not np.isfinite(y).all():
                    raise ModelLoadError(
                        f"warm-up of {model.label}: batch {batch} gave {y.dtype} {y.shape} "
                        f"(finite: {bool(np.isfinite(y).all())}), expected finite float32 "
                        f"({batch}, {model.n_out})"
                    )

    def load_all(self, refs: Sequence[str]) -> None:
        """Resolve, load and install every model; then the manager is ready."""
        try:
            for ref, mv in self.resolve_all(refs):
                self.install(self.load(mv, ref))
        except ModelLoadError as exc:
            self.load_error = str(exc)
            raise
        self.ready = True

    def install(self, model: LoadedModel) -> LoadedModel | None:
        """Serve `model` under its name (one reference swap); the previously served version, if any."""
        old = self._slots.get(model.name)
        loaded = dict(old.loaded) if old is not None else {}
        loaded.pop(model.version, None)
        loaded[model.version] = model
        while len(loaded) > self.max_loaded_versions:
            loaded.pop(next(iter(loaded)))
        self._slots[model.name] = _Slot(model, loaded)
        if model.name not in self._order:
            self._order.append(model.name)
        return old.serving if old is not None else None

    # ---- serving -------------------------------------------------------------------------------------------
    @property
    def names(self) -> list[str]:
        return list(self._order)

    @property
    def default_name(self) -> str | None:
        return self._order[0] if self._order else None

    def get(self, name: str | None = None, version: int | str | None = None) -> LoadedModel:
        """The model to run: `name` (default: the first served) at `version` (default: the one served)."""
        if name is None:
            name = self.default_name
            if name is None:
                raise UnknownModelError("no model is loaded yet")
        slot = self._slots.get(name)
        if slot is None:
            served = ", ".join(self._order) or "none yet"
            raise UnknownModelError(f"no model named {name!r} is served (served: {served})")
        if version is None or version == "":
            return slot.serving
        key = _version_key(version)
        model = None if key is False else slot.loaded.get(key)
        if model is None:
            loaded = ", ".join(m.oip_version for m in slot.loaded.values())
            raise UnknownModelError(
                f"model {name!r} has no loaded version {version!r} (loaded: {loaded}; serving "
                f"{slot.serving.oip_version})"
            )
        return model

    def loaded_versions(self, name: str) -> list[LoadedModel]:
        self.get(name)
        return list(self._slots[name].loaded.values())

    def serving(self) -> list[LoadedModel]:
        return [self._slots[n].serving for n in self._order]

    # ---- promotion -----------------------------------------------------------------------------------------
    def promote(self, name: str, version: int | None = None) -> tuple[LoadedModel, LoadedModel | None]:
        """Load `version` of `name` (default: its newest), verify and warm it, persist the promotion in the
        registry, then swap it in. Returns (new, previous). Blocking: call it from a worker thread."""
        with self._promote_lock:
            current = self.get(name)
            if current.version is None:
                raise ModelLoadError(
                    f"model {name!r} was loaded from a path ({current.onnx_path}), not from the "
                    "registry: it has no versions to promote"
                )
            try:
                known = self.registry.list().get(name, [])
            except RegistryError as exc:  # the store refused the listing
                raise ModelLoadError(str(exc)) from exc
            if not known or (version is not None and version not in known):
                listing = ", ".join(f"v{n}" for n in known) or "none"
                raise UnknownModelError(
                    f"model {name!r} has no {'v' + str(version) if version else 'version'} in the "
                    f"registry at {self.registry.url} (versions: {listing})"
                )
            try:
                mv = self.registry.latest(name) if version is None else self.registry.version(name, version)
            except RegistryError as exc:  # the version exists but its files do not agree with its card
                raise ModelLoadError(str(exc)) from exc
            model = self._slots[name].loaded.get(mv.version)
            if model is None or model.sha256 != mv.card["onnx"]["sha256"]:
                model = self.load(mv, mv.ref)
            assert mv.version is not None  # a registry version always has a number
            try:
                self.registry.promote(name, mv.version)
            except (RegistryError, OSError) as exc:
                raise ModelLoadError(
                    f"cannot record the promotion of {name!r} v{mv.version} in the registry at "
                    f"{self.registry.url}: {exc}"
                ) from exc
            previous = self.install(model)
            self._listing = (-float("inf"), {})  # the next listing shows the promotion
            self.swaps += 1
            log.info(
                "promoted model",
                extra={
                    "model": name,
                    "version": mv.version,
                    "previous_version": previous.version if previous else None,
                },
            )
            return model, previous


def _version_key(version: int | str) -> int | bool | None:
    """A version as a slot key: int for "3"/3, None for "0" (a model loaded from a path), False if malformed."""
    if isinstance(version, int) and not isinstance(version, bool):
        return version if version > 0 else None if version == 0 else False
    text = str(version)
    if text.isdigit() and text.isascii() and len(text) < 10:
        number = int(text)
        return number if number > 0 else None
    return False


def _check_interface(session: ort.InferenceSession, mv: ModelVersion) -> None:
    """The session must be what the card says: one float32 (batch, n) input and output with the card's names."""
    ins, outs = session.get_inputs(), session.get_outputs()
    where = mv.onnx_url
    if len(ins) != 1 or len(outs) != 1:
        raise ModelLoadError(
            f"{where}: the graph has {len(ins)} inputs and {len(outs)} outputs; the server runs "
            "models with one input and one output"
        )
    for side, arg, spec in (("input", ins[0], mv.card["inputs"][0]), ("output", outs[0], mv.card["outputs"][0])):
        if arg.name != spec["name"]:
            raise ModelLoadError(f"{where}: the graph's {side} is {arg.name!r}, the card says {spec['name']!r}")
        if arg.type != "tensor(float)":
            raise ModelLoadError(f"{where}: the graph's {side} {arg.name!r} is {arg.type}, the card says float32")
        shape = list(arg.shape)
        if len(shape) != 2 or isinstance(shape[0], int) or shape[1] != spec["shape"][-1]:
            raise ModelLoadError(
                f"{where}: the graph's {side} {arg.name!r} has shape {shape}; the card says "
                f"[batch, {spec['shape'][-1]}] with a dynamic batch"
            )


__all__ = [
    "PLATFORM",
    "LoadedModel",
    "ModelLoadError",
    "ModelManager",
    "OrtOptions",
    "RegistryError",
    "UnknownModelError",
]
