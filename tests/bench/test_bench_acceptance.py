"""The benches' acceptance checks, fed synthetic result rows: each check can pass, can fail, and says
`not measured` (never pass) when the rows it needs are not in the run."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import pytest

from neckhead.bench.datagen import acceptance as datagen_acceptance
from neckhead.bench.eyes import acceptance as eyes_acceptance
from neckhead.bench.report import FAIL, NOT_MEASURED, PASS, check, fmt, spread, verdict
from neckhead.bench.sim import acceptance as sim_acceptance
from neckhead.bench.sim import controller_specs
from neckhead.bench.tone import acceptance as tone_acceptance
from neckhead.bench.train import acceptance as train_acceptance
from neckhead.simulation.scenario import Scenario, library_scenarios, load_scenario

SIM_CHECKS = (
    "deep_never_collapses",
    "deep_head_rms_vs_oracle",
    "deep_steps_settle_within_0_4_s",
    "deep_gaze_on_pursuit_within_targets",
    "shallow_collapses_or_3x_worse",
    "realtime_factor_ge_5",
    "base_follows_path_within_0_1_mm_0_05_deg",
    "deep_wagon_head_rms_le_2_deg_and_1_3x_oracle",
)


def _scenario(name: str, *tags: str) -> Scenario:
    template = next(iter(library_scenarios()))
    return replace(template, name=name, tags=tuple(tags))


SCENARIOS = [
    _scenario("level", "level"),
    _scenario("moving", "varying_shoulders"),
    _scenario("tilted", "fixed_tilt"),
    _scenario("steps", "gaze_steps"),
    _scenario("wagon_bumps", "wagon"),
    _scenario("wagon_braking", "wagon"),
    _scenario("pursuit_20", "pursuit"),
]


def _row(controller: str, scenario: str, **kw: Any) -> dict[str, Any]:
    row: dict[str, Any] = {
        "controller": controller,
        "model_dir": None,
        "scenario": scenario,
        "head_rms_deg": 1.0,
        "head_p95_deg": 2.0,
        "head_max_deg": 3.0,
        "hold_rms_deg": 0.5,
        "gaze_rms_deg": 0.5,
        "gaze_all_rms_deg": 1.0,
        "max_settle_s": 0.3,
        "steps": 2,
        "all_settled": True,
        "collapsed": False,
        "collapse_time_s": None,
        "realtime_factor": 8.0,
        "physics_dt_s": 0.001,
        "setpoint": "sensed",
        "face": None,
        "base_error_max_mm": 2e-5,
        "base_error_max_deg": 1e-7,
    }
    row.update(kw)
    return row


def _good_run() -> list[dict[str, Any]]:
    rows = []
    for s in SCENARIOS:
        rows.append(_row("oracle", s.name, head_rms_deg=0.9))
        rows.append(_row("sda_aggregated", s.name, head_rms_deg=1.0))
        rows.append(_row("shallow_level_setpoint", s.name, head_rms_deg=5.0))
    return rows


def _statuses(checks: dict[str, Any]) -> dict[str, str]:
    return {name: checks[name]["status"] for name in SIM_CHECKS}


# ---- the shared helpers ---------------------------------------------------------------------------------------
def test_verdict_is_pass_only_when_every_check_passed() -> None:
    assert verdict([check(True), check(True)]) == PASS
    assert verdict([check(True), check(None)]) == NOT_MEASURED
    assert verdict([check(None), check(False)]) == FAIL
    assert verdict([]) == NOT_MEASURED
    assert check(None)["pass"] is False and check(None)["status"] == NOT_MEASURED


def test_spread_reports_median_and_quartiles_of_the_measured_runs() -> None:
    s = spread([3.0, 1.0, None, 2.0])
    assert s["median"] == 2.0 and s["min"] == 1.0 and s["max"] == 3.0
    assert s["p25"] == pytest.approx(1.5) and s["p75"] == pytest.approx(2.5)
    assert s["runs"] == 4 and s["measured_runs"] == 3
    assert spread([None])["median"] is None


def test_fmt_is_the_one_number_formatter() -> None:
    assert fmt(None) == "–" and fmt(True) == "yes" and fmt(1.23456) == "1.23" and fmt(2.0, 1) == "2.0"


# ---- bench sim ------------------------------------------------------------------------------------------------
def test_sim_acceptance_passes_on_a_good_run() -> None:
    checks = sim_acceptance(_good_run(), SCENARIOS)
    assert set(_statuses(checks).values()) == {PASS}
    assert checks["verdict"] == PASS


def test_sim_acceptance_without_shallow_rows_is_not_measured() -> None:
    rows = [r for r in _good_run() if r["controller"] != "shallow_level_setpoint"]
    checks = sim_acceptance(rows, SCENARIOS)
    assert checks["shallow_collapses_or_3x_worse"]["status"] == NOT_MEASURED
    assert checks["shallow_collapses_or_3x_worse"]["pass"] is False
    assert checks["verdict"] == NOT_MEASURED


def test_sim_acceptance_fails_when_the_base_strays_from_its_path() -> None:
    rows = _good_run()
    rows[0]["base_error_max_mm"] = 0.2
    checks = sim_acceptance(rows, SCENARIOS)
    assert checks["base_follows_path_within_0_1_mm_0_05_deg"]["status"] == FAIL
    assert checks["base_follows_path_within_0_1_mm_0_05_deg"]["max_error_mm"] == 0.2


def test_sim_acceptance_holds_the_wagon_targets_to_2_deg_and_1_3x_the_oracle() -> None:
    rows = [r for r in _good_run() if not (r["controller"] == "sda_aggregated" and r["scenario"] == "wagon_braking")]
    rows.append(_row("sda_aggregated", "wagon_braking", head_rms_deg=1.2))  # 1.33x the oracle's 0.9
    checks = sim_acceptance(rows, SCENARIOS)
    wagon = checks["deep_wagon_head_rms_le_2_deg_and_1_3x_oracle"]
    assert wagon["status"] == FAIL and [r["pass"] for r in wagon["rows"]] == [True, False]


def test_sim_acceptance_without_wagon_scenarios_does_not_pass_the_wagon_check() -> None:
    level = [s for s in SCENARIOS if "wagon" not in s.tags]
    rows = [r for r in _good_run() if r["scenario"] in {s.name for s in level}]
    assert sim_acceptance(rows, level)["deep_wagon_head_rms_le_2_deg_and_1_3x_oracle"]["status"] == NOT_MEASURED


def test_sim_acceptance_without_the_aggregated_sda_measures_nothing() -> None:
    rows = [r for r in _good_run() if r["controller"] != "sda_aggregated"]
    checks = sim_acceptance(rows, SCENARIOS)
    base = "base_follows_path_within_0_1_mm_0_05_deg"  # judged on every controller's rows, the oracle's here
    assert {v for k, v in _statuses(checks).items() if k != base} == {NOT_MEASURED} and checks[base]["status"] == PASS
    assert checks["verdict"] == NOT_MEASURED


def test_sim_acceptance_with_only_level_scenarios_is_not_measured() -> None:
    level = [s for s in SCENARIOS if s.name == "level"]
    rows = [r for r in _good_run() if r["scenario"] == "level"]
    checks = sim_acceptance(rows, level)
    assert checks["deep_head_rms_vs_oracle"]["status"] == NOT_MEASURED
    assert checks["deep_steps_settle_within_0_4_s"]["status"] == NOT_MEASURED
    assert checks["shallow_collapses_or_3x_worse"]["status"] == NOT_MEASURED
    assert checks["verdict"] == NOT_MEASURED


def test_sim_acceptance_fails_when_sda_exceeds_oracle_ratio() -> None:
    rows = [
        _row(r["controller"], r["scenario"], head_rms_deg=1.5)
        if (r["controller"], r["scenario"]) == ("sda_aggregated", "tilted")
        else r
        for r in _good_run()
    ]  # 1.5 > 1.5 x 0.9
    checks = sim_acceptance(rows, SCENARIOS)
    assert checks["deep_head_rms_vs_oracle"]["status"] == FAIL
    assert checks["verdict"] == FAIL


def test_sim_acceptance_fails_when_sda_exceeds_the_absolute_limit() -> None:
    rows = [
        _row(r["controller"], r["scenario"], head_rms_deg=2.5 if r["controller"] == "oracle" else 2.6)
        if r["scenario"] == "tilted" and r["controller"] != "shallow_level_setpoint"
        else r
        for r in _good_run()
    ]
    assert sim_acceptance(rows, SCENARIOS)["deep_head_rms_vs_oracle"]["status"] == FAIL  # 2.6 > 2.0 on a fixed tilt


def _wide_run(sda_rms: float) -> tuple[list[dict[str, Any]], list[Scenario]]:
    """A ±35° fixed tilt (the wide grid's scenarios) where the oracle holds 2.5° RMS."""
    wide = replace(load_scenario("tilt_forward_35"), name="tilted_35")
    rows = [
        _row("oracle", "tilted_35", head_rms_deg=2.5),
        _row("sda_aggregated", "tilted_35", head_rms_deg=sda_rms),
        _row("shallow_level_setpoint", "tilted_35", head_rms_deg=30.0),
    ]
    return rows, [wide]


def test_sim_acceptance_holds_wide_shoulder_scenarios_to_1_2x_the_oracle_without_the_absolute_limit() -> None:
    rows, scenarios = _wide_run(2.9)  # 1.16x the oracle, above the 2° limit of the ±25° tilts
    result = sim_acceptance(rows, scenarios)["deep_head_rms_vs_oracle"]
    assert result["status"] == PASS
    assert result["rows"][0]["ratio_limit"] == 1.2 and result["rows"][0]["limit_deg"] is None
    rows, scenarios = _wide_run(3.1)  # 1.24x: within the 1.5x of the ±25° scenarios, not within 1.2x
    assert sim_acceptance(rows, scenarios)["deep_head_rms_vs_oracle"]["status"] == FAIL


def test_sim_acceptance_fails_when_the_deep_controller_collapses() -> None:
    rows = [
        _row("sda_aggregated", "level", collapsed=True, collapse_time_s=3.0)
        if (r["controller"], r["scenario"]) == ("sda_aggregated", "level")
        else r
        for r in _good_run()
    ]
    checks = sim_acceptance(rows, SCENARIOS)
    assert checks["deep_never_collapses"]["status"] == FAIL
    assert checks["deep_never_collapses"]["collapsed_on"] == ["level"]


def test_sim_acceptance_fails_on_slow_steps_poor_gaze_slow_physics_and_a_good_shallow_baseline() -> None:
    rows = []
    for r in _good_run():
        if r["controller"] == "sda_aggregated":
            r = {**r, "max_settle_s": 0.5, "gaze_all_rms_deg": 2.5, "realtime_factor": 4.0}
        elif r["controller"] == "shallow_level_setpoint":
            r = {**r, "head_rms_deg": 2.0}  # only 2x the deep controller, not collapsed
        rows.append(r)
    statuses = _statuses(sim_acceptance(rows, SCENARIOS))
    assert statuses["deep_steps_settle_within_0_4_s"] == FAIL
    assert statuses["deep_gaze_on_pursuit_within_targets"] == FAIL
    assert statuses["realtime_factor_ge_5"] == FAIL
    assert statuses["shallow_collapses_or_3x_worse"] == FAIL


def test_sim_acceptance_without_one_ms_rows_does_not_pass_the_realtime_check() -> None:
    rows = [{**r, "physics_dt_s": 0.002} for r in _good_run()]
    assert sim_acceptance(rows, SCENARIOS)["realtime_factor_ge_5"]["status"] == NOT_MEASURED


def test_sim_labels_the_aggregated_state_model_and_records_its_directory(tmp_path: Any) -> None:
    state = tmp_path / "state"
    assert ("state", str(state)) in controller_specs(None, state, None)
    (state / "aggregated").mkdir(parents=True)
    (state / "aggregated" / "model.onnx").write_bytes(b"")
    specs = controller_specs(None, state, None)
    assert ("state (aggregated)", str(state / "aggregated")) in specs
    assert all(label != "state" for label, _ in specs)


# ---- bench datagen --------------------------------------------------------------------------------------------
def _datagen_result(**changes: Any) -> dict[str, Any]:
    result: dict[str, Any] = {
        "grid": {"name": "paper"},
        "farm": {"wall_s": 47.6, "overhead_ratio": 1.06, "verify_problems": []},
        "scaling": {"speedup_2_vs_1": 1.79},
        "embedded": {"identical_to_redis_run": True},
    }
    for key, value in changes.items():
        if value is None:
            result.pop(key)
        else:
            result[key] = {**result[key], **value}
    return result


def test_datagen_acceptance_passes_on_the_readme_run() -> None:
    checks = datagen_acceptance(_datagen_result())
    assert checks["verdict"] == PASS
    assert all(c["status"] == PASS for k, c in checks.items() if k != "verdict")


def test_datagen_acceptance_fails_on_low_speedup() -> None:
    checks = datagen_acceptance(_datagen_result(scaling={"speedup_2_vs_1": 1.5}))
    assert checks["speedup_2_vs_1"]["status"] == FAIL and checks["verdict"] == FAIL


def test_datagen_acceptance_fails_on_overhead_wall_time_bad_bytes_or_a_bad_dataset() -> None:
    assert datagen_acceptance(_datagen_result(farm={"overhead_ratio": 1.2}))["overhead_ratio"]["status"] == FAIL
    assert datagen_acceptance(_datagen_result(farm={"wall_s": 301.0}))["paper_wall_s"]["status"] == FAIL
    assert (
        datagen_acceptance(_datagen_result(embedded={"identical_to_redis_run": False}))["embedded_identical"]["status"]
        == FAIL
    )
    assert (
        datagen_acceptance(_datagen_result(farm={"verify_problems": ["shard 3: sha256"]}))["dataset_verifies"]["status"]
        == FAIL
    )


def test_datagen_acceptance_without_the_embedded_run_or_on_another_grid_is_not_measured() -> None:
    checks = datagen_acceptance(_datagen_result(embedded=None))
    assert checks["embedded_identical"]["status"] == NOT_MEASURED and checks["verdict"] == NOT_MEASURED
    small = datagen_acceptance(_datagen_result(grid={"name": "small"}))
    assert small["paper_wall_s"]["status"] == NOT_MEASURED and small["verdict"] == NOT_MEASURED
    assert datagen_acceptance({})["verdict"] == NOT_MEASURED


# ---- bench train ----------------------------------------------------------------------------------------------
def test_train_acceptance_passes_fails_and_is_not_measured_without_a_model() -> None:
    good = {"static_accuracy": {"network": {"median_deg": 0.08, "p95_deg": 0.62}}}
    assert train_acceptance(good)["verdict"] == PASS
    bad = {"static_accuracy": {"network": {"median_deg": 1.2, "p95_deg": 0.62}}}
    assert train_acceptance(bad)["static_accuracy_median_deg"]["status"] == FAIL
    assert train_acceptance(bad)["verdict"] == FAIL
    none = train_acceptance({"fig4": {}})
    assert none["static_accuracy_p95_deg"]["status"] == NOT_MEASURED and none["verdict"] == NOT_MEASURED


# ---- bench tone -----------------------------------------------------------------------------------------------
def _push(tone: float, peak: float, direction: str = "forward", **kw: Any) -> dict[str, Any]:
    row: dict[str, Any] = {
        "controller": "oracle",
        "direction": direction,
        "tone": tone,
        "tone_keys": True,
        "peak_deflection_deg": peak,
        "recover_s": 0.2,
        "tail_sway_deg": 0.02,
        "collapsed": False,
    }
    if direction == "forward" and tone == 0.0:
        row["identical_to_no_tone_keys"] = True
    row.update(kw)
    return row


def _tone_run() -> list[dict[str, Any]]:
    return [_push(0.0, 4.0), _push(0.5, 2.7), _push(1.0, 1.9), _push(0.0, 3.2, "left"), _push(1.0, 2.6, "left")]


def test_tone_acceptance_passes_when_tone_one_halves_the_standard_push() -> None:
    checks = tone_acceptance(_tone_run())  # the lateral push (0.81x) is reported, not judged
    assert checks["verdict"] == PASS
    assert checks["tone1_halves_peak_deflection"]["rows"][0]["ratio"] == pytest.approx(1.9 / 4.0)


def test_tone_acceptance_fails_when_tone_one_does_not_halve_the_peak() -> None:
    rows = [_push(1.0, 2.1) if (r["direction"], r["tone"]) == ("forward", 1.0) else r for r in _tone_run()]
    checks = tone_acceptance(rows)
    assert checks["tone1_halves_peak_deflection"]["status"] == FAIL and checks["verdict"] == FAIL


def test_tone_acceptance_fails_when_tone_zero_differs_from_a_run_without_tone_or_a_push_is_not_recovered() -> None:
    rows = [_push(0.0, 4.0, identical_to_no_tone_keys=False), *_tone_run()[1:]]
    assert tone_acceptance(rows)["tone0_reproduces_today"]["status"] == FAIL
    rows = [*_tone_run()[:-1], _push(1.0, 2.6, "left", recover_s=None, collapsed=True)]
    checks = tone_acceptance(rows)
    assert checks["every_push_recovered"]["status"] == FAIL and checks["never_collapses"]["status"] == FAIL


def test_tone_acceptance_without_the_tone_one_push_or_any_row_measures_nothing() -> None:
    rows = [r for r in _tone_run() if r["tone"] != 1.0 or r["direction"] != "forward"]
    checks = tone_acceptance(rows)
    assert checks["tone1_halves_peak_deflection"]["status"] == NOT_MEASURED and checks["verdict"] == NOT_MEASURED
    empty = tone_acceptance([])
    assert {c["status"] for k, c in empty.items() if k != "verdict"} == {NOT_MEASURED}
    assert empty["verdict"] == NOT_MEASURED


# ---- bench eyes -----------------------------------------------------------------------------------------------
EYES_CHECKS = (
    "main_sequence_within_10_percent",
    "pursuit_gain_and_lag_match_the_settings",
    "loop_pursuit_gain_near_the_setting",
    "pursuit_gaze_rms",
    "pursuit_saturates_at_40_with_catch_up_saccades",
    "gaze_on_target_within_0_5_s_of_a_40_deg_step",
    "coordinated_head_share_grows_with_amplitude",
)


def _eyes_run(rms_40: float = 2.0, step_s: float = 0.45, peak_error: float = 0.01) -> dict[str, Any]:
    def loop(name: str, gain: float, saccades: int, rms: float, mode: str = "align") -> dict[str, Any]:
        row: dict[str, Any] = {
            "scenario": name,
            "head_eye": mode,
            "gaze_error_deg": {"rms": rms, "p95": 2 * rms, "max": 3 * rms},
            "saccades": saccades,
        }
        if name.startswith("pursuit"):
            row["pursuit"] = {"gain": gain, "lag_s": 0.12}
        return row

    steps = loop("gaze_steps_40", 0.0, 12, 10.0)
    steps["steps"] = {"times_s": [1.5, 3.0], "gaze_within_2_deg_s": [step_s, 0.4]}
    return {
        "loop": {"pursuit_gain": 0.9, "pursuit_linear_deg_s": 30.0},
        "eye_comfort_deg": 20.0,
        "main_sequence": [
            {"amplitude_deg": a, "duration_rel_error": 0.0, "peak_rel_error": peak_error} for a in (2.0, 5.0, 40.0)
        ],
        "pursuit_sinusoids": [
            {
                "peak_deg_s": v,
                "gain": 0.9,
                "expected_gain_linear": 0.9,
                "lag_s": 0.12,
                "expected_lag_s": 0.12,
                "linear_range": v <= 30,
            }
            for v in (10, 20, 40)
        ],
        "loop_runs": [
            loop("pursuit_10", 0.9, 5, 0.5),
            loop("pursuit_20", 0.89, 10, 0.9),
            loop("pursuit_40", 0.8, 30, rms_40),
            steps,
        ],
        "head_share": {
            "coordinate": [
                {"amplitude_deg": 10.0, "head_deg": 0.1},
                {"amplitude_deg": 30.0, "head_deg": 9.5},
                {"amplitude_deg": 40.0, "head_deg": 19.0},
            ]
        },
    }


def test_eyes_acceptance_passes_on_a_good_run() -> None:
    checks = eyes_acceptance(_eyes_run())
    assert {checks[c]["status"] for c in EYES_CHECKS} == {PASS}
    assert checks["verdict"] == PASS


def test_eyes_acceptance_fails_off_the_main_sequence_slow_gaze_steps_or_poor_fast_pursuit() -> None:
    assert eyes_acceptance(_eyes_run(peak_error=0.12))["main_sequence_within_10_percent"]["status"] == FAIL
    assert eyes_acceptance(_eyes_run(step_s=0.7))["gaze_on_target_within_0_5_s_of_a_40_deg_step"]["status"] == FAIL
    checks = eyes_acceptance(_eyes_run(rms_40=6.0))
    assert checks["pursuit_gaze_rms"]["status"] == FAIL and checks["verdict"] == FAIL


def test_eyes_acceptance_fails_when_the_coordinated_head_moves_for_a_small_shift() -> None:
    run = _eyes_run()
    run["head_share"]["coordinate"][0]["head_deg"] = 4.0
    assert eyes_acceptance(run)["coordinated_head_share_grows_with_amplitude"]["status"] == FAIL


def test_eyes_acceptance_with_nothing_measured_is_not_measured() -> None:
    checks = eyes_acceptance({})
    assert {checks[c]["status"] for c in EYES_CHECKS} == {NOT_MEASURED}
    assert checks["verdict"] == NOT_MEASURED


def test_sim_acceptance_has_no_gaze_check_for_a_model_without_eyes() -> None:
    checks = sim_acceptance(_good_run(), SCENARIOS, has_eyes=False)
    assert "deep_gaze_on_pursuit_within_targets" not in checks and checks["verdict"] == PASS


def test_sim_acceptance_without_a_pursuit_row_does_not_pass_the_gaze_check() -> None:
    rows = [r for r in _good_run() if r["scenario"] != "pursuit_20"]
    assert sim_acceptance(rows, SCENARIOS)["deep_gaze_on_pursuit_within_targets"]["status"] == NOT_MEASURED
