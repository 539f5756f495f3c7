"""`neckhead bench base` on a short stretch of the wagon paths: computed torque tracks, the alternatives lag."""

from __future__ import annotations

from pathlib import Path

from neckhead.bench.base_drive import run_base_drive_bench
from neckhead.bench.report import PASS


def test_computed_torque_tracks_the_wagon_while_servos_and_a_weld_lag(tmp_path: Path) -> None:
    report = run_base_drive_bench(tmp_path / "base.json", duration_s=1.3, repeats=1)  # braking starts at 1 s
    rows = {(r["method"], r["scenario"]): r for r in report["rows"]}
    assert report["acceptance"]["verdict"] == PASS and Path(report["plot"]).is_file()
    ours = rows[("computed_torque", "wagon_braking")]
    assert ours["stable"] and ours["max_error_mm"] < 1e-3
    for method in ("position_servo_25hz", "position_servo_100hz", "weld_mocap_timeconst_2ms"):
        assert rows[(method, "wagon_braking")]["max_error_mm"] > 100 * ours["max_error_mm"]
