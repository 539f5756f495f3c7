"""Dataset storage: atomic writes that leave no temporaries and never a partial file, listing, probes, memory://."""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import pytest

from neckhead.data import Storage, StorageError
from neckhead.data.storage import TMP_MARK

PAYLOAD = bytes(range(256)) * 17 + b"\x00tail"


def all_names(root: Path) -> list[str]:
    return sorted(p.name for p in root.rglob("*"))


def test_write_atomic_creates_the_file_with_exact_bytes(tmp_path: Path) -> None:
    Storage(tmp_path).write_atomic("a/b/data.bin", PAYLOAD)
    assert (tmp_path / "a" / "b" / "data.bin").read_bytes() == PAYLOAD


def test_write_atomic_leaves_no_temporaries(tmp_path: Path) -> None:
    storage = Storage(tmp_path)
    storage.write_atomic("shards/x.npy", PAYLOAD)
    storage.write_atomic("shards/x.npy", b"again")
    assert not [n for n in all_names(tmp_path) if TMP_MARK in n]
    assert os.listdir(tmp_path / "shards") == ["x.npy"]


def test_write_atomic_replaces_the_previous_version(tmp_path: Path) -> None:
    storage = Storage(tmp_path)
    storage.write_atomic("f.json", b"old contents, longer than the new")
    storage.write_atomic("f.json", b"new")
    assert storage.read_bytes("f.json") == b"new"


def test_write_atomic_without_fsync_writes_the_same_bytes(tmp_path: Path) -> None:
    Storage(tmp_path, fsync=False).write_atomic("f.bin", PAYLOAD)
    assert (tmp_path / "f.bin").read_bytes() == PAYLOAD


def test_write_atomic_of_empty_bytes_creates_an_empty_file(tmp_path: Path) -> None:
    Storage(tmp_path).write_atomic("empty", b"")
    assert (tmp_path / "empty").read_bytes() == b""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_FSIZE / SIGXFSZ semantics of Linux")
def test_failing_write_raises_storage_error_and_keeps_the_previous_version(tmp_path: Path) -> None:
    import resource

    storage = Storage(tmp_path)
    storage.write_atomic("shard.npy", b"previous version")
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    old_handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (1024, hard))  # binds root too: the write fails with EFBIG midway
    try:
        with pytest.raises(StorageError, match="cannot write"):
            storage.write_atomic("shard.npy", b"x" * 8192)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, old_handler)
    assert (tmp_path / "shard.npy").read_bytes() == b"previous version"
    assert os.listdir(tmp_path) == ["shard.npy"]


def test_write_onto_a_directory_raises_storage_error_and_keeps_it_intact(tmp_path: Path) -> None:
    (tmp_path / "target").mkdir()
    (tmp_path / "target" / "inside").write_bytes(b"keep me")
    with pytest.raises(StorageError, match="cannot write"):
        Storage(tmp_path).write_atomic("target", PAYLOAD)
    assert (tmp_path / "target" / "inside").read_bytes() == b"keep me"
    assert os.listdir(tmp_path) == ["target"]


def test_write_under_a_regular_file_raises_storage_error(tmp_path: Path) -> None:
    (tmp_path / "plain").write_bytes(b"not a directory")
    with pytest.raises(StorageError, match="cannot write"):
        Storage(tmp_path / "plain").write_atomic("shard.npy", PAYLOAD)
    assert (tmp_path / "plain").read_bytes() == b"not a directory"


def test_list_hides_temporaries_and_is_sorted(tmp_path: Path) -> None:
    (tmp_path / "d").mkdir()
    for name in ("shard-000002.npy", "shard-000000.json", f".shard-000001.npy{TMP_MARK}abc", "shard-000001.npy"):
        (tmp_path / "d" / name).write_bytes(b"")
    assert Storage(tmp_path).list("d") == ["shard-000000.json", "shard-000001.npy", "shard-000002.npy"]


def test_list_of_a_missing_prefix_is_empty(tmp_path: Path) -> None:
    assert Storage(tmp_path).list("nowhere") == []


def test_exists_and_delete(tmp_path: Path) -> None:
    storage = Storage(tmp_path)
    storage.write_atomic("f", b"1")
    assert storage.exists("f")
    storage.delete("f")
    assert not storage.exists("f")
    assert not (tmp_path / "f").exists()


def test_delete_of_a_missing_file_is_a_no_op(tmp_path: Path) -> None:
    Storage(tmp_path).delete("never-written")
    assert os.listdir(tmp_path) == []


def test_read_bytes_of_a_missing_file_raises_file_not_found(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        Storage(tmp_path).read_bytes("missing.json")


def test_local_storage_is_local_and_maps_paths_below_its_root(tmp_path: Path) -> None:
    storage = Storage(tmp_path)
    assert storage.is_local
    assert storage.local_path("shards/a.npy") == tmp_path / "shards" / "a.npy"
    assert storage.path("") == str(tmp_path)


def test_makedirs_creates_nested_directories(tmp_path: Path) -> None:
    Storage(tmp_path).makedirs("a/b/c")
    assert (tmp_path / "a" / "b" / "c").is_dir()


def test_check_writable_passes_and_leaves_no_probe(tmp_path: Path) -> None:
    Storage(tmp_path / "new").check_writable()
    assert (tmp_path / "new").is_dir()
    assert os.listdir(tmp_path / "new") == []


def test_check_writable_below_a_regular_file_raises_storage_error(tmp_path: Path) -> None:
    (tmp_path / "plain").write_bytes(b"")
    with pytest.raises(StorageError, match="cannot create"):
        Storage(tmp_path / "plain" / "dataset").check_writable()


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root ignores directory permissions")
def test_check_writable_on_a_read_only_directory_raises_storage_error(tmp_path: Path) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        with pytest.raises(StorageError, match="cannot write"):
            Storage(locked).check_writable()
        assert os.listdir(locked) == []
    finally:
        locked.chmod(0o755)


def test_free_bytes_is_an_int_for_a_local_directory(tmp_path: Path) -> None:
    free = Storage(tmp_path).free_bytes()
    assert isinstance(free, int)
    assert free > 0


def test_free_bytes_of_a_not_yet_created_directory_uses_its_existing_parent(tmp_path: Path) -> None:
    free = Storage(tmp_path / "not" / "yet").free_bytes()
    assert isinstance(free, int)
    assert free > 0


def test_unknown_protocol_raises_storage_error() -> None:
    with pytest.raises(StorageError, match="cannot open storage"):
        Storage("nosuchprotocol://bucket/data")


def test_memory_storage_round_trips_bytes(memory_url: str) -> None:
    storage = Storage(memory_url)
    storage.write_atomic("shards/shard-000000.npy", PAYLOAD)
    assert storage.exists("shards/shard-000000.npy")
    assert storage.read_bytes("shards/shard-000000.npy") == PAYLOAD


def test_memory_storage_is_not_local(memory_url: str) -> None:
    storage = Storage(memory_url)
    assert not storage.is_local
    assert storage.local_path("manifest.json") is None
    assert storage.free_bytes() is None


def test_memory_storage_lists_sorted_names_without_temporaries(memory_url: str) -> None:
    storage = Storage(memory_url)
    for name in ("b.json", "a.json", f".c.json{TMP_MARK}0"):
        storage.write_atomic(f"shards/{name}", b"{}")
    assert storage.list("shards") == ["a.json", "b.json"]


def test_memory_storage_overwrite_and_delete(memory_url: str) -> None:
    storage = Storage(memory_url)
    storage.write_atomic("f", b"old")
    storage.write_atomic("f", b"new")
    assert storage.read_bytes("f") == b"new"
    storage.delete("f")
    assert not storage.exists("f")


def test_memory_storage_check_writable_leaves_nothing_behind(memory_url: str) -> None:
    storage = Storage(memory_url)
    storage.check_writable()
    assert storage.list("") == []


def test_memory_storages_at_different_paths_are_separate(memory_url: str) -> None:
    Storage(memory_url + "/one").write_atomic("f", b"1")
    assert not Storage(memory_url + "/two").exists("f")


def test_remove_temporaries_deletes_only_interrupted_writes(tmp_path: Path) -> None:
    storage = Storage(str(tmp_path))
    storage.write_atomic("shards/a.npy", b"kept")
    (tmp_path / "shards" / ".b.npy.tmp-0123abcd").write_bytes(b"half a shard")
    assert storage.remove_temporaries("shards") == 1
    assert sorted(p.name for p in (tmp_path / "shards").iterdir()) == ["a.npy"]
