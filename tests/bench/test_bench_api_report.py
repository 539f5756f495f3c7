"""The API bench's pure parts: the phases as data, and the targets judged on the median of repeated runs."""

from __future__ import annotations

from typing import Any

from neckhead.bench.api.config import TARGETS, ApiBenchConfig
from neckhead.bench.api.phases import server_phases, two_thread_phases
from neckhead.bench.api.report import headline_checks, verify_check


def _run(p50: float | None, rps: float | None = 2500.0, clean: bool = True) -> dict[str, Any]:
    return {
        "headline": {"batch1_p50_ms": p50, "batch1_p99_ms": 2.0, "max_rps": rps, "batch256_states_per_s": 1.5e5},
        "clean": dict.fromkeys(TARGETS, clean),
        "errors": 0,
        "best_binary_cfg": "threads_1",
    }


def test_the_phases_are_declared_as_data() -> None:
    cfg = ApiBenchConfig(model="m", connections=(1, 2))
    phases = server_phases(cfg)
    names = [p.name for p in phases]
    assert names[0] == "warmup" and phases[0].warmup
    assert {"open_500_v1_json", "closed_1_v1_json", "closed_2_v1_json", "open_2000_v1_json", "b256_oip_binary"} <= set(
        names
    )
    assert next(p for p in phases if p.name == "open_500_v1_json").duration_s == 2 * cfg.duration_s
    assert all(p.kind == ("open" if p.rate else "closed") for p in phases)
    assert {p.batch for p in two_thread_phases(cfg) if p.name.startswith("b256")} == {256}


def test_api_targets_are_judged_on_the_median_never_the_best_run() -> None:
    checks = headline_checks([_run(0.9), _run(1.2), _run(1.3)])  # the best run meets 1.0 ms, the median does not
    p50 = checks["batch1_p50_ms"]
    assert p50["measured"] == 1.2 and p50["status"] == "fail" and p50["judged_on"] == "median"
    assert p50["spread"]["min"] == 0.9 and p50["spread"]["max"] == 1.3 and p50["spread"]["runs"] == 3
    assert headline_checks([_run(0.8), _run(0.9), _run(1.3)])["batch1_p50_ms"]["status"] == "pass"


def test_api_targets_without_rows_are_not_measured_and_errors_fail() -> None:
    assert headline_checks([_run(None)])["batch1_p50_ms"]["status"] == "not measured"
    assert headline_checks([_run(0.5, clean=False)])["batch1_p50_ms"]["status"] == "fail"
    assert headline_checks([_run(0.5, rps=1500.0)])["max_rps"]["status"] == "fail"


def test_verify_needs_every_route_including_v1() -> None:
    ok = {"oip_binary_equal": True, "oip_json_equal": True, "v1_json_close": True, "v1_json_max_abs_diff": 0.0}
    assert verify_check(ok)["status"] == "pass"
    assert verify_check({**ok, "v1_json_close": False})["status"] == "fail"
    assert verify_check({**ok, "v1_json_close": None})["status"] == "not measured"
