"""The manifest and the per-shard commit records: strict reading, and which records count as commits."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from neckhead.data import Storage
from neckhead.data import manifest as mf

JOB = "0123456789abcdef"
OTHER_JOB = "fedcba9876543210"


def write_record(root: Path, prefix: str, shard_id: int, job_id: str = JOB, **extra: Any) -> dict[str, Any]:
    record = {"job_id": job_id, "shard_id": shard_id, "name": f"shard-{shard_id:06d}", **extra}
    path = root / prefix / f"shard-{shard_id:06d}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(mf.dumps(record))
    return record


def test_path_helpers_follow_the_documented_layout() -> None:
    assert mf.shard_file("shard-000123") == "shards/shard-000123.npy"
    assert mf.shard_record_file("shard-000123") == "shards/shard-000123.json"
    assert mf.dead_letter_file("shard-000123") == "deadletter/shard-000123.json"


def test_dumps_is_indented_json_with_a_trailing_newline_in_insertion_order() -> None:
    data = mf.dumps({"z": 1, "a": [1, 2]})
    assert data.endswith(b"}\n")
    assert list(json.loads(data)) == ["z", "a"]
    assert data == mf.dumps({"z": 1, "a": [1, 2]})
    assert b'\n  "z": 1' in data


def test_write_then_read_manifest_round_trips(tmp_path: Path) -> None:
    storage = Storage(tmp_path)
    manifest = {"format": mf.FORMAT, "job_id": JOB, "status": "planned", "shards": []}
    mf.write_manifest(storage, manifest)
    assert mf.read_manifest(storage) == manifest


def test_read_manifest_of_a_directory_without_one_raises_manifest_error(tmp_path: Path) -> None:
    with pytest.raises(mf.ManifestError, match=r"no manifest\.json .*not a neckhead dataset"):
        mf.read_manifest(Storage(tmp_path))


def test_read_manifest_of_invalid_json_raises_manifest_error(tmp_path: Path) -> None:
    (tmp_path / "manifest.json").write_text('{"format": "neckhead.dataset/1",')
    with pytest.raises(mf.ManifestError, match="not valid JSON"):
        mf.read_manifest(Storage(tmp_path))


def test_read_manifest_of_non_utf8_bytes_raises_manifest_error(tmp_path: Path) -> None:
    (tmp_path / "manifest.json").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(mf.ManifestError, match="not valid JSON"):
        mf.read_manifest(Storage(tmp_path))


@pytest.mark.parametrize("fmt", ["neckhead.dataset/2", "other", None])
def test_read_manifest_with_the_wrong_format_raises_manifest_error(tmp_path: Path, fmt: str | None) -> None:
    (tmp_path / "manifest.json").write_text(json.dumps({"format": fmt, "job_id": JOB}))
    with pytest.raises(mf.ManifestError, match=r"expected 'neckhead\.dataset/1'"):
        mf.read_manifest(Storage(tmp_path))


def test_read_manifest_without_a_format_field_raises_manifest_error(tmp_path: Path) -> None:
    (tmp_path / "manifest.json").write_text(json.dumps({"job_id": JOB}))
    with pytest.raises(mf.ManifestError, match="format None"):
        mf.read_manifest(Storage(tmp_path))


def test_read_manifest_that_is_not_a_json_object_raises_manifest_error(tmp_path: Path) -> None:
    (tmp_path / "manifest.json").write_text("[1, 2, 3]")
    with pytest.raises(mf.ManifestError):
        mf.read_manifest(Storage(tmp_path))


def test_manifest_error_is_a_value_error() -> None:
    assert issubclass(mf.ManifestError, ValueError)


def test_committed_shards_of_empty_storage_is_empty(tmp_path: Path) -> None:
    assert mf.committed_shards(Storage(tmp_path), JOB) == {}


def test_committed_shards_returns_this_jobs_records_by_shard_id(tmp_path: Path) -> None:
    first = write_record(tmp_path, "shards", 0, poses=9)
    third = write_record(tmp_path, "shards", 2, poses=9)
    assert mf.committed_shards(Storage(tmp_path), JOB) == {0: first, 2: third}


def test_committed_shards_ignores_records_of_another_job(tmp_path: Path) -> None:
    mine = write_record(tmp_path, "shards", 0)
    write_record(tmp_path, "shards", 1, job_id=OTHER_JOB)
    assert mf.committed_shards(Storage(tmp_path), JOB) == {0: mine}
    assert set(mf.committed_shards(Storage(tmp_path), OTHER_JOB)) == {1}


@pytest.mark.parametrize(
    "content",
    [b'{"job_id": "0123456789abcdef", "shard_id": 1', b"", b"\xff\xfe\xfa"],
    ids=["truncated-json", "empty", "not-utf8"],
)
def test_committed_shards_ignores_unreadable_records(tmp_path: Path, content: bytes) -> None:
    mine = write_record(tmp_path, "shards", 0)
    (tmp_path / "shards" / "shard-000001.json").write_bytes(content)
    assert mf.committed_shards(Storage(tmp_path), JOB) == {0: mine}


def test_committed_shards_ignores_shard_data_and_temporary_files(tmp_path: Path) -> None:
    mine = write_record(tmp_path, "shards", 0)
    (tmp_path / "shards" / "shard-000000.npy").write_bytes(b"data")
    (tmp_path / "shards" / ".shard-000001.json.tmp-123").write_bytes(mf.dumps({"job_id": JOB, "shard_id": 1}))
    assert mf.committed_shards(Storage(tmp_path), JOB) == {0: mine}


def test_committed_shards_uses_the_known_records_without_reading_them_again(tmp_path: Path) -> None:
    write_record(tmp_path, "shards", 0)
    (tmp_path / "shards" / "shard-000001.json").write_bytes(b"corrupt: would be skipped if read")
    sentinel: dict[str, Any] = {"sentinel": object()}
    known = {1: sentinel}
    out = mf.committed_shards(Storage(tmp_path), JOB, known=known)
    assert out[1] is sentinel
    assert set(out) == {0, 1}


def test_committed_shards_reads_records_missing_from_the_known_cache(tmp_path: Path) -> None:
    write_record(tmp_path, "shards", 0)
    new = write_record(tmp_path, "shards", 1)
    sentinel: dict[str, Any] = {"sentinel": True}
    out = mf.committed_shards(Storage(tmp_path), JOB, known={0: sentinel})
    assert out == {0: sentinel, 1: new}


def test_committed_shards_drops_known_records_whose_file_is_gone(tmp_path: Path) -> None:
    kept = write_record(tmp_path, "shards", 0)
    out = mf.committed_shards(Storage(tmp_path), JOB, known={0: kept, 5: {"sentinel": True}})
    assert out == {0: kept}


def test_committed_shards_ignores_a_record_that_is_not_a_json_object(tmp_path: Path) -> None:
    mine = write_record(tmp_path, "shards", 0)
    (tmp_path / "shards" / "shard-000001.json").write_text("[1, 2]")
    assert mf.committed_shards(Storage(tmp_path), JOB) == {0: mine}


def test_dead_letters_reads_this_jobs_dead_letter_records(tmp_path: Path) -> None:
    dead = write_record(tmp_path, "deadletter", 4, reason="error")
    write_record(tmp_path, "deadletter", 5, job_id=OTHER_JOB)
    write_record(tmp_path, "shards", 0)
    assert mf.dead_letters(Storage(tmp_path), JOB) == {4: dead}


def test_committed_shards_of_a_real_dataset_match_its_manifest(tiny_dataset: Path) -> None:
    storage = Storage(tiny_dataset)
    manifest = mf.read_manifest(storage)
    done = mf.committed_shards(storage, manifest["job_id"])
    assert sorted(done) == list(range(11))
    assert [{k: v for k, v in done[i].items() if k != "job_id"} for i in sorted(done)] == manifest["shards"]


def test_committed_shards_of_a_real_dataset_are_empty_for_another_job(tiny_dataset: Path) -> None:
    assert mf.committed_shards(Storage(tiny_dataset), OTHER_JOB) == {}


def test_committed_shards_works_on_memory_storage(memory_url: str) -> None:
    storage = Storage(memory_url)
    record = {"job_id": JOB, "shard_id": 3, "name": "shard-000003"}
    storage.write_atomic(mf.shard_record_file("shard-000003"), mf.dumps(record))
    storage.write_atomic(mf.shard_record_file("shard-000004"), b"{broken")
    assert mf.committed_shards(storage, JOB) == {3: record}
