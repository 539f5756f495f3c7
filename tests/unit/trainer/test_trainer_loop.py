"""The training loop on real (tiny) data: it learns, exports, resumes exactly, and refuses bad input."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest
import torch

from neckhead.data.reader import Dataset
from neckhead.modelcard.card import card_from_json, card_to_json, read_card, verify_onnx
from neckhead.trainer.config import TrainConfig, preset_config
from neckhead.trainer.loop import TrainingError
from neckhead.trainer.run import train_run

SMALL = {
    "hidden": (48, 48),
    "pairs_per_epoch": 8192,
    "batch_size": 256,
    "pretrain_epochs_per_layer": 2,
    "finetune_max_epochs": 20,
    "finetune_lr": 1e-2,
    "early_stop_patience": 5,
    "val_pairs": 2000,
    "test_pairs": 2000,
    "threads": 1,
    "time_cap_s": 0.0,
}
CLI_SMALL = [
    "--pairs-per-epoch",
    "4096",
    "--batch-size",
    "256",
    "--pretrain-epochs-per-layer",
    "2",
    "--finetune-max-epochs",
    "4",
    "--threads",
    "1",
    "--no-verify",
]


def small(arch: str = "sda", **kw: object) -> TrainConfig:
    return preset_config(arch, "fast", **{**SMALL, **kw})  # type: ignore[arg-type]


def test_training_learns_and_exports_a_checked_model(tiny_data: Path, tmp_path: Path) -> None:
    result = train_run(str(tiny_data), tmp_path / "run", small(), progress=False)
    history = [h for h in result.card["training"]["history"] if h["phase"] == "finetune"]
    assert history[-1]["val_mse"] < history[0]["val_mse"]
    targets = Dataset(str(tiny_data)).load(["activations"], split="test")["activations"]
    constant_rmse = float(np.sqrt(targets.var(axis=0).mean()))  # always predicting the mean activations
    assert result.metrics["test_rmse"] < 0.6 * constant_rmse
    card = read_card(tmp_path / "run" / "model.json")
    verify_onnx(card, tmp_path / "run" / "model.onnx")
    assert card["anatomy_hash"] == json.loads((tiny_data / "manifest.json").read_text())["model"]["anatomy_hash"]
    assert card["inputs"][0]["shape"] == [None, 74] and len(card["outputs"][0]["columns"]) == 72
    raw = (tmp_path / "run" / "model.json").read_bytes()  # the typed card is the same dict: the same bytes
    assert card == result.card and card_to_json(result.card) == raw == card_to_json(card_from_json(raw))
    events = [json.loads(line) for line in (tmp_path / "run" / "progress.jsonl").read_text().splitlines()]
    assert {"start", "epoch", "evaluate", "exported"} <= {e["event"] for e in events}


def test_exported_model_runs_in_onnx_runtime_like_the_checkpoint(tiny_data: Path, tmp_path: Path) -> None:
    train_run(str(tiny_data), tmp_path / "run", small("mlp", finetune_max_epochs=2), progress=False)
    session = ort.InferenceSession(str(tmp_path / "run" / "model.onnx"), providers=["CPUExecutionProvider"])
    x = np.random.default_rng(0).normal(size=(5, 74)).astype(np.float32)
    (y,) = session.run(["activations"], {"input": x})
    assert y.shape == (5, 72) and np.all((y >= 0) & (y <= 1))


@pytest.mark.parametrize(("arch", "n_in"), [("shallow", 3), ("state", 7)])
def test_baselines_train_on_their_own_inputs(tiny_data: Path, tmp_path: Path, arch: str, n_in: int) -> None:
    result = train_run(str(tiny_data), tmp_path / "run", small(arch, finetune_max_epochs=2), progress=False)
    assert result.card["inputs"][0]["shape"] == [None, n_in]
    assert result.card["arch"] == arch


def _cli(args: list[str]) -> subprocess.Popen[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
    return subprocess.Popen(
        [sys.executable, "-m", "neckhead.cli", "train", *args, "--quiet"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _epochs_logged(run: Path) -> int:
    log = run / "progress.jsonl"
    return log.read_text().count('"event": "epoch"') if log.is_file() else 0


def test_resume_after_sigkill_gives_the_same_final_weights(tiny_data: Path, tmp_path: Path) -> None:
    reference = _cli(["--data", str(tiny_data), "--out", str(tmp_path / "a"), *CLI_SMALL])
    assert reference.wait(300) == 0, reference.stderr.read() if reference.stderr else ""
    victim = _cli(["--data", str(tiny_data), "--out", str(tmp_path / "b"), *CLI_SMALL])
    deadline = time.monotonic() + 120
    while _epochs_logged(tmp_path / "b") < 4 and time.monotonic() < deadline:
        time.sleep(0.02)
    victim.send_signal(signal.SIGKILL)
    victim.wait(30)
    assert not (tmp_path / "b" / "model.onnx").exists(), "killed too late: the run had finished"
    resumed = _cli(["--data", str(tiny_data), "--out", str(tmp_path / "b"), "--resume", *CLI_SMALL])
    assert resumed.wait(300) == 0, resumed.stderr.read() if resumed.stderr else ""
    a = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=True)
    b = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=True)
    for key, tensor in a["model"].items():
        assert torch.equal(tensor, b["model"][key]), key
    assert (tmp_path / "a" / "model.onnx").read_bytes() == (tmp_path / "b" / "model.onnx").read_bytes()


def test_resume_with_other_settings_is_refused(tiny_data: Path, tmp_path: Path) -> None:
    train_run(str(tiny_data), tmp_path / "run", small(finetune_max_epochs=1), progress=False)
    with pytest.raises(TrainingError, match="differs in: batch_size"):
        train_run(
            str(tiny_data), tmp_path / "run", small(finetune_max_epochs=1, batch_size=128), resume=True, progress=False
        )


def test_existing_run_is_not_overwritten_without_resume(tiny_data: Path, tmp_path: Path) -> None:
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "model.onnx").write_bytes(b"a previous model")
    with pytest.raises(TrainingError, match="already holds a run"):
        train_run(str(tiny_data), tmp_path / "run", small(), progress=False)
    assert (tmp_path / "run" / "model.onnx").read_bytes() == b"a previous model"


def test_nan_loss_stops_with_a_clear_error_and_writes_no_model(tiny_data: Path, tmp_path: Path) -> None:
    cfg = small("mlp", optimizer="sgd", finetune_lr=1e38)
    with pytest.raises(TrainingError, match="loss became"):
        train_run(str(tiny_data), tmp_path / "run", cfg, progress=False)
    assert not (tmp_path / "run" / "model.onnx").exists()


def test_partial_dataset_is_refused(tiny_data: Path, tmp_path: Path) -> None:
    partial = tmp_path / "partial"
    shutil.copytree(tiny_data, partial)
    manifest = json.loads((partial / "manifest.json").read_text())
    manifest["status"] = "incomplete"
    manifest["shards"] = manifest["shards"][:-1]
    (partial / "manifest.json").write_text(json.dumps(manifest))
    (partial / "shards" / "shard-000010.json").unlink()
    with pytest.raises(TrainingError, match="datagen resume"):
        train_run(str(partial), tmp_path / "run", small(), progress=False)


def test_corrupt_dataset_is_refused(tiny_data: Path, tmp_path: Path) -> None:
    corrupt = tmp_path / "corrupt"
    shutil.copytree(tiny_data, corrupt)
    shard = corrupt / "shards" / "shard-000002.npy"
    data = bytearray(shard.read_bytes())
    data[-1] ^= 0xFF
    shard.write_bytes(bytes(data))
    with pytest.raises(TrainingError, match="corrupt"):
        train_run(str(corrupt), tmp_path / "run", small(), progress=False)


def test_missing_dataset_is_a_cli_error(tmp_path: Path) -> None:
    proc = _cli(["--data", str(tmp_path / "nothing"), "--out", str(tmp_path / "run")])
    assert proc.wait(60) == 2
    assert proc.stderr is not None and "not a neckhead dataset" in proc.stderr.read()


def test_fine_tuning_on_extra_states_fits_them_and_exports(tiny_data: Path, tmp_path: Path) -> None:
    from neckhead.trainer.finetune import fine_tune_on_states

    train_run(str(tiny_data), tmp_path / "parent", small(finetune_max_epochs=3), progress=False)
    rng = np.random.default_rng(5)
    x = rng.normal(0.0, 0.2, size=(256, 74)).astype(np.float32)
    x[:, 2:] = np.abs(x[:, 2:])
    y = np.full((256, 72), 0.3, dtype=np.float32)  # states the static data never showed, with their labels
    before = float(
        np.mean((ort.InferenceSession(str(tmp_path / "parent" / "model.onnx")).run(None, {"input": x})[0] - y) ** 2)
    )
    result = fine_tune_on_states(tmp_path / "parent", str(tiny_data), x, y, tmp_path / "child", epochs=30, lr=3e-3)
    after = float(
        np.mean((ort.InferenceSession(str(tmp_path / "child" / "model.onnx")).run(None, {"input": x})[0] - y) ** 2)
    )
    assert after < 0.5 * before
    assert any(h["phase"] == "aggregate" for h in result.card["training"]["history"])


def test_fine_tuning_refuses_states_of_the_wrong_width(tiny_data: Path, tmp_path: Path) -> None:
    from neckhead.trainer.finetune import fine_tune_on_states

    train_run(str(tiny_data), tmp_path / "parent", small(finetune_max_epochs=1), progress=False)
    with pytest.raises(TrainingError, match="inputs"):
        fine_tune_on_states(
            tmp_path / "parent",
            str(tiny_data),
            np.zeros((4, 7), np.float32),
            np.zeros((4, 72), np.float32),
            tmp_path / "child",
        )


def test_progress_events_are_published_on_redis(
    tiny_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import redis

    from neckhead.trainer.events import CHANNEL

    client = redis.Redis.from_url("redis://127.0.0.1:6379/0", socket_connect_timeout=1.0)
    pubsub = client.pubsub()
    pubsub.subscribe(CHANNEL)
    pubsub.get_message(timeout=1.0)  # the subscribe confirmation
    monkeypatch.setenv("NECKHEAD_BROKER_URL", "redis://127.0.0.1:6379/0")
    train_run(str(tiny_data), tmp_path / "evt", small(finetune_max_epochs=1), progress=False)
    events = []
    while (message := pubsub.get_message(timeout=0.5)) is not None:
        if message["type"] == "message":
            event = json.loads(message["data"])
            if event["run"] == "evt":
                events.append(event["event"])
    pubsub.close()
    assert events[0] == "start" and "epoch" in events and events[-1] == "exported"
