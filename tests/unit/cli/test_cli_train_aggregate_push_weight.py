"""`neckhead train --aggregate N` with the push-transient flags (issue 16 §2): forward pushes, the transient's
weight in the fine-tune and the static share reach the train queue's request, and bad values are one error line."""

from __future__ import annotations

from pathlib import Path

import pytest

from neckhead.cli import main
from neckhead.trainer_service.runs import SqliteRuns


@pytest.fixture(autouse=True)
def _embedded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("NECKHEAD_BROKER_URL", "NECKHEAD_ENV"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("NECKHEAD_EMBEDDED_DIR", str(tmp_path / "emb"))


def _argv(tmp_path: Path, tiny_data: Path) -> list[str]:
    return ["train", "--data", str(tiny_data), "--out", str(tmp_path / "r1"), "--submit", "--aggregate", "1"]


def test_the_push_transient_flags_reach_the_request(tmp_path: Path, tiny_data: Path) -> None:
    flags = ["--aggregate-pushes", "2", "--aggregate-push-forward", "0.5", "--aggregate-push-weight", "10"]
    assert main([*_argv(tmp_path, tiny_data), "--detach", *flags, "--aggregate-static-fraction", "0.3"]) == 0
    record = SqliteRuns(tmp_path / "emb" / "train.sqlite").get("r1")
    assert record is not None
    aggregate = record["aggregate"]
    assert aggregate["push_forward_share"] == 0.5 and aggregate["push_state_weight"] == 10.0
    assert aggregate["static_fraction"] == 0.3


def test_the_fine_tune_epochs_flag_reaches_the_request(tmp_path: Path, tiny_data: Path) -> None:
    assert main([*_argv(tmp_path, tiny_data), "--detach", "--aggregate-epochs", "18"]) == 0
    record = SqliteRuns(tmp_path / "emb" / "train.sqlite").get("r1")
    assert record is not None
    assert record["aggregate"]["epochs"] == 18


def test_without_the_flags_the_request_keeps_the_old_defaults(tmp_path: Path, tiny_data: Path) -> None:
    assert main([*_argv(tmp_path, tiny_data), "--detach"]) == 0
    record = SqliteRuns(tmp_path / "emb" / "train.sqlite").get("r1")
    assert record is not None
    aggregate = record["aggregate"]
    assert (aggregate["push_forward_share"], aggregate["push_state_weight"], aggregate["static_fraction"]) == (
        0.0,
        1.0,
        0.5,
    )
    assert aggregate["epochs"] == 6


@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--aggregate-push-forward", "1.5"], "--aggregate-push-forward: "),
        (["--aggregate-push-weight", "0.5"], "--aggregate-push-weight: "),
        (["--aggregate-static-fraction", "1"], "--aggregate-static-fraction: "),
        (["--aggregate-push-weight", "nan"], "--aggregate-push-weight: must be finite"),
        (["--aggregate-epochs", "0"], "--aggregate-epochs: "),
    ],
)
def test_bad_push_transient_flags_are_one_error_line_before_anything_is_sent(
    tmp_path: Path, tiny_data: Path, capsys: pytest.CaptureFixture[str], flags: list[str], needle: str
) -> None:
    assert main([*_argv(tmp_path, tiny_data), *flags]) == 2
    err = capsys.readouterr().err
    assert err.startswith("neckhead: error: ") and err.count("\n") == 1 and needle in err, err
    db = tmp_path / "emb" / "train.sqlite"
    assert not db.exists() or SqliteRuns(db).records() == []
