"""`bench sim` end to end on the smallest real run: the oracle and the reflex alone on one library scenario."""

from __future__ import annotations

from pathlib import Path

from neckhead.bench.report import NOT_MEASURED
from neckhead.bench.sim import run_bench


def test_bench_sim_runs_the_reference_controllers_and_judges_what_it_measured(tmp_path: Path) -> None:
    out = tmp_path / "sim.json"
    report = run_bench(out, sda=None, state=None, shallow=None, scenario_refs=["pursuit_10"], workers=2, dt2ms=False)
    assert [(r["controller"], r["scenario"]) for r in report["rows"]] == [
        ("oracle", "pursuit_10"),
        ("reflex_only", "pursuit_10"),
    ]
    assert all(r["gaze_all_rms_deg"] is not None and not r["collapsed"] for r in report["rows"])
    checks = report["acceptance"]
    # no deep controller ran: its checks are not measured, the gaze check included (the model has eyes)
    assert checks["deep_gaze_on_pursuit_within_targets"]["status"] == NOT_MEASURED
    assert checks["verdict"] == NOT_MEASURED
    assert Path(report["plot"]).is_file() and "pursuit_10" in report["table_markdown"]
