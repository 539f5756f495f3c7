"""`neckhead eval`: metrics JSON + plot for a good run; a clear message and exit 2 for bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from neckhead.cli import main


def _eval(controller: str | Path, scenario: str | Path, out: Path, *flags: str) -> int:
    """`neckhead eval --controller C --scenario S --out OUT FLAGS...`, in process: its exit status."""
    return main(["eval", "--controller", str(controller), "--scenario", str(scenario), "--out", str(out), *flags])


def test_eval_writes_metrics_and_a_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "m.json"
    assert _eval("reflex", "tilt_back_25", out, "--dt-s", "0.002") == 0
    metrics = json.loads(out.read_text())
    assert metrics["scenario"] == "tilt_back_25" and metrics["loop"]["physics_dt_s"] == 0.002
    assert out.with_suffix(".png").is_file()
    assert "head error RMS" in capsys.readouterr().out


def test_eval_of_a_trained_model_runs_in_process(tmp_path: Path, tiny_runs: dict[str, Path]) -> None:
    out = tmp_path / "m.json"
    assert _eval(tiny_runs["sda"], "gaze_steps_40", out, "--dt-s", "0.002") == 0
    assert json.loads(out.read_text())["controller"]["arch"] == "sda"


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('{"name": "x", "duration_s": 2, "target": {"keys": [[0, 1, 0, 0.2]]}}', "shoulders"),
        (
            '{"name": "x", "duration_s": 2, "speed": 1, "target": {"keys": [[0, 1, 0, 0.2]]}, '
            '"shoulders": {"keys": [[0, 0, 0]]}}',
            "speed",
        ),
        (
            '{"name": "x", "duration_s": 2, "target": {"keys": [[1, 1, 0, 0.2], [0.5, 1, 0, 0.2]]}, '
            '"shoulders": {"keys": [[0, 0, 0]]}}',
            "target.keys[1][0]",
        ),
        (
            '{"name": "x", "duration_s": 2, "target": {"keys": [[0, NaN, 0, 0.2]]}, '
            '"shoulders": {"keys": [[0, 0, 0]]}}',
            "target.keys[0][1]",
        ),
        (
            '{"name": "x", "duration_s": 2, "target": {"keys": [[0, 0.1, 0, 0.17]]}, '
            '"shoulders": {"keys": [[0, 0, 0]]}}',
            "head",
        ),
    ],
)
def test_eval_refuses_a_bad_scenario_file_naming_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, needle: str
) -> None:
    path = tmp_path / "bad.json"
    path.write_text(text)
    assert _eval("oracle", path, tmp_path / "m.json") == 2
    err = capsys.readouterr().err
    assert err.startswith("neckhead: error:") and needle in err, err
    assert not (tmp_path / "m.json").exists()


def test_eval_refuses_a_model_of_another_anatomy(
    tmp_path: Path, tiny_runs: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    other = tmp_path / "other"
    shutil.copytree(tiny_runs["sda"], other)
    card = json.loads((other / "model.json").read_text())
    card["anatomy_hash"] = "f" * 64
    (other / "model.json").write_text(json.dumps(card))
    assert _eval(other, "level_doll_orbit", tmp_path / "m.json") == 2
    assert "anatomy_hash" in capsys.readouterr().err


def test_eval_of_an_unknown_library_scenario_lists_the_library(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _eval("oracle", "no_such", tmp_path / "m.json") == 2
    assert "level_doll_orbit" in capsys.readouterr().err


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_eval_record_writes_the_sessions_table_with_every_column_filled(tmp_path: Path, suffix: str) -> None:
    from neckhead.biomech.names import MUSCLES
    from neckhead.simulation.recording import read_recording, recording_columns

    record = tmp_path / f"run{suffix}"
    assert _eval("oracle", "tilt_left_25", tmp_path / "m.json", "--record", str(record)) == 0
    table = read_recording(record.read_bytes(), "parquet" if suffix == ".parquet" else "csv")
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert table.columns == recording_columns(MUSCLES)
    assert table.rows == round(metrics["duration_s"] * 100) + 1  # every control tick and the initial state
    assert bool(np.all(np.isfinite(table.data)))
    assert float(np.max(table.column(MUSCLES[0]))) > 0.0
    assert abs(float(np.median(table.column("shoulder_roll_deg")))) > 20.0  # tilted left 25 degrees


def test_eval_record_refuses_an_unknown_format_before_running(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _eval("oracle", "tilt_left_25", tmp_path / "m.json", "--record", str(tmp_path / "run.xlsx")) == 2
    assert "--record" in capsys.readouterr().err and list(tmp_path.iterdir()) == []
