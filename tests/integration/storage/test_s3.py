"""The farm and the trainer against a real S3-compatible server: moto in server mode (`moto_server`, a process on
a free loopback port), reached through s3fs with credentials only from the environment (AWS_*; the endpoint from
AWS_ENDPOINT_URL_S3, as botocore reads it). A tiny dataset written to s3:// is byte-identical to the local one,
training reads it from there, and a missing bucket or bad credentials are one `neckhead: error:` line before any
work is queued."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from moto_helpers import MotoServer, aws_env

from neckhead.ports import free_port

pytestmark = pytest.mark.slow

NECKHEAD = Path(sys.executable).with_name("neckhead")
BUCKET = "neckhead-test"


@pytest.fixture(scope="module")
def s3(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    server = MotoServer(tmp_path_factory.mktemp("moto"))
    env = aws_env(server.url)
    server.create_bucket(BUCKET)
    yield env
    server.stop()


@pytest.fixture
def aws(s3: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, str]]:
    """The credentials in this process's environment too (s3fs reads them), and a fresh s3fs instance cache."""
    import s3fs

    for key, value in s3.items():
        monkeypatch.setenv(key, value)
    s3fs.S3FileSystem.clear_instance_cache()
    yield s3
    s3fs.S3FileSystem.clear_instance_cache()


def _neckhead(
    args: list[str], env: dict[str, str], cwd: Path, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    full = {**os.environ, "NECKHEAD_ENV": "test", "NECKHEAD_EMBEDDED_DIR": str(cwd / "embedded"), **env}
    full.pop("NECKHEAD_BROKER_URL", None)
    return subprocess.run(
        [str(NECKHEAD), *args], capture_output=True, text=True, timeout=timeout, cwd=cwd, env=full, check=False
    )


def _files(fs: object, root: str) -> dict[str, bytes]:
    paths = fs.find(root)  # type: ignore[attr-defined]
    return {p[len(root.rstrip("/")) + 1 :]: fs.cat_file(p) for p in paths}  # type: ignore[attr-defined]


@pytest.fixture(scope="module")
def datasets(s3: dict[str, str], tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """The tiny grid through the farm (embedded broker, one worker process) to a local directory and to S3."""
    work = tmp_path_factory.mktemp("s3-datagen")
    local = work / "tiny"
    for out in (str(local), f"s3://{BUCKET}/datasets/tiny"):
        proc = _neckhead(
            ["datagen", "--grid", "tiny", "--out", out, "--broker", "embedded", "--workers", "1", "--quiet"], s3, work
        )
        assert proc.returncode == 0, proc.stderr[-3000:]
    return {"local": str(local), "s3": f"s3://{BUCKET}/datasets/tiny"}


def test_a_tiny_dataset_on_s3_is_byte_identical_to_the_local_one(datasets: dict[str, str], aws: dict[str, str]) -> None:
    import fsspec

    local_fs, local_root = fsspec.core.url_to_fs(datasets["local"])
    s3_fs, s3_root = fsspec.core.url_to_fs(datasets["s3"])
    local, remote = _files(local_fs, local_root), _files(s3_fs, s3_root)
    # runs/<utc>-<id>.json: one record per coordinator run (when, where, how fast), different by nature
    for files in (local, remote):
        assert len([name for name in files if name.startswith("runs/")]) == 1
    local = {k: v for k, v in local.items() if not k.startswith("runs/")}
    remote = {k: v for k, v in remote.items() if not k.startswith("runs/")}
    assert set(remote) == set(local) and "manifest.json" in remote
    shards = [name for name in local if name != "manifest.json"]
    assert len(shards) == 2 * 11 and all(name.startswith("shards/") for name in shards)  # .npy + commit .json
    for name in shards:
        assert remote[name] == local[name], name
    assert json.loads(remote["manifest.json"]) == json.loads(local["manifest.json"])
    assert remote["manifest.json"] == local["manifest.json"]


def test_status_and_verify_read_the_dataset_on_s3(datasets: dict[str, str], s3: dict[str, str], tmp_path: Path) -> None:
    proc = _neckhead(["datagen", "status", datasets["s3"], "--verify", "--json", "--broker", "embedded"], s3, tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    status = json.loads(proc.stdout)
    assert status["shards_committed"] == status["shards"] == 11 and not status.get("verify_problems")


def test_training_reads_its_dataset_from_s3(datasets: dict[str, str], aws: dict[str, str], tmp_path: Path) -> None:
    from neckhead.modelcard.card import read_card
    from neckhead.trainer.config import preset_config
    from neckhead.trainer.run import train_run

    cfg = preset_config("shallow", "fast", hidden=(16, 16), pairs_per_epoch=2048, batch_size=256, finetune_max_epochs=2)
    run = tmp_path / "run"
    train_run(datasets["s3"], run, cfg, progress=False)
    card = read_card(run / "model.json")
    assert card["dataset"]["url"] == datasets["s3"] and (run / "model.onnx").is_file()
    local_run = tmp_path / "run-local"
    train_run(datasets["local"], local_run, cfg, progress=False)
    local_card = read_card(local_run / "model.json")
    assert card["dataset"]["id"] == local_card["dataset"]["id"]  # the same data, wherever it is stored
    assert (run / "model.onnx").read_bytes() == (local_run / "model.onnx").read_bytes()


def test_a_missing_bucket_is_one_clear_error_before_any_work_is_queued(
    s3: dict[str, str], aws: dict[str, str], tmp_path: Path
) -> None:
    import s3fs

    proc = _neckhead(
        ["datagen", "--grid", "tiny", "--out", "s3://no-such-bucket/tiny", "--broker", "embedded", "--workers", "0"],
        s3,
        tmp_path,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[-1].startswith("neckhead: error: ") and "'no-such-bucket' does not exist" in lines[-1]
    assert "Traceback" not in proc.stderr
    assert not s3fs.S3FileSystem().exists("no-such-bucket")  # never created behind the user's back
    queued = tmp_path / "embedded" / "queue"
    assert not queued.is_dir() or not any(queued.iterdir())  # nothing was enqueued


def test_bad_credentials_are_one_clear_error(tmp_path: Path) -> None:
    server = MotoServer(tmp_path, authenticate=True)
    try:
        proc = _neckhead(
            ["datagen", "--grid", "tiny", "--out", f"s3://{BUCKET}/tiny", "--broker", "embedded", "--workers", "0"],
            aws_env(server.url, key="AKIAWRONGWRONGWRONG1"),
            tmp_path,
            timeout=60,
        )
    finally:
        server.stop()
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("neckhead: error: ") and "denied" in last and "AWS_ACCESS_KEY_ID" in last, last
    assert "Traceback" not in proc.stderr


def test_the_storage_check_names_a_missing_bucket(aws: dict[str, str]) -> None:
    from neckhead.data.storage import Storage, StorageError

    Storage(f"s3://{BUCKET}/probe").check_writable()
    with pytest.raises(StorageError, match="does not exist"):
        Storage("s3://another-missing-bucket/x").check_writable()
    Storage("/tmp").check_reachable()  # a local store needs no such check


# --- the model registry on S3, served by the inference API ------------------------------------------------------

REGISTRY = f"s3://{BUCKET}/registry"


@pytest.fixture(scope="module")
def s3_models(s3: dict[str, str], tmp_path_factory: pytest.TempPathFactory) -> Any:
    """sda-tiny trained on the tiny grid (neckhead.bench.tiny_model) and registered straight into s3://."""
    import s3fs

    from neckhead.bench.tiny_model import tiny_registry

    with pytest.MonkeyPatch.context() as mp:
        for key, value in s3.items():
            mp.setenv(key, value)
        s3fs.S3FileSystem.clear_instance_cache()
        models = tiny_registry(tmp_path_factory.mktemp("s3-models"), registry=REGISTRY)
    s3fs.S3FileSystem.clear_instance_cache()
    return models


def test_a_model_registered_on_s3_is_versioned_there(s3_models: Any, aws: dict[str, str], tmp_path: Path) -> None:
    import s3fs

    from neckhead.modelcard.registry import Registry

    reg = Registry(REGISTRY)
    assert reg.list() == {"sda-tiny": [1]}
    run = s3_models.runs["sda-tiny"]
    fs = s3fs.S3FileSystem()
    assert fs.cat_file(f"{BUCKET}/registry/sda-tiny/v1/model.onnx") == (run / "model.onnx").read_bytes()
    assert fs.cat_file(f"{BUCKET}/registry/sda-tiny/v1/model.json") == (run / "model.json").read_bytes()
    again = reg.register(run, "sda-tiny")  # a second registration is a new version, never an overwrite
    assert again.version == 2 and reg.list() == {"sda-tiny": [1, 2]}
    assert reg.promote("sda-tiny", 1).version == 1 and reg.serving("sda-tiny").version == 1
    fs.rm(f"{BUCKET}/registry/sda-tiny/v2", recursive=True)
    fs.rm(f"{BUCKET}/registry/sda-tiny/promoted.json")


def test_the_inference_api_serves_a_model_from_the_registry_on_s3(
    s3_models: Any, aws: dict[str, str], tmp_path: Path
) -> None:
    import httpx
    import numpy as np
    import onnxruntime as ort

    from neckhead.bench.server_process import ServerProcess

    server = ServerProcess("sda-tiny", env={"NECKHEAD_REGISTRY_DIR": REGISTRY}, log_path=tmp_path / "serve.log")
    try:
        server.wait_ready(120)
        meta = httpx.get(f"{server.url}/v2/models/sda-tiny", timeout=10).json()
        assert meta["name"] == "sda-tiny" and meta["versions"] == ["1"] and meta["platform"] == "onnx_onnxv1"
        x = np.random.default_rng(0).uniform(-0.3, 0.3, size=(3, 74)).astype(np.float32)
        body = {"inputs": [{"name": "input", "shape": [3, 74], "datatype": "FP32", "data": x.ravel().tolist()}]}
        answer = httpx.post(f"{server.url}/v2/models/sda-tiny/infer", json=body, timeout=10)
        assert answer.status_code == 200, answer.text
        served = np.asarray(answer.json()["outputs"][0]["data"], dtype=np.float32).reshape(3, -1)
        local = ort.InferenceSession(str(s3_models.runs["sda-tiny"] / "model.onnx")).run(None, {"input": x})[0]
        np.testing.assert_allclose(served, local, rtol=1e-6, atol=1e-6)
        listed = httpx.get(f"{server.url}/v1/models", timeout=10).json()["models"]
        assert [(m["name"], m["version"], m["registry_versions"]) for m in listed] == [("sda-tiny", 1, [1])]
    finally:
        assert server.stop() in (0, -15), server.log_text()[-3000:]


def _serve_fails(env: dict[str, str], cwd: Path, registry: str) -> str:
    """`neckhead serve` from `registry`: exit 2 with one error line before it listens; that line."""
    port = free_port()
    proc = _neckhead(
        ["serve", "--registry", registry, "--model", "sda-tiny", "--port", str(port)],
        {**env, "NECKHEAD_ENV": "dev"},
        cwd,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", port)) != 0  # it never listened
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("neckhead: error: "), last
    return last


def test_serving_from_a_missing_bucket_is_one_clear_error(
    s3_models: Any, s3: dict[str, str], aws: dict[str, str], tmp_path: Path
) -> None:
    import s3fs

    from neckhead.modelcard.registry import Registry, RegistryError

    last = _serve_fails(s3, tmp_path, "s3://no-such-bucket/registry")
    assert "'no-such-bucket' does not exist" in last, last
    with pytest.raises(RegistryError, match="'no-such-bucket' does not exist"):
        Registry("s3://no-such-bucket/registry").register(s3_models.runs["sda-tiny"], "sda-tiny")
    assert not s3fs.S3FileSystem().exists("no-such-bucket")  # never created behind the user's back


def test_serving_with_bad_credentials_is_one_clear_error(tmp_path: Path) -> None:
    server = MotoServer(tmp_path, authenticate=True)
    try:
        last = _serve_fails(aws_env(server.url, key="AKIAWRONGWRONGWRONG1"), tmp_path, REGISTRY)
    finally:
        server.stop()
    assert "denied" in last and "AWS_ACCESS_KEY_ID" in last, last


TRAIN_SMALL = [
    "train",
    "--arch",
    "shallow",
    "--batch-size",
    "256",
    "--pairs-per-epoch",
    "2048",
    "--finetune-max-epochs",
    "1",
]


def test_neckhead_train_registers_its_model_on_s3(datasets: dict[str, str], s3: dict[str, str], tmp_path: Path) -> None:
    import s3fs

    run = tmp_path / "run"
    registry = f"s3://{BUCKET}/registry-cli"
    proc = _neckhead(
        [*TRAIN_SMALL, "--data", datasets["s3"], "--out", str(run), "--register", registry, "--quiet"],
        s3,
        tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    fs = s3fs.S3FileSystem(
        key=s3["AWS_ACCESS_KEY_ID"], secret=s3["AWS_SECRET_ACCESS_KEY"], endpoint_url=s3["AWS_ENDPOINT_URL_S3"]
    )
    assert fs.cat_file(f"{BUCKET}/registry-cli/shallow-fast/v1/model.onnx") == (run / "model.onnx").read_bytes()


def test_neckhead_train_refuses_a_missing_registry_bucket_before_training(
    datasets: dict[str, str], s3: dict[str, str], tmp_path: Path
) -> None:
    run = tmp_path / "run"
    proc = _neckhead(
        [*TRAIN_SMALL, "--data", datasets["s3"], "--out", str(run), "--register", "s3://no-such-bucket/registry"],
        s3,
        tmp_path,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("neckhead: error: --register: ") and "'no-such-bucket' does not exist" in last, last
    assert not run.exists()  # training never started
