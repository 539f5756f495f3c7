"""Chaos on the train queue: SIGKILL the train worker mid-run (after a checkpoint); a new worker gets the run
redelivered by Redis, resumes it from the last checkpoint and ends with the weights of an unbroken run."""

from __future__ import annotations

from pathlib import Path

import torch
from svc_helpers import TINY_TRAIN, Proc, RedisServer, clean_env, epochs_logged, wait_for

from neckhead.trainer.config import preset_config
from neckhead.trainer.run import train_run
from neckhead.trainer_service.runs import runs_store
from neckhead.trainer_service.settings import TrainServiceSettings
from neckhead.trainer_service.spec import RunRequest
from neckhead.trainer_service.submit import submit_run

LIMITS = {
    "NECKHEAD_TRAIN_SOFT_TIME_LIMIT_S": "30",
    "NECKHEAD_TRAIN_TIME_LIMIT_S": "33",
    "NECKHEAD_TRAIN_VISIBILITY_TIMEOUT_S": "36",
    "NECKHEAD_UNACKED_RESTORE_INTERVAL_S": "1",
    "NECKHEAD_HEARTBEAT_S": "0.5",
}
"""A short visibility timeout (a redelivery within a minute), still above the hard limit as the settings demand."""


def test_sigkill_of_the_train_worker_mid_run_resumes_to_the_weights_of_an_unbroken_run(
    tmp_path: Path, tiny: Path, private_redis: RedisServer
) -> None:
    cfg = preset_config("sda", "fast", **TINY_TRAIN)
    reference = train_run(str(tiny), tmp_path / "reference", cfg, progress=False, verify_data=False)
    settings = TrainServiceSettings(
        broker_url=private_redis.url,
        train_soft_time_limit_s=30,
        train_time_limit_s=33,
        train_visibility_timeout_s=36,
        unacked_restore_interval_s=1,
    )
    env = clean_env(NECKHEAD_BROKER_URL=private_redis.url, NECKHEAD_EMBEDDED_DIR=str(tmp_path / "emb"), **LIMITS)
    worker = Proc(["worker", "--queue", "train", "--loglevel", "WARNING"], env, tmp_path / "worker1.log")
    run_dir = tmp_path / "shared" / "chaos-run"
    second: Proc | None = None
    try:
        submit_run(settings, RunRequest(run_dir=str(run_dir), data=str(tiny), config=cfg.to_dict(), verify_data=False))
        wait_for(
            lambda: epochs_logged(run_dir) >= 4 and (run_dir / "checkpoint.pt").is_file(),
            120,
            "four epochs and a checkpoint",
        )
        worker.kill()  # the worker and its pool process, mid-run, with the task unacknowledged
        assert not (run_dir / "model.onnx").exists(), "killed too late: the run had finished"
        store = runs_store(settings)
        assert store.get("chaos-run")["status"] == "running"  # type: ignore[index]
        second = Proc(["worker", "--queue", "train", "--loglevel", "WARNING"], env, tmp_path / "worker2.log")
        record = wait_for(
            lambda: (r := store.get("chaos-run")) and r["status"] in ("done", "failed") and r,
            180,
            "the redelivered run to finish",
        )
    finally:
        worker.kill()
        if second is not None:
            second.stop()
    assert record["status"] == "done", (record, second.text() if second else "")
    assert record["attempts"] == 2 and record["resumed"] is True
    a = torch.load(tmp_path / "reference" / "checkpoint.pt", weights_only=True)
    b = torch.load(run_dir / "checkpoint.pt", weights_only=True)
    for key, tensor in a["model"].items():
        assert torch.equal(tensor, b["model"][key]), key
    assert (run_dir / "model.onnx").read_bytes() == (reference.run_dir / "model.onnx").read_bytes()
