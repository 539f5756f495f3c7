"""`bench s3`'s byte comparison and its bad input (the run itself: out/bench/s3.json, docs/stack.md)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from neckhead.bench.s3 import _files


def test_the_comparison_reads_every_file_but_the_run_records(tmp_path: Path) -> None:
    (tmp_path / "shards").mkdir()
    (tmp_path / "runs").mkdir()
    (tmp_path / "manifest.json").write_bytes(b"{}")
    (tmp_path / "shards" / "shard-000000.npy").write_bytes(b"\x00\x01")
    (tmp_path / "runs" / "20261217-abc.json").write_bytes(b"timings")
    assert _files(str(tmp_path)) == {"manifest.json": b"{}", "shards/shard-000000.npy": b"\x00\x01"}


def test_a_bad_grid_is_one_error_line_before_anything_starts(tmp_path: Path) -> None:
    out = tmp_path / "s3.json"
    r = subprocess.run(
        [sys.executable, "-m", "neckhead.cli", "bench", "s3", "--out", str(out), "--grid", "no-such-grid"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("neckhead: error: --grid: "), r.stderr
    assert not out.exists() and not out.with_suffix(".work").exists()
