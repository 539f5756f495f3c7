"""bench eyes' measuring functions on known signals: the gain/lag fit, the main-sequence rows, the gaze-shift
scenario."""

from __future__ import annotations

import math

import numpy as np
import pytest

from neckhead.bench.eyes import fit_gain_lag, gaze_shift_scenario, main_sequence, pursuit_sinusoid
from neckhead.simulation.oculomotor import OculomotorSettings


def test_the_gain_lag_fit_recovers_a_known_delay_and_gain_on_a_ramp_waveform() -> None:
    t = np.arange(0.0, 6.0, 0.01)
    stimulus = np.clip(3.0 * np.sin(2 * math.pi * 0.4 * t), -1.0, 1.0)
    response = 0.8 * np.interp(t - 0.137, t, stimulus)
    gain, lag = fit_gain_lag(t, response, stimulus, t > 0.5)
    assert gain == pytest.approx(0.8, abs=1e-3)
    assert lag == pytest.approx(0.137, abs=1.5e-3)


def test_main_sequence_rows_compare_the_model_with_the_literature_curves() -> None:
    rows = main_sequence(OculomotorSettings())
    assert rows[0]["amplitude_deg"] == 2.0 and rows[-1]["amplitude_deg"] == 40.0
    assert all(abs(r["peak_rel_error"]) < 0.1 and abs(r["duration_rel_error"]) < 0.1 for r in rows)
    assert all(abs(r["landing_error_deg"]) < 0.01 for r in rows)


def test_a_slower_pursuit_setting_shows_in_the_sinusoid_measurement() -> None:
    fast = pursuit_sinusoid(OculomotorSettings(), 10.0, duration_s=6.0)
    slow = pursuit_sinusoid(OculomotorSettings(pursuit_gain=0.6, pursuit_latency_s=0.15), 10.0, duration_s=6.0)
    assert fast["gain"] == pytest.approx(0.9, abs=0.02) and slow["gain"] == pytest.approx(0.6, abs=0.02)
    assert slow["lag_s"] - fast["lag_s"] == pytest.approx(0.05, abs=0.005)


def test_the_gaze_shift_scenario_jumps_once_by_its_amplitude() -> None:
    s = gaze_shift_scenario(30.0)
    assert s.gaze_steps_s() == (0.5,)
    assert s.duration_s == 2.0
