"""`neckhead bench s3`: the `small` grid through the farm to S3 and back into a served model (issue 14, storage).

Against a real S3-compatible server it starts (moto in server mode, `moto_server` from the dev extra, on a free
loopback port; credentials only from the environment it gives the children, AWS_*): the grid solved by the farm
(a private Redis, or `--broker embedded`; `--workers` pool processes) into a local directory and into
`s3://BUCKET/datasets/GRID`; every file but the per-run timing records (runs/) compared byte for byte; a training
run (`neckhead train`) reading the dataset from S3 and registering its model into `s3://BUCKET/registry`;
`neckhead serve` from that registry, its answer compared with ONNX Runtime on the run's own model.onnx. Each step is
timed (`--repeats` runs of the two datagen jobs give their median and spread); the acceptance is the byte identity,
the registration and the served answer.

Why a bench and not a test: the `small` grid (203,401 poses, 50 shards, 308 MB) through the farm twice costs more
than the 90 s the test suite may spend on it here; the test suite runs the tiny grid the same way
(tests/integration/storage/test_s3.py).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from neckhead.bench.moto_server import MotoError, MotoServer
from neckhead.bench.report import check, spread, verdict
from neckhead.errors import NeckheadError
from neckhead.ports import free_port

BUCKET = "neckhead-bench"


class S3BenchError(NeckheadError):
    """The bench cannot start (no moto_server) or a step failed (its log's tail in the message)."""


@dataclass(frozen=True)
class S3BenchConfig:
    grid: str = "small"
    broker: str = "redis"
    """"redis": a private redis-server the bench starts (the farm as deployed); "embedded": kombu's filesystem
    transport (as the S3 tests run it; it polls, so each shard waits on its delivery)."""
    workers: int = 1
    repeats: int = 1
    train_pairs_per_epoch: int = 8192
    train_epochs: int = 2


def _neckhead(args: list[str], env: dict[str, str], work: Path, log: str) -> float:
    """`neckhead ARGS` to completion, its output in work/LOG; the wall time. A failure is an S3BenchError."""
    full = {k: v for k, v in os.environ.items() if not k.startswith(("NECKHEAD_", "AWS_"))}
    full.update({"NECKHEAD_ENV": "test", "NECKHEAD_EMBEDDED_DIR": str(work / "embedded"), **env})
    t0 = time.monotonic()
    with (work / log).open("w") as out:
        code = subprocess.run(
            [sys.executable, "-m", "neckhead.cli", *args], env=full, cwd=work, stdout=out, stderr=subprocess.STDOUT
        ).returncode
    wall = time.monotonic() - t0
    if code != 0:
        tail = (work / log).read_text()[-1500:]
        raise S3BenchError(f"`neckhead {' '.join(args[:3])} ...` failed with code {code}:\n{tail}")
    return wall


def _files(url: str) -> dict[str, bytes]:
    """Every file under `url` by its relative name, but runs/ (each coordinator run's timing record)."""
    import fsspec

    fs, root = fsspec.core.url_to_fs(url)
    root = str(root).rstrip("/")
    return {p[len(root) + 1 :]: fs.cat_file(p) for p in fs.find(root) if not p[len(root) + 1 :].startswith("runs/")}


def _with_env(env: dict[str, str]) -> Any:
    """This process's environment for fsspec / boto3 calls (s3fs caches clients: dropped before and after)."""
    import contextlib

    import fsspec

    s3 = fsspec.get_filesystem_class("s3")

    @contextlib.contextmanager
    def ctx() -> Any:
        saved = dict(os.environ)
        os.environ.update(env)
        s3.clear_instance_cache()
        try:
            yield
        finally:
            os.environ.clear()
            os.environ.update(saved)
            s3.clear_instance_cache()

    return ctx()


def run_s3_bench(cfg: S3BenchConfig, work: Path) -> dict[str, Any]:
    import fsspec

    from neckhead.bench.redis_server import RedisServer

    work = work.resolve()  # the children run in it: every path they get is absolute
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    result: dict[str, Any] = {"config": cfg.__dict__, "load_avg": {"start": list(os.getloadavg())}}
    redis_server = RedisServer(free_port(), work / "redis") if cfg.broker == "redis" else None
    if redis_server is not None:
        redis_server.start()
    try:
        moto = MotoServer(work)
    except MotoError as exc:
        if redis_server is not None:
            redis_server.stop()
        raise S3BenchError(str(exc)) from exc
    try:
        with _with_env(moto.env):
            fsspec.filesystem("s3").mkdir(BUCKET)  # a new bucket (neckhead itself never creates one)
        broker = redis_server.url if redis_server is not None else "embedded"
        identical = _datagen_runs(cfg, moto.env, work, broker, result)
        result.update(_train_register_serve(cfg, moto.env, work, result))
        result["load_avg"]["end"] = list(os.getloadavg())
        checks = {
            "small_on_s3_byte_identical": check(
                bool(identical) and all(identical), runs=len(identical), files=result["dataset"]["files"]
            ),
            **result.pop("checks"),
        }
        result["acceptance"] = {**checks, "verdict": verdict(checks.values())}
    finally:
        moto.stop()
        if redis_server is not None:
            redis_server.stop()
    return result


def _datagen_runs(
    cfg: S3BenchConfig, env: dict[str, str], work: Path, broker: str, result: dict[str, Any]
) -> list[bool]:
    """`cfg.repeats` times the grid through the farm to a local directory, then to S3; timed, compared."""
    datagen = ["datagen", "--grid", cfg.grid, "--broker", broker, "--workers", str(cfg.workers), "--quiet"]
    local_s: list[float | None] = []
    s3_s: list[float | None] = []
    identical: list[bool] = []
    for i in range(cfg.repeats):
        local, remote = work / f"local-{i}", f"s3://{BUCKET}/datasets/{cfg.grid}-{i}"
        local_s.append(_neckhead([*datagen, "--out", str(local)], env, work, f"datagen-local-{i}.log"))
        s3_s.append(_neckhead([*datagen, "--out", remote], env, work, f"datagen-s3-{i}.log"))
        with _with_env(env):
            theirs = _files(remote)
        ours = _files(str(local))
        identical.append(ours == theirs and "manifest.json" in ours)
        if i == 0:
            result["dataset"] = {"files": len(ours), "bytes": sum(len(v) for v in ours.values())}
            result["mismatched_files"] = sorted(k for k in set(ours) | set(theirs) if ours.get(k) != theirs.get(k))
        if i + 1 < cfg.repeats:
            shutil.rmtree(local)
    result["datagen_local_s"] = spread(local_s)
    result["datagen_s3_s"] = spread(s3_s)
    return identical


def _train_register_serve(
    cfg: S3BenchConfig, env: dict[str, str], work: Path, result: dict[str, Any]
) -> dict[str, Any]:
    """A shallow run reading the first S3 dataset, registered into the S3 registry, then served from it."""
    import numpy as np

    from neckhead.modelcard.card import read_card
    from neckhead.modelcard.registry import Registry

    data, registry, run = f"s3://{BUCKET}/datasets/{cfg.grid}-0", f"s3://{BUCKET}/registry", work / "run"
    train = ["train", "--data", data, "--out", str(run), "--arch", "shallow", "--batch-size", "256"]
    train += ["--pairs-per-epoch", str(cfg.train_pairs_per_epoch), "--finetune-max-epochs", str(cfg.train_epochs)]
    out: dict[str, Any] = {
        "train_s": _neckhead(
            [*train, "--register", registry, "--name", "shallow-s3", "--quiet"], env, work, "train.log"
        )
    }
    card = read_card(run / "model.json")
    with _with_env(env):
        registered = Registry(registry).list()
        onnx_on_s3 = _files(f"{registry}/shallow-s3/v1").get("model.onnx")
    served = _serve(registry, env, work, run, np)
    out.update(served)
    out["checks"] = {
        "training_read_s3": check(card["dataset"]["url"] == data, dataset_url=card["dataset"]["url"]),
        "registered_on_s3": check(
            registered == {"shallow-s3": [1]} and onnx_on_s3 == (run / "model.onnx").read_bytes(),
            registry=registered,
        ),
        "served_from_s3": check(
            served["served_max_abs_diff"] is not None and served["served_max_abs_diff"] <= 1e-6,
            max_abs_diff=served["served_max_abs_diff"],
        ),
    }
    return out


def _serve(registry: str, env: dict[str, str], work: Path, run: Path, np: Any) -> dict[str, Any]:
    """`neckhead serve` from the S3 registry: time to ready, and its /v2 answer against ONNX Runtime's locally."""
    import httpx
    import onnxruntime as ort

    from neckhead.bench.server_process import ServerProcess

    server = ServerProcess("shallow-s3", env={"NECKHEAD_REGISTRY_DIR": registry, **env}, log_path=work / "serve.log")
    t0 = time.monotonic()
    try:
        server.wait_ready(120)
        ready_s = time.monotonic() - t0
        session = ort.InferenceSession(str(run / "model.onnx"))
        n_in = int(session.get_inputs()[0].shape[1])
        x = np.random.default_rng(0).uniform(-0.3, 0.3, size=(8, n_in)).astype(np.float32)
        body = {"inputs": [{"name": "input", "shape": [8, n_in], "datatype": "FP32", "data": x.ravel().tolist()}]}
        answer = httpx.post(f"{server.url}/v2/models/shallow-s3/infer", json=body, timeout=10)
        diff = None
        if answer.status_code == 200:
            got = np.asarray(answer.json()["outputs"][0]["data"], dtype=np.float32).reshape(8, -1)
            diff = float(np.max(np.abs(got - session.run(None, {"input": x})[0])))
    finally:
        server.stop()
    return {"serve_ready_s": round(ready_s, 2), "served_status": answer.status_code, "served_max_abs_diff": diff}
