"""`neckhead bench api` end to end, in miniature (short phases): it runs, checks answers, and reports every figure."""

from __future__ import annotations

import json
from pathlib import Path

from inference_fixtures import DEEP, ModelSet

from neckhead.cli import main


def test_bench_api_writes_figures_targets_and_a_plot(models: ModelSet, tmp_path: Path) -> None:
    out = tmp_path / "api.json"
    rc = main(
        [
            "bench",
            "api",
            "--out",
            str(out),
            "--model",
            f"{DEEP}@v1",
            "--registry",
            str(models.registry),
            "--duration-s",
            "0.3",
            "--requests",
            "400",
            "--rate",
            "200",
        ]
    )
    assert rc == 0
    result = json.loads(out.read_text())
    assert result["pass"]["answers_equal_raw_ort"]["pass"] is True
    assert result["verify"]["v1_json_close"] is True  # /v1 (the headline route) is verified too
    assert result["pass"]["batch1_p50_ms"]["judged_on"] == "median" and result["repeat"]["runs"] == 1
    assert result["pass"]["no_errors"]["measured"] == 0
    assert set(result["pass"]) >= {"batch1_p50_ms", "batch1_p99_ms", "max_rps", "batch256_states_per_s"}
    assert result["batch1_open_loop"]["requests"] > 0 and result["batch1_open_loop"]["p99_ms"] > 0
    assert result["batch256"]["threads_1"]["oip_binary_states_per_s"] > 0
    assert result["batch256"]["threads_2"]["oip_binary_states_per_s"] > 0
    assert result["raw_ort"]["threads_1"]["batch256_states_per_s"] > 0
    assert result["overhead"]["batch1_http_p50_over_raw_p50"] > 1.0
    assert result["server_exit_code"] == 0 and result["server2_exit_code"] == 0
    assert out.with_suffix(".png").stat().st_size > 10_000
    assert '"route":"/v1/activations"' in out.with_suffix(".server.log").read_text()
