"""`bench tone` on the real model, shortened: the push deflects the head, tone 1 halves the forward push's peak, tone
0 is bit-identical to a scenario without tone, and the JSON and plot are written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from neckhead.bench.tone import ToneBenchConfig, run_tone_bench
from neckhead.biomech.model import NeckModel, builtin_model
from neckhead.cli import main


@pytest.fixture(scope="module")
def neck72() -> NeckModel:
    return builtin_model()


def test_a_short_push_run_passes_its_checks_and_writes_a_plot(neck72: NeckModel, tmp_path: Path) -> None:
    cfg = ToneBenchConfig(
        directions=("forward",), hold_s=0.3, after_s=1.0, sway_hold_s=1.5, sway_from_s=0.5, plot=tmp_path / "tone.png"
    )
    result = run_tone_bench(neck72, cfg, progress=lambda _line: None)
    json.dumps(result, allow_nan=False)
    peaks = {r["tone"]: r["peak_deflection_deg"] for r in result["rows"]}
    assert peaks[0.0] > 2.0  # a real push, not a nudge below the 1° recovery band
    assert peaks[0.0] > peaks[0.5] > peaks[1.0]
    assert [h["tone"] for h in result["holds"]] == [0.0, 0.5, 1.0]  # the oracle holds still: holds_still passes
    assert result["acceptance"]["verdict"] == "pass", result["acceptance"]
    assert (tmp_path / "tone.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    ("flags", "needle"),
    [(["--impulse-ns", "0"], "--impulse-ns"), (["--push-ms", "0.1"], "shorter than one physics step")],
)
def test_bad_push_flags_fail_in_one_line_before_any_push(
    flags: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["bench", "tone", "--out", str(tmp_path / "t.json"), *flags])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith("neckhead: error: ") and needle in err, err
    assert not (tmp_path / "t.json").exists()


def test_a_second_controller_is_pushed_beside_the_oracle_and_judged_on_its_own(
    neck72: NeckModel, tmp_path: Path
) -> None:
    cfg = ToneBenchConfig(
        directions=("forward",),
        hold_s=0.2,
        after_s=0.3,
        sway_hold_s=0.7,
        sway_from_s=0.1,
        controllers=(("oracle", "oracle"), ("reflex", "reflex")),
        plot=tmp_path / "two.png",
    )
    result = run_tone_bench(neck72, cfg, progress=lambda _line: None)
    assert {r["controller"] for r in result["rows"]} == {"oracle", "reflex"}
    judged = {row["controller"] for row in result["acceptance"]["tone1_halves_peak_deflection"]["rows"]}
    assert judged == {"oracle", "reflex"}
    assert (tmp_path / "two.png").is_file()
