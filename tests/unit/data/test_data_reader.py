"""The dataset reader on a real `tiny` dataset: opening, memory-mapping, loading by status and split, verifying."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.data import Dataset, DatasetError, Storage
from neckhead.data import shard as shard_format
from neckhead.data.split import split_codes
from neckhead.datagen.core import JobSpec, prepare_output

SHARD0 = "shards/shard-000000.npy"


def edit_manifest(root: Path, **changes: Any) -> dict[str, Any]:
    path = root / "manifest.json"
    manifest: dict[str, Any] = json.loads(path.read_text())
    manifest.update(changes)
    path.write_text(json.dumps(manifest))
    return manifest


def manifest_of(root: Path) -> dict[str, Any]:
    manifest: dict[str, Any] = json.loads((root / "manifest.json").read_text())
    return manifest


def test_complete_dataset_opens_with_every_sample(tiny_dataset: Path) -> None:
    ds = Dataset(str(tiny_dataset))
    assert ds.complete
    assert ds.n_samples == 1089
    assert len(ds.shards) == 11
    assert ds.job_id == manifest_of(tiny_dataset)["job_id"]
    assert ds.grid.n_poses == 1089


def test_muscle_names_come_from_the_manifest(tiny_dataset: Path) -> None:
    ds = Dataset(str(tiny_dataset))
    assert ds.muscle_names == manifest_of(tiny_dataset)["model"]["muscle_names"]
    assert len(ds.muscle_names) == 72


def test_local_shards_are_memory_mapped(tiny_dataset: Path) -> None:
    ds = Dataset(str(tiny_dataset))
    records = ds.read_shard(ds.shards[0])
    assert isinstance(records, np.memmap)
    assert records.filename is not None and Path(records.filename) == tiny_dataset / SHARD0
    assert len(records) == 99


def test_read_shard_without_mmap_gives_the_same_rows_in_memory(tiny_dataset: Path) -> None:
    ds = Dataset(str(tiny_dataset))
    mapped = ds.read_shard(ds.shards[3])
    loaded = ds.read_shard(ds.shards[3], mmap=False)
    assert not isinstance(loaded, np.memmap)
    assert loaded.tobytes() == np.asarray(mapped).tobytes()


def test_shards_hold_every_sample_once_in_sample_order(tiny_dataset: Path) -> None:
    samples = np.concatenate([np.asarray(r["sample"]) for r in Dataset(str(tiny_dataset)).iter_shards()])
    np.testing.assert_array_equal(samples, np.arange(1089))


def test_shard_rows_carry_the_grid_angles_of_their_indices(tiny_dataset: Path) -> None:
    ds = Dataset(str(tiny_dataset))
    records = ds.read_shard(ds.shards[5])
    yaw, pitch = ds.grid.head_angles_rad(np.asarray(records["head_index"]))
    np.testing.assert_array_equal(records["yaw_rad"], yaw)
    np.testing.assert_array_equal(records["pitch_rad"], pitch)
    tilts = ds.grid.tilts_rad()[np.asarray(records["tilt_index"])]
    np.testing.assert_array_equal(records["shoulder_pitch_rad"], tilts[:, 0])
    np.testing.assert_array_equal(records["shoulder_roll_rad"], tilts[:, 1])


def test_load_keeps_only_feasible_rows_by_default(tiny_dataset: Path) -> None:
    ds = Dataset(str(tiny_dataset))
    totals = ds.manifest["totals"]
    assert totals["infeasible"] > 0  # otherwise this test could not tell the filter from no filter
    data = ds.load(["activations", "status"])
    assert set(data) == {"activations", "status"}
    assert len(data["status"]) == totals["feasible"] < ds.n_samples
    assert (data["status"] == shard_format.STATUS_FEASIBLE).all()
    assert data["activations"].shape == (totals["feasible"], 72)


def test_load_with_every_status_returns_every_sample(tiny_dataset: Path) -> None:
    data = Dataset(str(tiny_dataset)).load(["sample"], statuses=("feasible", "infeasible", "unreachable"))
    np.testing.assert_array_equal(data["sample"], np.arange(1089))


def test_load_of_one_status_returns_its_recorded_count(tiny_dataset: Path) -> None:
    ds = Dataset(str(tiny_dataset))
    data = ds.load(["status"], statuses=("infeasible",))
    assert len(data["status"]) == ds.manifest["totals"]["infeasible"]
    assert (data["status"] == shard_format.STATUS_INFEASIBLE).all()


def test_load_without_fields_returns_every_field(tiny_dataset: Path) -> None:
    data = Dataset(str(tiny_dataset)).load()
    assert tuple(data) == shard_format.record_dtype(72, 1).names
    assert len({len(v) for v in data.values()}) == 1


def test_loaded_arrays_are_in_memory_copies(tiny_dataset: Path) -> None:
    data = Dataset(str(tiny_dataset)).load(["residual_nm"])
    assert not isinstance(data["residual_nm"], np.memmap)
    assert data["residual_nm"].flags.writeable


def test_split_loads_add_up_to_the_feasible_total(tiny_dataset: Path) -> None:
    ds = Dataset(str(tiny_dataset))
    sizes = {name: len(ds.load(["sample"], split=name)["sample"]) for name in ("train", "val", "test")}
    assert sum(sizes.values()) == ds.manifest["totals"]["feasible"]
    assert all(size > 0 for size in sizes.values())
    assert sizes["train"] > sizes["val"]
    assert sizes["train"] > sizes["test"]


def test_split_loads_are_disjoint_by_head_pose_and_follow_the_split_rule(tiny_dataset: Path) -> None:
    ds = Dataset(str(tiny_dataset))
    heads = {name: ds.load(["head_index"], split=name)["head_index"] for name in ("train", "val", "test")}
    for code, name in enumerate(("train", "val", "test")):
        assert (split_codes(heads[name]) == code).all()
    assert not set(heads["train"].tolist()) & (set(heads["val"].tolist()) | set(heads["test"].tolist()))
    assert not set(heads["val"].tolist()) & set(heads["test"].tolist())


def test_unknown_field_raises_dataset_error(tiny_dataset: Path) -> None:
    with pytest.raises(DatasetError, match="unknown field 'torques'; fields: sample, head_index"):
        Dataset(str(tiny_dataset)).load(["activations", "torques"])


def test_unknown_split_raises_dataset_error(tiny_dataset: Path) -> None:
    with pytest.raises(DatasetError, match="unknown split 'validation'; choose train, val, test"):
        Dataset(str(tiny_dataset)).load(["sample"], split="validation")


def test_unknown_status_raises_dataset_error(tiny_dataset: Path) -> None:
    with pytest.raises(DatasetError, match=r"unknown status in \['feasible', 'solved'\]"):
        Dataset(str(tiny_dataset)).load(["sample"], statuses=("feasible", "solved"))


def test_verify_of_a_good_dataset_finds_no_problems(tiny_dataset: Path) -> None:
    assert Dataset(str(tiny_dataset)).verify() == []


def test_verify_reports_a_corrupted_shard(dataset_copy: Path) -> None:
    path = dataset_copy / SHARD0
    data = bytearray(path.read_bytes())
    data[-5] ^= 0x01
    path.write_bytes(bytes(data))
    assert Dataset(str(dataset_copy)).verify() == ["shard-000000: sha256 mismatch"]


def test_verify_reports_a_missing_shard_file(dataset_copy: Path) -> None:
    (dataset_copy / "shards" / "shard-000007.npy").unlink()
    assert Dataset(str(dataset_copy)).verify() == ["shard-000007: file missing"]


def test_verify_reports_a_row_count_that_disagrees_with_the_record(dataset_copy: Path) -> None:
    short = np.load(dataset_copy / SHARD0)[:-9]
    data = shard_format.encode(short)
    (dataset_copy / SHARD0).write_bytes(data)
    manifest = manifest_of(dataset_copy)
    manifest["shards"][0]["sha256"] = shard_format.sha256(data)
    edit_manifest(dataset_copy, shards=manifest["shards"])
    assert Dataset(str(dataset_copy)).verify() == ["shard-000000: 90 rows, record says 99"]


def test_directory_without_a_manifest_raises_dataset_error(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="not a neckhead dataset"):
        Dataset(str(tmp_path))


def test_planned_dataset_raises_dataset_error(tmp_path: Path, neck_model: NeckModel, tiny_spec: JobSpec) -> None:
    prepare_output(Storage(tmp_path / "ds"), tiny_spec, neck_model)
    with pytest.raises(DatasetError, match=r"dataset is planned \(0 of 11 shards\).*datagen resume"):
        Dataset(str(tmp_path / "ds"))


def test_planned_dataset_opens_empty_with_allow_incomplete(
    tmp_path: Path, neck_model: NeckModel, tiny_spec: JobSpec
) -> None:
    prepare_output(Storage(tmp_path / "ds"), tiny_spec, neck_model)
    ds = Dataset(str(tmp_path / "ds"), allow_incomplete=True)
    assert not ds.complete
    assert ds.shards == []
    assert ds.n_samples == 0


def test_incomplete_dataset_raises_dataset_error(dataset_copy: Path) -> None:
    (dataset_copy / "shards" / "shard-000003.json").unlink()
    edit_manifest(dataset_copy, status="incomplete")
    with pytest.raises(DatasetError, match=r"dataset is incomplete \(10 of 11 shards\)"):
        Dataset(str(dataset_copy))


def test_incomplete_dataset_with_allow_incomplete_reads_the_committed_shards(dataset_copy: Path) -> None:
    (dataset_copy / "shards" / "shard-000003.json").unlink()
    edit_manifest(dataset_copy, status="incomplete")
    ds = Dataset(str(dataset_copy), allow_incomplete=True)
    assert not ds.complete
    assert [rec["shard_id"] for rec in ds.shards] == [0, 1, 2, 4, 5, 6, 7, 8, 9, 10]
    assert ds.n_samples == 1089 - 99
    samples = ds.load(["sample"], statuses=("feasible", "infeasible", "unreachable"))["sample"]
    assert not np.isin(np.arange(3 * 99, 4 * 99), samples).any()
    assert len(samples) == 1089 - 99


def test_dataset_on_memory_storage_reads_the_same_data_without_mmap(tiny_dataset: Path, memory_url: str) -> None:
    storage = Storage(memory_url)
    for path in sorted(tiny_dataset.rglob("*")):
        if path.is_file():
            storage.write_atomic(path.relative_to(tiny_dataset).as_posix(), path.read_bytes())
    remote, local = Dataset(memory_url), Dataset(str(tiny_dataset))
    assert remote.complete
    assert remote.n_samples == 1089
    assert not isinstance(remote.read_shard(remote.shards[0]), np.memmap)
    assert remote.verify() == []
    np.testing.assert_array_equal(
        remote.load(["activations"], split="val")["activations"],
        local.load(["activations"], split="val")["activations"],
    )
