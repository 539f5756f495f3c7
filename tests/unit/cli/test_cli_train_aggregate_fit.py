"""`neckhead train --aggregate N --submit` sends the rollouts fitted to the model and the dataset, as the in-process
run uses them: the model's scenario range factor, the dataset grid's shoulder range and --aggregate-wagon."""

from __future__ import annotations

from pathlib import Path

import pytest

from neckhead.biomech.model import NeckModel
from neckhead.biomech.registry import neck6d_path
from neckhead.cli import main
from neckhead.trainer_service.runs import SqliteRuns


@pytest.fixture(autouse=True)
def _embedded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("NECKHEAD_BROKER_URL", "NECKHEAD_ENV"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("NECKHEAD_EMBEDDED_DIR", str(tmp_path / "emb"))


def _submitted_aggregate(tmp_path: Path, tiny_data: Path, *extra: str) -> dict[str, object]:
    argv = ["train", "--data", str(tiny_data), "--out", str(tmp_path / "r1"), "--submit", "--detach"]
    assert main([*argv, "--aggregate", "1", *extra]) == 0
    record = SqliteRuns(tmp_path / "emb" / "train.sqlite").get("r1")
    assert record is not None
    aggregate: dict[str, object] = record["aggregate"]
    return aggregate


def test_a_submitted_aggregation_of_a_smaller_model_carries_its_range_factor(
    tmp_path: Path, tiny_data: Path, neck6d: NeckModel
) -> None:
    model_args = ["--mjcf", str(neck6d_path()), "--head-body", "skull", "--base-body", "spine"]
    aggregate = _submitted_aggregate(tmp_path, tiny_data, *model_args)
    assert aggregate["range_factor"] == 0.55  # neck6d's registered scenario factor (was 1.0: the full range)
    assert aggregate["max_tilt_deg"] == 35.0  # the tiny grid's ±25° over 0.55, capped at the scenarios' ±35° (was 25)


def test_aggregate_wagon_asks_for_rollouts_on_a_moving_wagon(tmp_path: Path, tiny_data: Path) -> None:
    assert _submitted_aggregate(tmp_path, tiny_data, "--aggregate-wagon")["wagon"] is True


def test_without_aggregate_wagon_the_rollouts_keep_the_base_still(tmp_path: Path, tiny_data: Path) -> None:
    assert _submitted_aggregate(tmp_path, tiny_data)["wagon"] is False


def test_the_edge_tilt_tone_and_push_flags_reach_the_request(tmp_path: Path, tiny_data: Path) -> None:
    flags = ["--aggregate-edge-tilts", "--aggregate-tones", "0,0.5,1", "--aggregate-pushes", "2"]
    aggregate = _submitted_aggregate(tmp_path, tiny_data, *flags)
    assert aggregate["edge_tilts"] is True and aggregate["pushes_per_scenario"] == 2
    assert list(aggregate["tones"]) == [0.0, 0.5, 1.0]  # type: ignore[call-overload]


@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--aggregate-tones", "0,1.5"], "--aggregate-tones: each tone must be in [0, 1]"),
        (["--aggregate-tones", "low"], "--aggregate-tones: want a comma list"),
        (["--aggregate-pushes", "9", "--aggregate-duration-s", "4"], "--aggregate-pushes: pushes_per_scenario"),
    ],
)
def test_bad_aggregation_flags_are_one_error_line_before_anything_is_sent(
    tmp_path: Path, tiny_data: Path, capsys: pytest.CaptureFixture[str], flags: list[str], needle: str
) -> None:
    argv = ["train", "--data", str(tiny_data), "--out", str(tmp_path / "r1"), "--submit", "--aggregate", "1"]
    assert main([*argv, *flags]) == 2
    err = capsys.readouterr().err
    assert err.startswith("neckhead: error: ") and err.count("\n") == 1 and needle in err, err
    db = tmp_path / "emb" / "train.sqlite"
    assert not db.exists() or SqliteRuns(db).records() == []
