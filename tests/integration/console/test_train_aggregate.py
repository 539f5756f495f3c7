"""Aggregation (DAgger rounds) as a run on the train queue, with a real Redis and real train workers: it trains and
aggregates, registers the aggregated model, stops after a round when cancelled and continues on resubmission, and a
worker SIGKILLed mid-aggregation is redelivered and ends with the model an unbroken aggregation makes."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from svc_helpers import TINY_TRAIN, Proc, RedisServer, clean_env, wait_for

from neckhead.trainer_service.runs import Runs, runs_store
from neckhead.trainer_service.settings import TrainServiceSettings
from neckhead.trainer_service.spec import RunRequest
from neckhead.trainer_service.submit import cancel_run, submit_run

TINY_AGGREGATE: dict[str, Any] = {
    "scenarios_per_round": 1,
    "scenario_duration_s": 1.0,
    "epochs": 1,
    "heldout_scenarios": 0,
}
"""Rounds of ~1.5 s (one 1 s rollout, one fine-tuning epoch): long enough to act between rounds."""

LIMITS = {
    "NECKHEAD_TRAIN_SOFT_TIME_LIMIT_S": "30",
    "NECKHEAD_TRAIN_TIME_LIMIT_S": "33",
    "NECKHEAD_TRAIN_VISIBILITY_TIMEOUT_S": "36",
    "NECKHEAD_UNACKED_RESTORE_INTERVAL_S": "1",
    "NECKHEAD_HEARTBEAT_S": "0.5",
}
"""A short visibility timeout, still above the hard limit as the settings demand: a SIGKILLed worker's task is
redelivered about half a minute after it was taken, which is what the chaos test waits for."""


def _settings(redis: RedisServer) -> TrainServiceSettings:
    return TrainServiceSettings(
        broker_url=redis.url,
        train_soft_time_limit_s=30,
        train_time_limit_s=33,
        train_visibility_timeout_s=36,
        unacked_restore_interval_s=1,
    )


def _worker(tmp_path: Path, redis: RedisServer, name: str) -> Proc:
    env = clean_env(NECKHEAD_BROKER_URL=redis.url, NECKHEAD_EMBEDDED_DIR=str(tmp_path / "emb"), **LIMITS)
    return Proc(["worker", "--queue", "train", "--loglevel", "WARNING"], env, tmp_path / f"{name}.log")


def _events(run_dir: Path, kind: str) -> list[dict[str, Any]]:
    path = run_dir / "progress.jsonl"
    if not path.is_file():
        return []
    events = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return [e for e in events if e.get("event") == kind]


def _final(store: Runs, run_id: str, timeout_s: float = 180) -> dict[str, Any]:
    record: dict[str, Any] = wait_for(
        lambda: (r := store.get(run_id)) and r["status"] in ("done", "failed", "cancelled") and r,
        timeout_s,
        f"run {run_id} to end",
    )
    return record


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory, tiny: Path) -> Path:
    """A finished tiny static run (copied per test: aggregation writes into the run directory)."""
    from neckhead.trainer.config import preset_config
    from neckhead.trainer.run import train_run

    run_dir = tmp_path_factory.mktemp("agg-static") / "static"
    train_run(str(tiny), run_dir, preset_config("sda", "fast", **TINY_TRAIN), progress=False, verify_data=False)
    return run_dir


def test_a_submitted_run_with_aggregate_trains_then_aggregates_and_registers_the_aggregated_model(
    tmp_path: Path, tiny: Path, private_redis: RedisServer
) -> None:
    from neckhead.modelcard.registry import Registry
    from neckhead.trainer.config import preset_config

    settings = _settings(private_redis)
    run_dir = tmp_path / "shared" / "agg-run"
    cfg = preset_config("sda", "fast", **TINY_TRAIN)
    request = RunRequest(
        run_dir=str(run_dir),
        data=str(tiny),
        config=cfg.to_dict(),
        verify_data=False,
        register_dir=str(tmp_path / "registry"),
        register_name="agg",
        aggregate={"rounds": 2, **TINY_AGGREGATE},
    )
    worker = _worker(tmp_path, private_redis, "worker")
    try:
        submit_run(settings, request)
        record = _final(runs_store(settings), "agg-run")
    finally:
        worker.stop()
    assert record["status"] == "done", (record, worker.text())
    assert record["model"] == str(run_dir / "aggregated")
    assert record["aggregation"]["rounds"] == 2
    assert [e["round"] for e in _events(run_dir, "aggregate_round")] == [1, 2]
    assert _events(run_dir, "epoch"), "the training epochs are in the same run's events"
    assert record["registered"] == "agg@v1"
    card = Registry(tmp_path / "registry").versions("agg")[0].card
    assert len(card["training"]["aggregation"]) == 2


def test_sigkill_mid_aggregation_is_redelivered_and_ends_with_the_model_of_an_unbroken_aggregation(
    tmp_path: Path, tiny: Path, trained: Path, private_redis: RedisServer
) -> None:
    from neckhead.biomech.model import load_model
    from neckhead.control.aggregate import AggregateSettings, aggregate

    reference = tmp_path / "reference"
    shutil.copytree(trained, reference)
    aggregate(reference, str(tiny), load_model(), AggregateSettings(rounds=2, **TINY_AGGREGATE), log=lambda _: None)
    run_dir = tmp_path / "shared" / "chaos-agg"
    shutil.copytree(trained, run_dir)
    settings = _settings(private_redis)
    store = runs_store(settings)
    request = RunRequest(
        run_dir=str(run_dir), data=str(tiny), config={}, verify_data=False, aggregate={"rounds": 2, **TINY_AGGREGATE}
    )  # killed in round 2: the redelivery reloads round 1 and runs round 2
    worker = _worker(tmp_path, private_redis, "worker1")
    second: Proc | None = None
    try:
        submit_run(settings, request, store)
        wait_for(lambda: _events(run_dir, "aggregate_round"), 120, "the first aggregation round", poll_s=0.05)
        worker.kill()  # mid-aggregation, the task unacknowledged
        assert not (run_dir / "aggregated").exists(), "killed too late: the aggregation had finished"
        assert store.get("chaos-agg")["status"] == "running"  # type: ignore[index]
        second = _worker(tmp_path, private_redis, "worker2")
        record = _final(store, "chaos-agg")
    finally:
        worker.kill()
        if second is not None:
            second.stop()
    assert record["status"] == "done", (record, second.text() if second else "")
    assert record["attempts"] == 2
    rounds = _events(run_dir, "aggregate_round")
    assert any(e["round"] == 1 and e["reloaded"] for e in rounds), "the redelivery reloaded round 1, not redone it"
    ours = (run_dir / "aggregated" / "model.onnx").read_bytes()
    assert ours == (reference / "aggregated" / "model.onnx").read_bytes()


def test_a_cancelled_aggregation_stops_after_a_round_and_a_resubmission_continues_from_it(
    tmp_path: Path, tiny: Path, trained: Path, private_redis: RedisServer
) -> None:
    run_dir = tmp_path / "shared" / "cancel-agg"
    shutil.copytree(trained, run_dir)
    settings = _settings(private_redis)
    store = runs_store(settings)
    request = RunRequest(
        run_dir=str(run_dir), data=str(tiny), config={}, verify_data=False, aggregate={"rounds": 3, **TINY_AGGREGATE}
    )
    worker = _worker(tmp_path, private_redis, "worker")
    try:
        submit_run(settings, request, store)
        wait_for(lambda: (r := store.get("cancel-agg")) and r["status"] == "running", 60, "the aggregation to start")
        cancel_run(settings, "cancel-agg", store)
        cancelled = _final(store, "cancel-agg")
        assert cancelled["status"] == "cancelled", (cancelled, worker.text())
        assert not (run_dir / "aggregated").exists()
        kept = sorted(p.name for p in (run_dir / "aggregate").iterdir())
        assert kept and "round-3" not in kept
        first_model = (run_dir / "aggregate" / "round-1" / "model.onnx").stat().st_mtime_ns
        submit_run(settings, request, store)
        record = _final(store, "cancel-agg")
    finally:
        worker.stop()
    assert record["status"] == "done", (record, worker.text())
    assert (run_dir / "aggregate" / "round-1" / "model.onnx").stat().st_mtime_ns == first_model
    assert len(_events(run_dir, "aggregated")) == 1
