"""bench sim's issue-15 table: a line per scenario, a column per controller, RMS / p95 / max, and who collapsed."""

from __future__ import annotations

from typing import Any

from neckhead.bench.sim import matrix


def _row(controller: str, scenario: str, rms: float, **kw: Any) -> dict[str, Any]:
    return {
        "controller": controller,
        "scenario": scenario,
        "head_rms_deg": rms,
        "head_p95_deg": 2 * rms,
        "head_max_deg": 3 * rms,
        "collapsed": False,
        "collapse_time_s": None,
        **kw,
    }


def test_the_matrix_has_a_line_per_scenario_and_a_column_per_controller_in_run_order() -> None:
    rows = [_row("oracle", "a", 1.0), _row("reflex_only", "a", 1.5), _row("oracle", "b", 0.5)]
    lines = matrix(rows).splitlines()
    assert lines[0] == "| scenario | oracle | reflex_only | collapsed |"
    assert lines[2] == "| a | 1.00 / 2.00 / 3.00 | 1.50 / 3.00 / 4.50 | none |"
    assert lines[3] == "| b | 0.50 / 1.00 / 1.50 | not run | none |"
    assert len(lines) == 4


def test_the_matrix_names_who_collapsed_and_when() -> None:
    rows = [_row("oracle", "a", 1.0), _row("shallow", "a", 20.0, collapsed=True, collapse_time_s=3.4)]
    line = matrix(rows).splitlines()[2]
    assert "| 20.00 / 40.00 / 60.00 (collapsed at 3.4 s) |" in line
    assert line.endswith("| shallow |")
