"""The farm end to end: real Celery workers on Redis and on the embedded transport, the CLI's errors, resume."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from farm_helpers import CHAOS_GRID, RedisServer, dataset_files, farm_settings, job_spec

from neckhead.biomech.model import NeckModel
from neckhead.biomech.statics import StaticOptimizer
from neckhead.data.grid import parse_grid
from neckhead.data.storage import Storage
from neckhead.datagen.coordinator import LocalWorkers, resume_job, run_job
from neckhead.datagen.core import DatagenError, commit_shard, compute_shard, prepare_output
from neckhead.datagen.progress import progress_store


def _cli(args: list[str], settings_env: dict[str, str], timeout_s: float = 120) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
    env.update(settings_env)
    return subprocess.run(
        [sys.executable, "-m", "neckhead.cli", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )


def test_redis_farm_writes_the_serial_runs_bytes(
    tmp_path: Path, session_redis: RedisServer, model: NeckModel, serial_tiny: dict[str, bytes]
) -> None:
    settings = farm_settings(tmp_path, session_redis.url)
    report = run_job(job_spec(model, "tiny"), model, str(tmp_path / "ds"), settings, workers=2, show_progress=False)
    assert report.status == "complete"
    assert dataset_files(tmp_path / "ds") == serial_tiny


def test_embedded_farm_needs_no_server_and_writes_the_same_bytes(
    tmp_path: Path, model: NeckModel, serial_tiny: dict[str, bytes]
) -> None:
    settings = farm_settings(tmp_path, None)
    result = _cli(
        ["datagen", "--grid", "tiny", "--out", str(tmp_path / "ds"), "--workers", "2", "--json"], settings.env()
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["broker"] == "embedded"
    assert report["poses_computed"] == 1089
    assert dataset_files(tmp_path / "ds") == serial_tiny


def test_datagen_shows_a_progress_bar(tmp_path: Path, session_redis: RedisServer) -> None:
    settings = farm_settings(tmp_path, session_redis.url)
    result = _cli(["datagen", "--grid", "tiny", "--out", str(tmp_path / "ds"), "--workers", "1"], settings.env())
    assert result.returncode == 0, result.stderr
    assert "datagen tiny" in result.stderr and "100%" in result.stderr
    assert "complete: 11/11 shards" in result.stdout


@pytest.mark.parametrize(
    ("grid", "message"),
    [
        ("huge", "unknown grid 'huge'"),
        ("head=-50:50:0", "step must be positive"),
        ("head=-50:50:3", "whole number of steps"),
        ("shoulders=-60:60:5", "leaves ±45°"),
        ("elbow=-5:5:1", "bad grid item"),
    ],
)
def test_bad_grid_fails_before_anything_is_written(tmp_path: Path, grid: str, message: str) -> None:
    result = _cli(["datagen", "--grid", grid, "--out", str(tmp_path / "ds")], farm_settings(tmp_path, None).env())
    assert result.returncode == 2
    assert message in result.stderr
    assert not (tmp_path / "ds").exists()


def test_unreachable_broker_fails_within_seconds_naming_the_url(tmp_path: Path) -> None:
    url = "redis://127.0.0.1:9/0"  # discard port: nothing listens
    t0 = time.monotonic()
    result = _cli(
        ["datagen", "--grid", "tiny", "--out", str(tmp_path / "ds"), "--broker", url],
        farm_settings(tmp_path, None).env(),
        timeout_s=30,
    )
    assert time.monotonic() - t0 < 15
    assert result.returncode == 2
    assert "cannot reach the broker at redis://127.0.0.1:9/0" in result.stderr
    assert not (tmp_path / "ds").exists()


def test_directory_of_another_job_is_refused_and_left_intact(
    tmp_path: Path, session_redis: RedisServer, model: NeckModel
) -> None:
    settings = farm_settings(tmp_path, session_redis.url)
    out = tmp_path / "ds"
    run_job(job_spec(model, "tiny"), model, str(out), settings, workers=1, show_progress=False)
    before = dataset_files(out)
    result = _cli(["datagen", "--grid", "head=-20:20:10,shoulders=0:0:1", "--out", str(out)], settings.env())
    assert result.returncode == 2
    assert "holds another job's data" in result.stderr
    assert dataset_files(out) == before


def test_non_dataset_directory_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    result = _cli(["datagen", "--grid", "tiny", "--out", str(out)], farm_settings(tmp_path, None).env())
    assert result.returncode == 2
    assert "not empty and not a neckhead dataset" in result.stderr
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_unwritable_storage_fails_before_queueing(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a file, not a directory")
    result = _cli(["datagen", "--grid", "tiny", "--out", str(blocker / "ds")], farm_settings(tmp_path, None).env())
    assert result.returncode == 2
    assert "neckhead: error:" in result.stderr and str(blocker) in result.stderr


def test_grid_larger_than_the_free_space_is_refused(
    tmp_path: Path, session_redis: RedisServer, model: NeckModel
) -> None:
    grid = parse_grid("head=-50:50:0.25,shoulders=-25:25:2.5,shard=400")
    need = grid.n_poses * 1479
    if shutil.disk_usage(tmp_path).free > need:
        pytest.skip(f"this disk has more than {need / 1e9:.0f} GB free")
    with pytest.raises(DatagenError, match="GB free"):
        run_job(
            job_spec(model, grid),
            model,
            str(tmp_path / "ds"),
            farm_settings(tmp_path, session_redis.url),
            workers=0,
            show_progress=False,
        )


def _partial_dataset(root: Path, model: NeckModel, grid: str, shard_ids: list[int]) -> None:
    spec = job_spec(model, grid)
    storage = Storage(str(root))
    prepare_output(storage, spec, model)
    opt = StaticOptimizer(model)
    for shard_id in shard_ids:
        plan = spec.grid.shard(shard_id)
        commit_shard(storage, spec.job_id, plan, compute_shard(opt, spec.grid, plan))


def test_status_reports_what_storage_holds(tmp_path: Path, session_redis: RedisServer, model: NeckModel) -> None:
    _partial_dataset(tmp_path / "ds", model, "tiny", [0, 4, 7])
    result = _cli(
        ["datagen", "status", str(tmp_path / "ds"), "--json"], farm_settings(tmp_path, session_redis.url).env()
    )
    assert result.returncode == 0, result.stderr
    status = json.loads(result.stdout)
    assert status["shards_committed"] == 3
    assert status["poses_committed"] == 3 * 99
    assert status["missing_shards"] == [1, 2, 3, 5, 6, 8, 9, 10]
    assert "running" in status["farm"]


def test_resume_computes_exactly_the_missing_shards(
    tmp_path: Path, session_redis: RedisServer, model: NeckModel, serial_tiny: dict[str, bytes]
) -> None:
    out = tmp_path / "ds"
    _partial_dataset(out, model, "tiny", [0, 4, 7])
    kept = {name: (out / "shards" / name).stat().st_mtime_ns for name in ("shard-000000.npy", "shard-000004.npy")}
    report = resume_job(str(out), farm_settings(tmp_path, session_redis.url), workers=2, show_progress=False)
    assert report.status == "complete"
    assert report.poses_computed == 8 * 99
    assert {name: (out / "shards" / name).stat().st_mtime_ns for name in kept} == kept
    assert dataset_files(out) == serial_tiny


def test_datagen_again_on_a_finished_job_computes_nothing(
    tmp_path: Path, session_redis: RedisServer, model: NeckModel
) -> None:
    settings = farm_settings(tmp_path, session_redis.url)
    spec = job_spec(model, "tiny")
    run_job(spec, model, str(tmp_path / "ds"), settings, workers=1, show_progress=False)
    again = run_job(spec, model, str(tmp_path / "ds"), settings, workers=1, show_progress=False)
    assert again.status == "complete"
    assert again.poses_computed == 0


def test_chaos_grid_has_enough_shards_to_interrupt() -> None:
    grid = parse_grid(CHAOS_GRID)
    assert len(grid.shards()) >= 40


def test_worker_health_check_sees_only_live_pool_processes(tmp_path: Path, session_redis: RedisServer) -> None:
    settings = farm_settings(tmp_path, session_redis.url, heartbeat_s=0.3)
    local = LocalWorkers(settings, 2, tmp_path / "worker.log").start()
    try:
        local.wait_ready(progress_store(settings))
        healthy = _cli(["worker", "--check"], settings.env())
    finally:
        local.stop()
    assert healthy.returncode == 0 and "2 pool process(es)" in healthy.stdout
    time.sleep(1.0)  # three heartbeat periods: the stopped pool's entries expire
    assert _cli(["worker", "--check"], settings.env()).returncode == 1
