"""`neckhead up` on an empty registry: it trains a small model first (the tiny grid on the farm, then a short SdA
run, each with its progress in the log), registers it, and serves it; made small through its typed settings
(NECKHEAD_UP_BOOTSTRAP_*: the tiny grid, a cap of seconds)."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest
from farm_helpers import RedisServer
from stack_helpers import ROOT, Up, alive, clean_env, descendants, up_args

from neckhead.modelcard.registry import Registry
from neckhead.stack.supervisor import free_port

pytestmark = pytest.mark.slow

SMALL_BOOTSTRAP = {
    "NECKHEAD_UP_BOOTSTRAP_GRID": "tiny",
    "NECKHEAD_UP_BOOTSTRAP_TIME_CAP_MIN": "0.25",
    "NECKHEAD_UP_BOOTSTRAP_PAIRS_PER_EPOCH": "2048",
    "NECKHEAD_UP_BOOTSTRAP_FINETUNE_MAX_EPOCHS": "2",
    "NECKHEAD_UP_BOOTSTRAP_NAME": "sda-boot",
}


def test_an_empty_registry_gets_a_small_model_first_with_progress(tmp_path: Path, private_redis: RedisServer) -> None:
    registry, port = tmp_path / "registry", free_port()
    env = clean_env(
        NECKHEAD_BROKER_URL=private_redis.url,
        NECKHEAD_SOFT_SHUTDOWN_TIMEOUT_S="10",
        NECKHEAD_UP_BOOTSTRAP_DEMO_DATA=str(tmp_path / "no-demo-data"),  # never a leftover `make demo` dataset
        **SMALL_BOOTSTRAP,
    )
    args = up_args(tmp_path, registry, port)
    up = Up(args, env, ROOT)
    try:
        up.wait_for("is empty: training a small model first (datagen then train)", 60.0)
        up.wait_for("(Ctrl-C stops)", 420.0)
        tree = descendants(up.proc.pid)
        assert Registry(registry).list() == {"sda-boot": [1]}
        card = Registry(registry).latest("sda-boot").card
        assert card["dataset"]["grid"] == "tiny" and card["arch"] == "sda"
        assert card["training"]["config"]["pairs_per_epoch"] == 2048
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10.0) as http:
            models = http.get("/api/inference/v1/models").json()
            assert [m["name"] for m in models["models"]] == ["sda-boot"]
        code = up.stop()
    finally:
        if up.proc.poll() is None:
            up.proc.kill()
    log = up.log()
    # Progress of both steps, prefixed: the farm's pose count and the trainer's phases.
    datagen = [x for x in up.lines if x.startswith("[datagen]")]
    train = [x for x in up.lines if x.startswith("[train]")]
    assert any("1.09k/1.09k" in x or "1089/1089" in x for x in datagen), log
    assert any("pretrain" in x.lower() for x in train) and any("finetune" in x.lower() for x in train), log
    assert (tmp_path / "data" / "stack-tiny" / "manifest.json").is_file()
    assert code == 0, log
    left = sorted(p for p in tree if alive(p))
    assert not left, f"processes left behind: {left}\n{log}"


def test_a_bad_bootstrap_setting_is_one_error_line_before_anything_starts(tmp_path: Path) -> None:
    import subprocess
    import sys

    env = clean_env(NECKHEAD_UP_BOOTSTRAP_GRID="no-such-grid")
    args = ["--port", str(free_port()), "--registry", str(tmp_path / "registry"), "--broker", "embedded"]
    r = subprocess.run(
        [sys.executable, "-m", "neckhead.cli", "up", *args, "--state-dir", str(tmp_path / "state")],
        env=env,
        cwd=ROOT,
        text=True,
        capture_output=True,
        timeout=60,
    )
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == 2 and r.stdout == "", (r.stdout, r.stderr)
    assert len(lines) == 1 and lines[0].startswith("neckhead: error: settings: grid: not a grid"), lines
    assert not (tmp_path / "state").exists()
