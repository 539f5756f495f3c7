"""neckhead.atomic: all or nothing, no temporaries left behind, unique temporaries, no mixed files."""

from __future__ import annotations

import os
import stat
import threading
from pathlib import Path

import pytest

from neckhead import atomic
from neckhead.atomic import TMP_MARK, atomic_write, temp_name_prefix, write_bytes_atomic, write_text_atomic


def test_write_bytes_creates_the_file_with_exact_bytes_and_readable_permissions(tmp_path: Path) -> None:
    target = tmp_path / "model.json"
    write_bytes_atomic(target, b"\x00payload\xff")
    assert target.read_bytes() == b"\x00payload\xff"
    assert stat.S_IMODE(target.stat().st_mode) == atomic.DEFAULT_MODE
    assert os.listdir(tmp_path) == ["model.json"]


def test_write_text_replaces_the_previous_version(tmp_path: Path) -> None:
    target = tmp_path / "metrics.json"
    write_text_atomic(target, "old contents, longer than the new\n")
    write_text_atomic(target, "néw\n")
    assert target.read_text(encoding="utf-8") == "néw\n"
    assert os.listdir(tmp_path) == ["metrics.json"]


def test_make_parents_creates_missing_directories_and_without_it_the_write_fails(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        write_bytes_atomic(tmp_path / "a" / "b" / "f", b"1")
    write_bytes_atomic(tmp_path / "a" / "b" / "f", b"1", make_parents=True, fsync=False)
    assert (tmp_path / "a" / "b" / "f").read_bytes() == b"1"


@pytest.mark.parametrize("exc", [OSError("disk full"), KeyboardInterrupt()])
def test_a_failure_mid_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path: Path, exc: BaseException) -> None:
    target = tmp_path / "checkpoint.pt"
    target.write_bytes(b"previous version")
    with pytest.raises(type(exc)), atomic_write(target) as fh:
        fh.write(b"half of the new ")
        raise exc
    assert target.read_bytes() == b"previous version"
    assert os.listdir(tmp_path) == ["checkpoint.pt"]


def test_a_failing_rename_leaves_no_temporary(tmp_path: Path) -> None:
    (tmp_path / "target").mkdir()  # os.replace of a file onto a directory fails
    with pytest.raises(OSError):
        write_bytes_atomic(tmp_path / "target", b"x")
    assert os.listdir(tmp_path) == ["target"]


def test_temporary_names_are_unique_and_marked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[str] = []
    real_replace = os.replace

    def spy(src: str, dst: str) -> None:
        seen.append(os.path.basename(src))
        real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", spy)
    for i in range(20):
        write_bytes_atomic(tmp_path / "f", str(i).encode(), fsync=False)
    assert len(set(seen)) == 20
    assert all(name.startswith(temp_name_prefix(tmp_path / "f")) and TMP_MARK in name for name in seen)
    with atomic_write(tmp_path / "f") as a, atomic_write(tmp_path / "f") as b:  # two at once, side by side
        assert a.name != b.name
        a.write(b"a")
        b.write(b"b")
    assert (tmp_path / "f").read_bytes() in (b"a", b"b")


def test_concurrent_writers_of_one_path_never_produce_a_mixed_file(tmp_path: Path) -> None:
    target = tmp_path / "shared.bin"
    size = 256 * 1024
    payloads = [bytes([i]) * size for i in range(8)]
    torn: list[bytes] = []
    stop = threading.Event()

    def writer(payload: bytes) -> None:
        for _ in range(15):
            write_bytes_atomic(target, payload, fsync=False)

    def reader() -> None:
        while not stop.is_set():
            try:
                data = target.read_bytes()
            except FileNotFoundError:
                continue
            if data not in payloads:
                torn.append(data[:16])

    watcher = threading.Thread(target=reader)
    watcher.start()
    threads = [threading.Thread(target=writer, args=(p,)) for p in payloads]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    stop.set()
    watcher.join()
    assert not torn
    assert target.read_bytes() in payloads
    assert os.listdir(tmp_path) == ["shared.bin"]
