"""The framework-free core of data generation: job identity, output checks, exactly-once shard effects."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from neckhead.biomech.model import NeckModel, builtin_model
from neckhead.biomech.registry import load_registered, neck6d_path
from neckhead.biomech.statics import StaticOptimizer, StaticsSettings
from neckhead.data import manifest as mf
from neckhead.data import shard as sf
from neckhead.data.grid import GRIDS, parse_grid
from neckhead.data.reader import Dataset
from neckhead.data.storage import Storage, StorageError
from neckhead.datagen.core import (
    DatagenError,
    JobSpec,
    ModelRef,
    ShardRunner,
    compute_shard,
    finalize,
    missing_shards,
    prepare_output,
    serial_run,
)
from neckhead.datagen.progress import SqliteProgress


@pytest.fixture(scope="module")
def model() -> NeckModel:
    return builtin_model()


def _spec(model: NeckModel, grid: str = "tiny") -> JobSpec:
    return JobSpec(parse_grid(grid), ModelRef.of(model, None, None, None), StaticsSettings())


def test_job_id_depends_on_content_not_on_the_models_path(model: NeckModel) -> None:
    spec = _spec(model)
    moved = replace(spec, model=replace(spec.model, mjcf="/elsewhere/model.xml"))
    assert spec.job_id == moved.job_id
    assert spec.job_id != _spec(model, "small").job_id
    assert spec.job_id != replace(spec, solver=StaticsSettings(feasibility_tol_nm=1e-5)).job_id


def test_job_spec_round_trips_through_its_manifest(model: NeckModel, tmp_path: Path) -> None:
    spec = _spec(model)
    manifest, created = prepare_output(Storage(str(tmp_path / "ds")), spec, model)
    assert created
    assert JobSpec.from_manifest(json.loads(json.dumps(manifest))) == spec


def test_prepare_output_reopens_the_same_job(model: NeckModel, tmp_path: Path) -> None:
    storage = Storage(str(tmp_path / "ds"))
    prepare_output(storage, _spec(model), model)
    _, created = prepare_output(storage, _spec(model), model)
    assert not created


def test_prepare_output_refuses_another_jobs_directory(model: NeckModel, tmp_path: Path) -> None:
    storage = Storage(str(tmp_path / "ds"))
    prepare_output(storage, _spec(model), model)
    with pytest.raises(DatagenError, match="another job's data"):
        prepare_output(storage, _spec(model, "head=-10:10:10,shoulders=0:0:1"), model)


def test_compute_shard_records_every_sample_in_order_with_balanced_activations(model: NeckModel) -> None:
    grid = GRIDS["tiny"]
    plan = grid.shard(5)
    opt = StaticOptimizer(model)
    records = compute_shard(opt, grid, plan)
    assert records["sample"].tolist() == list(range(plan.head_start * grid.n_tilts, plan.head_stop * grid.n_tilts))
    feasible = records[records["status"] == sf.STATUS_FEASIBLE]
    assert len(feasible) > 0.9 * len(records)
    for row in feasible[:: max(1, len(feasible) // 12)]:
        prob = opt.problem(row["qpos"], float(row["shoulder_pitch_rad"]), float(row["shoulder_roll_rad"]))
        assert np.max(np.abs(prob.E @ row["activations"] - prob.r)) < 1e-6


def test_serial_runs_are_byte_identical(model: NeckModel, tmp_path: Path) -> None:
    digests = []
    for name in ("a", "b"):
        storage = Storage(str(tmp_path / name))
        manifest, _ = prepare_output(storage, _spec(model), model)
        final = serial_run(storage, manifest, model)
        digests.append([s["sha256"] for s in final["shards"]])
        assert final["status"] == "complete"
    assert digests[0] == digests[1]
    assert (tmp_path / "a" / "manifest.json").read_bytes() == (tmp_path / "b" / "manifest.json").read_bytes()


def _runner_setup(model: NeckModel, tmp_path: Path) -> tuple[Storage, dict[str, object], SqliteProgress]:
    storage = Storage(str(tmp_path / "ds"))
    manifest, _ = prepare_output(storage, _spec(model), model)
    return storage, manifest, SqliteProgress(tmp_path / "progress.sqlite")


def test_runner_commits_a_shard_once_and_skips_it_when_redelivered(model: NeckModel, tmp_path: Path) -> None:
    storage, manifest, progress = _runner_setup(model, tmp_path)
    runner = ShardRunner(max_attempts=3, attempt_ttl_s=30.0, worker="test")
    first = runner.run(progress, storage.url, str(manifest["job_id"]), 2)
    mtime = (tmp_path / "ds" / "shards" / "shard-000002.npy").stat().st_mtime_ns
    again = runner.run(progress, storage.url, str(manifest["job_id"]), 2)
    assert (first["status"], again["status"]) == ("committed", "already committed")
    assert (tmp_path / "ds" / "shards" / "shard-000002.npy").stat().st_mtime_ns == mtime
    assert progress.snapshot(str(manifest["job_id"])).done == 1


def test_runner_dead_letters_a_shard_whose_attempts_are_exhausted(model: NeckModel, tmp_path: Path) -> None:
    storage, manifest, progress = _runner_setup(model, tmp_path)
    job_id = str(manifest["job_id"])
    for _ in range(2):  # two attempts whose worker died (no end_attempt, no commit)
        progress.begin_attempt(job_id, 4, "crashed", 30.0)
    out = ShardRunner(max_attempts=2, attempt_ttl_s=30.0, worker="test").run(progress, storage.url, job_id, 4)
    assert out["status"] == "dead-lettered"
    dead = mf.dead_letters(storage, job_id)
    assert dead[4]["attempts"] == 2
    assert dead[4]["reason"] == "attempts exhausted"
    final = finalize(storage, dict(manifest))
    assert [d["shard_id"] for d in final["dead_letters"]] == [4]
    assert 4 in [p.shard_id for p in missing_shards(storage, final)]


def test_runner_dead_letters_a_deterministic_error_at_once(model: NeckModel, tmp_path: Path) -> None:
    storage, manifest, progress = _runner_setup(model, tmp_path)
    job_id = str(manifest["job_id"])

    def broken(shard_id: int) -> None:
        raise RuntimeError(f"shard {shard_id} is cursed")

    out = ShardRunner(3, 30.0, "test", before_compute=broken).run(progress, storage.url, job_id, 1)
    assert out["status"] == "dead-lettered"
    assert "cursed" in mf.dead_letters(storage, job_id)[1]["error"]


def test_runner_reraises_storage_errors_so_the_queue_retries(model: NeckModel, tmp_path: Path) -> None:
    storage, manifest, progress = _runner_setup(model, tmp_path)
    job_id = str(manifest["job_id"])
    (tmp_path / "ds" / "shards").mkdir()
    (tmp_path / "ds" / "shards" / "shard-000003.npy").mkdir()  # the shard's name is taken by a directory
    with pytest.raises(StorageError):
        ShardRunner(3, 30.0, "test").run(progress, storage.url, job_id, 3)
    assert progress.last_error(job_id, 3) is not None
    assert 3 not in mf.dead_letters(storage, job_id)


def test_runner_refuses_a_task_whose_grid_coordinates_disagree_with_the_plan(model: NeckModel, tmp_path: Path) -> None:
    storage, manifest, progress = _runner_setup(model, tmp_path)
    job_id = str(manifest["job_id"])
    out = ShardRunner(3, 30.0, "test").run(progress, storage.url, job_id, 0, head_range=(0, 5))
    assert out["status"] == "dead-lettered"
    assert "plan says" in mf.dead_letters(storage, job_id)[0]["error"]


def test_worker_with_another_anatomy_dead_letters_with_the_reason(model: NeckModel, tmp_path: Path) -> None:
    storage = Storage(str(tmp_path / "ds"))
    spec = _spec(model)
    manifest, _ = prepare_output(storage, spec, model)
    doctored = dict(manifest)
    doctored["model"] = {**manifest["model"], "anatomy_hash": "0" * 64}
    mf.write_manifest(storage, doctored)
    progress = SqliteProgress(tmp_path / "progress.sqlite")
    out = ShardRunner(3, 30.0, "test").run(progress, storage.url, str(manifest["job_id"]), 0)
    assert out["status"] == "dead-lettered"
    assert "anatomy hash" in out["error"]


def test_bring_your_own_model_generates_a_dataset(tmp_path: Path) -> None:
    if not neck6d_path().is_file():
        pytest.fail(f"third-party reference model missing: {neck6d_path()}", pytrace=False)
    neck6d = load_registered("neck6d")
    spec = JobSpec(
        parse_grid("head=-60:20:20,shoulders=-10:10:10,shard=5"),
        ModelRef.of(neck6d, neck6d_path(), "skull", "spine"),
        StaticsSettings(),
    )
    storage = Storage(str(tmp_path / "ds"))
    manifest, _ = prepare_output(storage, spec, neck6d)
    final = serial_run(storage, manifest)  # the model is rebuilt from the manifest's path, as a worker would
    assert final["status"] == "complete"
    assert final["model"]["name"] == "neck6d" and final["model"]["n_muscles"] == 72
    totals = final["totals"]
    assert totals["feasible"] > 0
    assert totals["feasible"] + totals["infeasible"] + totals["unreachable"] == spec.grid.n_poses
    data = Dataset(str(tmp_path / "ds")).load(["activations", "yaw_rad"], statuses=("feasible",))
    assert data["activations"].shape[1] == 72 and np.isfinite(data["activations"]).all()


def test_a_gravity_axis_adds_its_field_and_solves_every_magnitude(model: NeckModel) -> None:
    grid = parse_grid("head=-50:50:25,shoulders=-25:25:25,shard=5,gravity_g=0.8:1.2:0.2")
    records = compute_shard(StaticOptimizer(model), grid, grid.shard(2))
    assert records.dtype.names is not None and records.dtype.names[-1] == "gravity_g"
    assert list(records["sample"]) == list(range(10 * 27, 15 * 27))
    assert sorted(set(records["gravity_g"])) == [0.8, 1.0, 1.2]
    one = records[records["gravity_g"] == 1.0]
    level = replace(grid, gravity_g=(1.0,))
    plain = compute_shard(StaticOptimizer(model), level, level.shard(2))
    assert "gravity_g" not in (plain.dtype.names or ()) and np.array_equal(one["tilt_index"], plain["tilt_index"])
    assert np.allclose(one["activations"], plain["activations"], atol=1e-5)


def test_a_grid_without_load_axes_keeps_the_shard_layout(model: NeckModel) -> None:
    assert sf.record_dtype(model.n_muscles, model.mj.nq, ()) == sf.record_dtype(model.n_muscles, model.mj.nq)
    records = compute_shard(StaticOptimizer(model), GRIDS["tiny"], GRIDS["tiny"].shard(0))
    assert records.dtype == sf.record_dtype(model.n_muscles, model.mj.nq)
