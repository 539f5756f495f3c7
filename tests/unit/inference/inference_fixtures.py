"""Real models for the inference tests: a tiny dataset through the data core, networks trained and exported by the
trainer (seconds each), registered in a model registry. Shared by tests/unit/inference and
tests/integration/inference (built once per test session, under pytest's base temp directory)."""

from __future__ import annotations

import asyncio
import itertools
import shutil
from collections.abc import Awaitable, Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

from neckhead.bench.server_process import ServerProcess, ServerStartError
from neckhead.bench.server_process import free_port as free_port  # the one shared helper, re-exported for the tests

SEEDS = {"v1": 0, "v2": 1}
DEEP, SHALLOW, STATE = "sda-tiny", "shallow-tiny", "state-tiny"
API_KEY = "k" * 24


@dataclass(frozen=True)
class ModelSet:
    registry: Path
    """sda-tiny v1 + v2 (other seeds: other answers), shallow-tiny v1, state-tiny v1."""
    runs: dict[str, Path]
    """"sda-v1", "sda-v2", "shallow-v1", "state-v1" -> the run directory (model.onnx + model.json)."""


def make_tiny_data(root: Path) -> Path:
    """The tiny grid solved serially (the benches' helper, neckhead.bench.tiny_model)."""
    from neckhead.bench.tiny_model import tiny_dataset

    return tiny_dataset(root)


def _train(data: Path, out: Path, arch: str, seed: int) -> Path:
    from neckhead.bench.tiny_model import SMOKE_TRAINING, train_tiny

    hidden = (32, 32) if arch == "shallow" else (64, 64)
    return train_tiny(data, out, arch, recipe=SMOKE_TRAINING, hidden=hidden, seed=seed)


def build_models(base: Path, data: Path | None = None) -> ModelSet:
    """Train and register the test models under `base` once (reused when `base` already holds them)."""
    from neckhead.modelcard.registry import Registry

    registry, runs_dir, done = base / "registry", base / "runs", base / "complete"
    runs = {
        "sda-v1": runs_dir / "sda-v1",
        "sda-v2": runs_dir / "sda-v2",
        "shallow-v1": runs_dir / "shallow-v1",
        "state-v1": runs_dir / "state-v1",
    }
    if done.is_file():
        return ModelSet(registry, runs)
    shutil.rmtree(base, ignore_errors=True)
    base.mkdir(parents=True)
    data = data if data is not None else make_tiny_data(base / "data")
    for key, arch, seed in (
        ("sda-v1", "sda", 0),
        ("sda-v2", "sda", 1),
        ("shallow-v1", "shallow", 0),
        ("state-v1", "state", 0),
    ):
        _train(data, runs[key], arch, seed)
    reg = Registry(registry)
    reg.register(runs["sda-v1"], DEEP)
    reg.register(runs["sda-v2"], DEEP)
    reg.register(runs["shallow-v1"], SHALLOW)
    reg.register(runs["state-v1"], STATE)
    done.write_text("ok\n")
    return ModelSet(registry, runs)


def make_slow_model(directory: Path, like: Path, hidden: int = 2048, layers: int = 2) -> Path:
    """A valid model (ONNX + card, the columns of the model at `like`) that takes a while per batch: 74 -> hidden
    -> ... -> 72 with sigmoids, for tests that need requests to stay in flight."""
    import hashlib

    from onnx import TensorProto, helper, numpy_helper

    from neckhead.modelcard.card import build_card, read_card, write_card

    card = read_card(like / "model.json")
    n_in, n_out = card["inputs"][0]["shape"][-1], card["outputs"][0]["shape"][-1]
    assert n_in is not None and n_out is not None  # only the batch dimension is None
    rng = np.random.default_rng(0)
    sizes = [n_in] + [hidden] * layers + [n_out]
    nodes, inits, prev = [], [], "input"
    for k, (a, b) in enumerate(itertools.pairwise(sizes)):
        w = (rng.standard_normal((a, b)) / np.sqrt(a)).astype(np.float32)
        inits.append(numpy_helper.from_array(w, f"w{k}"))
        out = "activations" if k == len(sizes) - 2 else f"h{k}"
        nodes += [helper.make_node("MatMul", [prev, f"w{k}"], [f"m{k}"]), helper.make_node("Sigmoid", [f"m{k}"], [out])]
        prev = out
    graph = helper.make_graph(
        nodes,
        "slow",
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, ["batch", n_in])],
        [helper.make_tensor_value_info("activations", TensorProto.FLOAT, ["batch", n_out])],
        initializer=inits,
    )
    data = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 20)], ir_version=10).SerializeToString()
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "model.onnx").write_bytes(data)
    slow = build_card(
        name="slow",
        arch=card["arch"],
        preset=card["preset"],
        anatomy_hash=card["anatomy_hash"],
        dataset=card["dataset"],
        inputs=card["inputs"],
        outputs=card["outputs"],
        metrics={},
        training={"config": {"hidden": hidden, "layers": layers}, "wall_s": 0.0, "device": "cpu", "epochs": 0},
        onnx={
            "sha256": hashlib.sha256(data).hexdigest(),
            "bytes": len(data),
            "opset": 20,
            "input_name": "input",
            "output_name": "activations",
            "n_inputs": n_in,
            "n_outputs": n_out,
        },
    )
    write_card(slow, directory / "model.json")
    return directory


def make_settings(registry: Path, **overrides: object) -> Any:
    """InferenceSettings for in-process apps: the three test models, quiet, quick warm-up."""
    from neckhead.inference.settings import InferenceSettings

    values: dict[str, object] = {
        "models": [DEEP, SHALLOW, STATE],
        "registry_dir": registry,
        "api_key": API_KEY,
        "access_log": False,
        "warmup_iterations": 2,
    }
    values.update(overrides)
    return InferenceSettings(**values)  # type: ignore[arg-type]


def copy_registry(models: ModelSet, dest: Path) -> Path:
    """A private copy of the registry (promotions write into it)."""
    shutil.copytree(models.registry, dest)
    return dest


def ort_session(onnx_path: Path) -> ort.InferenceSession:
    """A plain ONNX Runtime session, default options: what "a direct ONNX Runtime call" means in the tests."""
    return ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])


def ort_run(onnx_path: Path, x: np.ndarray) -> np.ndarray:
    session = ort_session(onnx_path)
    out: np.ndarray = session.run(None, {session.get_inputs()[0].name: np.asarray(x, dtype=np.float32)})[0]
    return out


def raw_inputs(n_in: int, rows: int, seed: int = 0) -> np.ndarray:
    """Plausible raw inputs (angles in radians, activations 0..0.3)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 0.3, size=(rows, n_in)).astype(np.float32)
    x[:, :2] = rng.uniform(-0.3, 0.3, size=(rows, 2))
    return x


Server = ServerProcess
"""A running `neckhead serve` (proc, port, url, log_text()): the bench's own ServerProcess."""


def start_server(models: list[str], registry: Path, log: Path, env: dict[str, str] | None = None) -> Server:
    """`python -m neckhead.cli serve` (the real command: uvicorn, one worker) on a free loopback port, with the
    tests' admin key."""
    return ServerProcess(models, registry, {"NECKHEAD_API_KEY": API_KEY, **(env or {})}, log_path=log)


def wait_ready(server: Server, timeout_s: float = 60.0) -> None:
    try:
        server.wait_ready(timeout_s)
    except ServerStartError as exc:
        raise AssertionError(str(exc)) from exc


def stop_server(server: Server, timeout_s: float = 30.0) -> int:
    return server.stop(timeout_s)


@contextmanager
def running_server(models: list[str], registry: Path, log: Path, env: dict[str, str] | None = None) -> Iterator[Server]:
    server = start_server(models, registry, log, env)
    try:
        wait_ready(server)
        yield server
    finally:
        stop_server(server)


def asgi_post(
    app: Any, path: str, headers: list[tuple[bytes, bytes]], receive: Callable[[], Awaitable[dict[str, Any]]]
) -> tuple[int, bytes]:
    """Drive the ASGI app directly with one POST to `path` on loopback, its body from `receive`: (status, body)."""
    sent: list[dict[str, Any]] = []

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": "POST",
        "scheme": "http",
        "path": path,
        "raw_path": path.encode(),
        "query_string": b"",
        "root_path": "",
        "headers": headers,
        "client": ("127.0.0.1", 1),
        "server": ("127.0.0.1", 2),
        "state": {},
    }
    asyncio.run(app(scope, receive, send))
    start = next(m for m in sent if m["type"] == "http.response.start")
    return start["status"], b"".join(m.get("body", b"") for m in sent if m["type"] == "http.response.body")
