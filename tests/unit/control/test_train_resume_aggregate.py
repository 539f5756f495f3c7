"""`neckhead train --resume --aggregate N` in process continues an aggregation as the train queue does: the rounds an
earlier invocation finished with the same settings are reloaded, not rolled out and fine-tuned again."""

from __future__ import annotations

import shutil
from pathlib import Path

from neckhead.cli import main

FLAGS = ["--aggregate-scenarios", "1", "--aggregate-duration-s", "1", "--quiet"]


def _aggregate(data: Path, run: Path, rounds: int) -> int:
    return main(["train", "--data", str(data), "--out", str(run), "--resume", "--aggregate", str(rounds), *FLAGS])


def test_a_resumed_aggregation_reloads_the_rounds_already_done(
    tiny_data: Path, tiny_runs: dict[str, Path], tmp_path: Path
) -> None:
    run = tmp_path / "run"
    shutil.copytree(tiny_runs["sda"], run)
    assert _aggregate(tiny_data, run, 1) == 0
    round_1 = run / "aggregate" / "round-1" / "model.onnx"
    written = round_1.stat().st_mtime_ns
    assert _aggregate(tiny_data, run, 2) == 0
    assert round_1.stat().st_mtime_ns == written, "round 1 was redone instead of reloaded"
    assert (run / "aggregate" / "round-2" / "model.onnx").is_file()
    assert (run / "aggregated" / "model.onnx").is_file()
