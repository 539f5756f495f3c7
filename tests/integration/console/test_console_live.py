"""The console end to end: a real `neckhead console`, real workers on both queues, a real `neckhead serve`, a
private Redis. A tiny datagen job started through the API and followed on /v1/events; a training run submitted
through the API (epoch events arrive, Redis restarted mid-run: health says down, then up, and every epoch event
still arrives once), its model registered and promoted through the console so that the inference API serves it;
a run cancelled at its checkpoint."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from svc_helpers import Proc, RedisServer, SseReader, clean_env, epochs_logged, free_port, wait_for

from neckhead.bench.server_process import ServerProcess
from neckhead.modelcard.registry import Registry
from neckhead.trainer.config import preset_config
from neckhead.trainer.run import train_run

KEY = "console-test-key-0123456789"
SHALLOW = {
    "arch": "shallow",
    "pairs_per_epoch": 32768,
    "batch_size": 512,
    "finetune_max_epochs": 16,
    "early_stop_patience": 50,
    "val_pairs": 2000,
    "test_pairs": 2000,
    "threads": 1,
    "time_cap_s": 0,
    "device": "cpu",
}


@pytest.fixture
def stack(tmp_path: Path, private_redis: RedisServer, tiny: Path) -> Iterator[dict[str, Any]]:
    roots = {"data": tmp_path / "data", "runs": tmp_path / "runs", "registry": tmp_path / "registry"}
    env = clean_env(
        NECKHEAD_BROKER_URL=private_redis.url, NECKHEAD_EMBEDDED_DIR=str(tmp_path / "emb"), NECKHEAD_HEARTBEAT_S="0.5"
    )
    procs = [
        Proc(
            ["worker", "--queue", "datagen", "--concurrency", "1", "--loglevel", "WARNING"],
            env,
            tmp_path / "datagen-worker.log",
        ),
        Proc(["worker", "--queue", "train", "--loglevel", "WARNING"], env, tmp_path / "train-worker.log"),
    ]
    serve: ServerProcess | None = None
    try:
        # v1 of the model the inference API serves, trained here while the workers start
        fields = {k: v for k, v in SHALLOW.items() if k != "arch"}
        v1 = train_run(
            str(tiny),
            tmp_path / "v1",
            preset_config("shallow", "fast", **{**fields, "finetune_max_epochs": 2}),
            progress=False,
            verify_data=False,
        )
        Registry(roots["registry"]).register(v1.run_dir, "tiny-shallow")
        serve = ServerProcess(
            "tiny-shallow", roots["registry"], env={"NECKHEAD_API_KEY": KEY}, log_path=tmp_path / "serve.log"
        )
        port = free_port()
        console_env = {
            **env,
            "NECKHEAD_DATA_ROOT": str(roots["data"]),
            "NECKHEAD_RUNS_ROOT": str(roots["runs"]),
            "NECKHEAD_REGISTRY_DIR": str(roots["registry"]),
            "NECKHEAD_INFERENCE_URL": serve.url,
            "NECKHEAD_API_KEY": KEY,
            "NECKHEAD_STATE_DIR": str(tmp_path / "state"),
            "NECKHEAD_POLL_S": "0.2",
        }
        console = Proc(["console", "--port", str(port)], console_env, tmp_path / "console.log")
        procs.append(console)
        url = f"http://127.0.0.1:{port}"
        serve.wait_ready()
        wait_for(lambda: httpx.get(f"{url}/v1/health").json()["broker"] == "up", 30, "the console")
        wait_for(
            lambda: all(q["alive"] for q in httpx.get(f"{url}/v1/workers").json()["queues"].values()),
            60,
            "a worker on each queue",
        )
        sse = SseReader(f"{url}/v1/events").start()
        yield {
            "url": url,
            "serve": serve,
            "sse": sse,
            "redis": private_redis,
            "roots": roots,
            "console": console,
            "procs": procs,
        }
        sse.stop()
    finally:
        for p in procs:
            p.stop(5)
        if serve is not None:
            serve.stop()


def _post(url: str, body: dict[str, Any] | None = None) -> httpx.Response:
    return httpx.post(url, json=body, timeout=10)


def test_console_drives_the_farm_the_trainer_and_the_inference_api(stack: dict[str, Any]) -> None:
    url, sse, roots = stack["url"], stack["sse"], stack["roots"]

    # 1. a tiny datagen job through the API, followed on the event stream until done
    started = _post(f"{url}/v1/jobs", {"name": "farm-tiny", "grid": "tiny"})
    assert started.status_code == 202, started.text
    assert started.json()["shards"] == 11
    wait_for(lambda: sse.of("job", id="farm-tiny", manifest_status="complete"), 90, "the job's final figures")
    figures = sse.of("job", id="farm-tiny")
    assert figures[-1]["shards_done"] == 11 and figures[-1]["shards_dead"] == 0
    job = httpx.get(f"{url}/v1/jobs/farm-tiny").json()
    assert job["manifest_status"] == "complete" and job["poses_committed"] == 1089

    # 2. a training run through the API; Redis restarted while it trains
    run = _post(
        f"{url}/v1/runs", {"id": "run-a", "data": "farm-tiny", "config": SHALLOW, "register": {"name": "tiny-shallow"}}
    )
    assert run.status_code == 202, run.text
    wait_for(lambda: sse.of("train", run="run-a", event="epoch"), 90, "run-a's first epoch event")
    stack["redis"].stop()
    wait_for(lambda: httpx.get(f"{url}/v1/health").json()["broker"] == "down", 15, "health: broker down")
    assert sse.of("health", broker="down")
    assert _post(f"{url}/v1/runs", {"id": "run-x", "data": "farm-tiny"}).status_code == 503  # nothing sent
    stack["redis"].start()  # a fresh, empty Redis
    wait_for(lambda: httpx.get(f"{url}/v1/health").json()["broker"] == "up", 30, "health: broker up again")
    assert sse.of("health", broker="up")
    run_dir = roots["runs"] / "run-a"
    wait_for(
        lambda: (run_dir / "model.json").is_file() and (run_dir / "registered.json").is_file(), 120, "run-a's model"
    )
    wait_for(
        lambda: len(sse.of("train", run="run-a", event="epoch")) == epochs_logged(run_dir),
        10,
        "every epoch event of run-a on the stream (the outage's from the run's file)",
    )
    seqs = [(e["session"], e["seq"]) for e in sse.of("train", run="run-a")]
    assert len(seqs) == len(set(seqs)), "an event arrived twice"
    detail = httpx.get(f"{url}/v1/runs/run-a").json()
    assert len(detail["history"]) == epochs_logged(run_dir) and detail["metrics"]["test_rmse"] > 0
    assert detail["card"]["arch"] == "shallow"

    # 3. the new version in /v1/models, promoted through the console, served by the inference API
    models = {m["name"]: m for m in httpx.get(f"{url}/v1/models").json()["models"]}
    assert [v["version"] for v in models["tiny-shallow"]["versions"]] == [1, 2]
    assert models["tiny-shallow"]["served"] == 1
    promoted = _post(f"{url}/v1/models/tiny-shallow/promote", {"version": 2})
    assert promoted.status_code == 200, promoted.text
    serve_url = stack["serve"].url
    assert httpx.get(f"{serve_url}/v1/models/tiny-shallow").json()["version"] == 2
    assert "2" in httpx.get(f"{serve_url}/v2/models/tiny-shallow").json()["versions"]
    assert {m["name"]: m for m in httpx.get(f"{url}/v1/models").json()["models"]}["tiny-shallow"]["served"] == 2

    # 4. a run cancelled at its next checkpoint
    config = {**SHALLOW, "finetune_max_epochs": 200}
    assert _post(f"{url}/v1/runs", {"id": "run-b", "data": "farm-tiny", "config": config}).status_code == 202
    wait_for(lambda: sse.of("train", run="run-b", event="epoch"), 90, "run-b's first epoch event")
    cancelled = _post(f"{url}/v1/runs/run-b/cancel")
    assert cancelled.status_code == 202 and cancelled.json()["cancel_requested"] is True
    wait_for(lambda: sse.of("run", id="run-b", status="cancelled"), 30, "run-b cancelled")
    run_b = roots["runs"] / "run-b"
    assert (run_b / "checkpoint.pt").is_file() and not (run_b / "model.onnx").exists()
    assert sse.of("train", run="run-b", event="cancelled")
    assert _post(f"{url}/v1/runs/run-b/cancel").status_code == 409  # already cancelled
