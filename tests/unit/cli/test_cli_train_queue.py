"""`neckhead train --submit | follow | cancel` and `neckhead worker --queue train`: bad input is one error line,
exit 2, before anything is sent (the embedded broker in a temporary directory; no worker needed)."""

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


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["train"], "train needs --data and --out"),
        (["train", "--data", "{tiny}", "--out", "{tmp}/r1", "--detach"], "--detach and --broker go with --submit"),
        (
            [
                "train",
                "--data",
                "{tiny}",
                "--out",
                "{tmp}/r1",
                "--submit",
                "--aggregate",
                "1",
                "--aggregate-duration-s=700",
            ],
            "--aggregate-duration-s: ",
        ),
        (
            ["train", "--data", "{tiny}", "--out", "{tmp}/r1", "--submit", "--aggregate", "1", "--mjcf", "{tmp}/m.xml"],
            "--mjcf needs --head-body",
        ),
        (["train", "--data", "{tiny}", "--out", "{tmp}/r 1", "--submit"], "invalid run id"),
        (["train", "--data", "{tiny}", "--out", "{tmp}/r1", "--submit", "--broker", "amqp://h/0"], "redis://"),
        (["train", "--data", "{tmp}/nope", "--out", "{tmp}/r1", "--submit"], "not a neckhead dataset"),
        (["train", "cancel", "../x"], "invalid run id"),
        (["train", "cancel", "nope"], "no run 'nope'"),
        (["train", "follow", "nope"], "no run 'nope'"),
    ],
)
def test_bad_train_queue_input_is_one_line_and_sends_nothing(
    args: list[str], needle: str, tmp_path: Path, tiny_data: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [a.replace("{tiny}", str(tiny_data)).replace("{tmp}", str(tmp_path)) for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("neckhead: error: ") and err.count("\n") == 1 and needle in err, err
    db = tmp_path / "emb" / "train.sqlite"
    assert not db.exists() or SqliteRuns(db).records() == []
    assert not (tmp_path / "r1").exists()


def test_submit_detach_then_cancel_on_the_embedded_queue(
    tmp_path: Path, tiny_data: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r1"
    assert (
        main(
            [
                "train",
                "--data",
                str(tiny_data),
                "--out",
                str(out),
                "--submit",
                "--detach",
                "--arch",
                "shallow",
                "--finetune-max-epochs",
                "2",
            ]
        )
        == 0
    )
    assert '"status": "queued"' in capsys.readouterr().out
    record = SqliteRuns(tmp_path / "emb" / "train.sqlite").get("r1")
    assert record is not None and record["config"]["arch"] == "shallow" and record["run_dir"] == str(out.resolve())
    assert main(["train", "--data", str(tiny_data), "--out", str(out), "--submit", "--detach"]) == 2
    assert "already queued" in capsys.readouterr().err
    assert main(["train", "cancel", "r1"]) == 0
    assert SqliteRuns(tmp_path / "emb" / "train.sqlite").cancel_requested("r1")


def test_train_worker_check_fails_without_a_heartbeat(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["worker", "--queue", "train", "--check"]) == 1
    assert "0 train pool process(es)" in capsys.readouterr().out


def test_submit_with_aggregate_sends_the_rounds_with_the_run(
    tmp_path: Path, tiny_data: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r2"
    argv = ["train", "--data", str(tiny_data), "--out", str(out), "--submit", "--detach", "--aggregate", "2"]
    assert main([*argv, "--aggregate-scenarios", "3", "--aggregate-duration-s", "4", "--seed", "5"]) == 0
    record = SqliteRuns(tmp_path / "emb" / "train.sqlite").get("r2")
    assert record is not None
    aggregate = record["aggregate"]
    assert (aggregate["rounds"], aggregate["scenarios_per_round"], aggregate["scenario_duration_s"]) == (2, 3, 4.0)
    assert aggregate["seed"] == 5 and aggregate["model"] is None


def test_following_a_run_prints_each_aggregation_round_in_one_line() -> None:
    from neckhead.cli.train import _round_line

    event = {
        "event": "aggregate_round",
        "round": 2,
        "rounds": 3,
        "reloaded": True,
        "new_states": 100,
        "total_states": 200,
        "rollout_head_error_rms_deg": 0.5512,
        "heldout_states_mse": None,
        "eta_s": 12.3,
    }
    line = _round_line("r1", event)
    assert line == (
        "run r1 aggregate round 2/3 (reloaded): 100 new states (200 in all), rollout head error RMS 0.55 deg, "
        "held-out states MSE n/a, eta<=12s"
    )


def test_the_summary_of_an_aggregated_run_gives_both_test_rmses(tmp_path: Path) -> None:
    import json

    from neckhead.cli.train import _run_summary

    (tmp_path / "aggregated").mkdir()
    (tmp_path / "metrics.json").write_text(json.dumps({"test_rmse": 0.12}))
    (tmp_path / "aggregated" / "metrics.json").write_text(json.dumps({"test_rmse": 0.11}))
    record = {"status": "done", "aggregation": {"rounds": 2}, "model": str(tmp_path / "aggregated")}
    out = _run_summary("r1", tmp_path, record)
    assert (out["test_rmse"], out["aggregated_test_rmse"], out["aggregation"]) == (0.12, 0.11, {"rounds": 2})
