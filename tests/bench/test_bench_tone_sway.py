"""`sway`: the head's motion while it should hold still, measured on synthetic yaw/pitch signals, and the
`holds_still` check that judges it."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from neckhead.bench.tone import HOLD_SWAY_MAX_DEG, acceptance, sway

T_S = np.arange(400) / 100.0  # 4 s at the loop's 100 Hz control rate


def _angles(pitch_deg: np.ndarray, yaw_deg: float = 2.0) -> np.ndarray:
    return np.column_stack([np.full_like(pitch_deg, yaw_deg), pitch_deg])


def test_a_sine_gives_its_range_its_rms_and_its_frequency() -> None:
    pitch = -3.0 + 0.35 * np.sin(2 * np.pi * 7.0 * T_S + 0.4)
    measured = sway(T_S, _angles(pitch), from_s=1.0)
    assert measured["samples"] == 300
    assert measured["peak_to_peak_deg"] == pytest.approx(0.70, abs=0.005)
    assert measured["rms_deg"] == pytest.approx(0.35 / np.sqrt(2), rel=0.01)
    assert measured["frequency_hz"] == pytest.approx(7.0, abs=0.1)


def test_a_still_head_has_no_sway_and_no_frequency() -> None:
    measured = sway(T_S, _angles(np.full_like(T_S, -3.0)), from_s=1.0)
    assert measured["peak_to_peak_deg"] == 0.0
    assert measured["rms_deg"] == 0.0
    assert measured["frequency_hz"] is None


def test_the_frequency_is_the_larger_motions_not_a_slow_drifts() -> None:
    pitch = 0.2 * T_S + 0.02 * np.sin(2 * np.pi * 1.5 * T_S) + 0.1 * np.sin(2 * np.pi * 6.3 * T_S)
    yaw = 0.05 * np.sin(2 * np.pi * 6.3 * T_S + 1.0)
    measured = sway(T_S, np.column_stack([yaw, pitch]), from_s=1.0)
    assert measured["frequency_hz"] == pytest.approx(6.3, abs=0.1)


def test_only_the_window_after_from_s_counts() -> None:
    pitch = np.where(T_S < 1.0, 5.0 * np.sin(2 * np.pi * 3.0 * T_S), 0.0)  # a big transient before the window
    assert sway(T_S, _angles(pitch), from_s=1.0)["peak_to_peak_deg"] == 0.0


def _hold(sway_deg: float | None) -> dict[str, Any]:
    return {"controller": "net", "tone": 0.0, "hold_sway_deg": sway_deg}


@pytest.mark.parametrize(
    ("sway_deg", "status"),
    [(0.02, "pass"), (HOLD_SWAY_MAX_DEG, "pass"), (0.7, "fail"), (None, "fail")],
)
def test_holds_still_passes_only_a_hold_within_the_bound(sway_deg: float | None, status: str) -> None:
    assert acceptance([], [_hold(sway_deg)])["holds_still"]["status"] == status


def test_holds_still_is_not_measured_without_holds_or_pushes() -> None:
    assert acceptance([], [])["holds_still"]["status"] == "not measured"
