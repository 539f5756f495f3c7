"""`neckhead up --registry s3://...`: the stack on a registry in a real S3-compatible server (moto in server mode,
credentials only from the environment). A missing bucket or refused credentials are one error line before anything
starts; an empty S3 registry is bootstrapped into; a registered model is served from it, through the one origin."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from moto_helpers import MotoServer, aws_env
from stack_helpers import ROOT, Up, alive, clean_env, descendants, up_args

from neckhead.stack.supervisor import free_port

pytestmark = pytest.mark.slow

BUCKET = "neckhead-stack"


@pytest.fixture(scope="module")
def moto(tmp_path_factory: pytest.TempPathFactory) -> Iterator[MotoServer]:
    server = MotoServer(tmp_path_factory.mktemp("moto"))
    server.create_bucket(BUCKET)
    yield server
    server.stop()


@pytest.fixture(scope="module")
def s3_registry(moto: MotoServer, tmp_path_factory: pytest.TempPathFactory) -> str:
    """sda-tiny (neckhead.bench.tiny_model) registered straight into s3://BUCKET/registry."""
    import s3fs

    from neckhead.bench.tiny_model import tiny_registry

    url = f"s3://{BUCKET}/registry"
    with pytest.MonkeyPatch.context() as mp:
        for key, value in aws_env(moto.url).items():
            mp.setenv(key, value)
        s3fs.S3FileSystem.clear_instance_cache()
        tiny_registry(tmp_path_factory.mktemp("s3-models"), registry=url)
    s3fs.S3FileSystem.clear_instance_cache()
    return url


def _up_fails(args: list[str], env: dict[str, str]) -> list[str]:
    argv = [sys.executable, "-m", "neckhead.cli", "up", *args]
    r = subprocess.run(argv, env=env, cwd=ROOT, text=True, capture_output=True, timeout=60)
    assert r.returncode == 2 and r.stdout == "", (r.returncode, r.stdout, r.stderr)
    return [x for x in r.stderr.splitlines() if x.strip()]


def test_a_missing_bucket_is_one_error_line_before_anything_starts(moto: MotoServer, tmp_path: Path) -> None:
    lines = _up_fails(
        up_args(tmp_path, "s3://no-such-bucket/registry", free_port(), "--broker", "embedded"),
        clean_env(**aws_env(moto.url)),
    )
    assert len(lines) == 1 and lines[0].startswith("neckhead: error: --registry: "), lines
    assert "'no-such-bucket' does not exist" in lines[0], lines
    assert not (tmp_path / "state").exists() and not (tmp_path / "data").exists()  # nothing started, nothing written


def test_refused_credentials_are_one_error_line_before_anything_starts(tmp_path: Path) -> None:
    server = MotoServer(tmp_path, authenticate=True)  # every request checked against IAM: these keys are unknown
    try:
        env = clean_env(**aws_env(server.url, key="AKIAWRONGWRONGWRONG1"))
        lines = _up_fails(up_args(tmp_path, f"s3://{BUCKET}/registry", free_port(), "--broker", "embedded"), env)
    finally:
        server.stop()
    assert len(lines) == 1 and lines[0].startswith("neckhead: error: --registry: "), lines
    assert "denied" in lines[0] and "AWS_ACCESS_KEY_ID" in lines[0], lines


def test_an_empty_s3_registry_is_bootstrapped_into(moto: MotoServer, tmp_path: Path) -> None:
    """The plan of an empty registry on S3: the small model is trained, then registered to the same URL."""
    from neckhead.stack.up import UpConfig, plan

    registry = f"s3://{BUCKET}/empty-registry"
    env = clean_env(**aws_env(moto.url), NECKHEAD_UP_BOOTSTRAP_DEMO_DATA=str(tmp_path / "no-demo-data"))
    p = plan(UpConfig(port=free_port(), broker="embedded", registry=registry, data_root=tmp_path / "data", env=env))
    assert [s.name for s in p.bootstrap] == ["datagen", "train"]
    train = p.bootstrap[-1].argv
    assert train[train.index("--register") + 1] == registry  # the URL as given, not folded into a path
    assert p.env["NECKHEAD_REGISTRY_DIR"] == registry and p.env["AWS_ENDPOINT_URL_S3"] == moto.url
    assert not (Path.cwd() / "s3:").exists()


def test_up_serves_the_newest_model_of_an_s3_registry(moto: MotoServer, s3_registry: str, tmp_path: Path) -> None:
    import numpy as np

    from neckhead.bench.api.payloads import v1_body

    port = free_port()
    env = clean_env(**aws_env(moto.url), NECKHEAD_UP_INFERENCE_REPLICAS="1", NECKHEAD_SOFT_SHUTDOWN_TIMEOUT_S="5")
    up = Up(up_args(tmp_path, s3_registry, port, "--broker", "embedded"), env, ROOT)
    try:
        up.wait_for("(Ctrl-C stops)", 150.0)
        assert not any("is empty" in x for x in up.lines), up.log()  # no bootstrap: the model on S3 was found
        tree = descendants(up.proc.pid)
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10.0) as http:
            models = http.get("/api/inference/v1/models").json()["models"]
            assert [(m["name"], m["version"]) for m in models] == [("sda-tiny", 1)]
            body = v1_body(models[0]["v1_fields"], 1, np.random.default_rng(0), False)
            answer = http.post("/api/inference/v1/activations", json=body)
            assert answer.status_code == 200, answer.text
            listed = http.get("/api/console/v1/models")
            assert listed.status_code == 200, listed.text
            assert listed.json()["registry"] == s3_registry
            assert [m["name"] for m in listed.json()["models"]] == ["sda-tiny"]  # the console reads S3 too
        code = up.stop()
    finally:
        if up.proc.poll() is None:
            up.proc.kill()
    assert code == 0, up.log()
    left = sorted(p for p in tree if alive(p))
    assert not left, f"processes left behind: {left}\n{up.log()}"
