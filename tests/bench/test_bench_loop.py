"""`neckhead bench loop` on a short stretch: every row measured over its repeats, the profile finds MuJoCo's steps,
the check is judged from the measured medians, and a bad flag stops it before any work."""

from __future__ import annotations

from pathlib import Path

import pytest

from neckhead.bench.loop import TARGET_RTF, oracle_factory, run_loop_bench
from neckhead.bench.report import FAIL, PASS
from neckhead.biomech.model import NeckModel, builtin_model
from neckhead.cli import main


@pytest.fixture(scope="module")
def neck72() -> NeckModel:
    return builtin_model()


def test_the_loop_bench_reports_each_rows_rtf_over_its_repeats_and_splits_a_step(neck72: NeckModel) -> None:
    result = run_loop_bench(neck72, [("oracle", oracle_factory)], scenarios=("wagon_ride",), repeats=3, seconds=0.2)
    (row,) = result["rows"]
    assert row["rtf"]["runs"] == 3 and len(row["rtf"]["values"]) == 3 and not row["collapsed"]
    assert row["rtf"]["min"] <= row["rtf"]["median"] <= row["rtf"]["max"]
    pieces = row["profile_us_per_step"]
    assert pieces["mujoco mj_step1"] > 0 and pieces["mujoco mj_step2"] > 0
    assert pieces["eyes (oculomotor + eye joints)"] > 0 and pieces["base drive"] > 0
    assert result["mujoco_floor"]["us_per_step_median"] > 0
    expected = PASS if row["rtf"]["median"] >= TARGET_RTF else FAIL
    assert result["acceptance"]["rtf_at_least_5"]["status"] == expected == result["acceptance"]["verdict"]


def test_bench_loop_refuses_an_unknown_scenario_with_exit_2_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "loop.json"
    assert main(["bench", "loop", "--out", str(out), "--scenario", "no_such_scenario"]) == 2
    assert "no_such_scenario" in capsys.readouterr().err and not out.exists()
