"""The oculomotor model alone (no MuJoCo): the main sequence, latencies, pursuit gain and lag, the VOR, the range."""

from __future__ import annotations

import math

import numpy as np
import pytest

from neckhead.simulation.oculomotor import (
    Oculomotor,
    OculomotorSettings,
    main_sequence_duration_s,
    main_sequence_peak_deg_s,
    pursuit_speed_deg_s,
)

DT = 0.001
RANGE = (math.radians(-45.0), math.radians(45.0))
STILL = (0.0, 0.0, 0.0)


def _eye(settings: OculomotorSettings | None = None) -> Oculomotor:
    return Oculomotor(settings or OculomotorSettings(), DT, RANGE, RANGE)


def _step_response(amplitude_deg: float, settings: OculomotorSettings | None = None, n: int = 700) -> np.ndarray:
    """Eye yaw (deg) per step; the target jumps by the amplitude at step 100."""
    eye = _eye(settings)
    out = []
    for k in range(n):
        eye.step((math.radians(amplitude_deg) if k >= 100 else 0.0, 0.0), STILL)
        out.append(math.degrees(eye.yaw))
    return np.array(out)


@pytest.mark.parametrize("amplitude_deg", [5.0, 10.0, 15.0, 20.0, 30.0, 40.0])
def test_saccades_follow_the_main_sequence_within_10_percent(amplitude_deg: float) -> None:
    """Duration (velocity above 5°/s) and peak velocity against Carpenter's 2.2 ms/deg + 21 ms and the exponential
    peak-velocity curve saturating at 500°/s."""
    yaw = _step_response(amplitude_deg)
    speed = np.diff(yaw) / DT
    moving = np.flatnonzero(speed > 5.0)
    duration = (moving[-1] - moving[0] + 1) * DT
    s = OculomotorSettings()
    assert duration == pytest.approx(float(main_sequence_duration_s(amplitude_deg, s)), rel=0.1)
    assert speed.max() == pytest.approx(float(main_sequence_peak_deg_s(amplitude_deg, s)), rel=0.1)
    assert yaw[-1] == pytest.approx(amplitude_deg, abs=0.05)


def test_literature_curves_are_carpenters_duration_and_a_500_deg_s_ceiling() -> None:
    s = OculomotorSettings()
    assert float(main_sequence_duration_s(10.0, s)) == pytest.approx(0.043)
    assert float(main_sequence_peak_deg_s(80.0, s)) == pytest.approx(500.0, rel=1e-3)


@pytest.mark.parametrize("latency_s", [0.15, 0.2, 0.25])
def test_a_saccade_launches_one_latency_after_the_target_jumps(latency_s: float) -> None:
    yaw = _step_response(20.0, OculomotorSettings(saccade_latency_s=latency_s))
    first_move = int(np.flatnonzero(np.abs(yaw) > 1e-3)[0])
    assert (first_move - 100) * DT == pytest.approx(latency_s, abs=1.5 * DT)


def test_a_saccade_is_not_retargeted_in_flight() -> None:
    """The target jumps back 10 ms after launch: the saccade still lands where it was aimed."""
    eye = _eye()
    trace = []
    for k in range(400):
        jumped = 100 <= k < 310  # launch at step 300, the target back at 0 from step 310
        eye.step((math.radians(20.0) if jumped else 0.0, 0.0), STILL)
        trace.append(math.degrees(eye.yaw))
    assert len(eye.saccades) == 1
    assert max(trace) == pytest.approx(20.0, abs=0.1)


def test_an_error_left_as_a_saccade_lands_is_corrected_after_the_shorter_corrective_latency() -> None:
    """The target jumps 20° (launch at 0.3 s, landing at 0.365 s) and 5° more during the flight: the corrective
    saccade launches 120 ms after the landing."""
    s = OculomotorSettings()
    eye = _eye(s)
    for k in range(700):
        target = 0.0 if k < 100 else 20.0 if k < 330 else 25.0
        eye.step((math.radians(target), 0.0), STILL)
    first, second = eye.saccades[:2]
    landing = first.t_launch_s + first.duration_s
    assert second.t_launch_s - landing == pytest.approx(s.saccade_corrective_latency_s, abs=1.5 * DT)
    assert second.amplitude_deg == pytest.approx(5.0, abs=0.1)
    assert math.degrees(eye.yaw) == pytest.approx(25.0, abs=0.05)


def _sinusoid_fit(t: np.ndarray, v: np.ndarray, w: float) -> tuple[float, float]:
    """Amplitude and phase of v ≈ a sin(wt + phase), least squares."""
    c = np.linalg.lstsq(np.column_stack([np.sin(w * t), np.cos(w * t)]), v, rcond=None)[0]
    return float(math.hypot(*c)), float(math.atan2(c[1], c[0]))


def _pursue_sinusoid(settings: OculomotorSettings, peak_deg_s: float, amp_deg: float = 15.0) -> tuple[float, float]:
    """Pursuit gain and lag (s) of the eye's velocity on a sinusoid, saccades cut out."""
    eye = _eye(settings)
    amp = math.radians(amp_deg)
    w = math.radians(peak_deg_s) / amp
    n = 12_000
    t = np.arange(n) * DT
    yaw, flying = np.empty(n), np.zeros(n, dtype=bool)
    for k in range(n):
        eye.step((amp * math.sin(w * t[k]), 0.0), STILL)
        yaw[k], flying[k] = eye.yaw, eye.in_flight
    v = np.gradient(yaw, DT)
    keep = ~flying & ~np.roll(flying, 1) & ~np.roll(flying, -1) & (t > 2.0)
    gain, phase = _sinusoid_fit(t[keep], v[keep], w)
    target_phase = math.pi / 2  # the target's velocity is amp w cos(wt)
    return gain / (amp * w), (target_phase - phase) / w


@pytest.mark.parametrize(
    ("gain", "latency_s", "tau_s"), [(0.9, 0.1, 0.02), (0.7, 0.15, 0.02), (0.95, 0.08, 0.05)], ids=str
)
def test_pursuit_gain_and_lag_on_a_sinusoid_match_the_settings(gain: float, latency_s: float, tau_s: float) -> None:
    s = OculomotorSettings(pursuit_gain=gain, pursuit_latency_s=latency_s, pursuit_time_constant_s=tau_s)
    peak = 10.0
    w = math.radians(peak) / math.radians(15.0)
    measured_gain, lag_s = _pursue_sinusoid(s, peak)
    assert measured_gain == pytest.approx(gain / math.sqrt(1 + (w * tau_s) ** 2), abs=0.02)
    assert lag_s == pytest.approx(latency_s + math.atan(w * tau_s) / w, abs=0.005)


def test_pursuit_saturates_beyond_its_linear_range_and_catch_up_saccades_fire() -> None:
    """A 40°/s ramp: between saccades the eye moves slower than 0.9 x 40°/s, and saccades close the gap."""
    s = OculomotorSettings()
    eye = _eye(s)
    speed = math.radians(40.0)
    yaw, flying = [], []
    for k in range(3000):
        t = k * DT
        eye.step((math.radians(-30.0) + speed * t, 0.0), STILL)
        yaw.append(eye.yaw)
        flying.append(eye.in_flight)
    v = np.degrees(np.gradient(np.array(yaw), DT))
    smooth = ~np.array(flying)
    smooth[:600] = False
    smooth &= np.roll(smooth, 1) & np.roll(smooth, -1)
    assert np.median(v[smooth]) == pytest.approx(pursuit_speed_deg_s(40.0, s), abs=0.5)
    assert np.median(v[smooth]) < 0.9 * 40.0 - 1.0
    assert len(eye.saccades) >= 4
    assert pursuit_speed_deg_s(20.0, s) == pytest.approx(18.0)


def test_the_vor_counter_rotates_against_the_gyro_after_its_latency() -> None:
    """Head turning left at 50°/s (gyro z), the target straight ahead in the world: the eye turns right at 50°/s
    once the VOR's latency has passed, and the target's direction seen from the head turns with it."""
    s = OculomotorSettings()
    eye = _eye(s)
    omega = math.radians(50.0)
    yaw = []
    for k in range(300):
        head_yaw = omega * k * DT
        eye.step((-head_yaw, 0.0), (0.0, 0.0, omega))
        yaw.append(math.degrees(eye.yaw))
    rate = np.diff(yaw) / DT
    lag = round(s.vor_latency_s / DT)
    assert np.all(np.abs(rate[: lag - 1]) < 1e-9)
    assert np.all(np.abs(rate[lag + 1 :] + 50.0) < 0.5)
    assert eye.saccades == []  # the VOR kept the error below the saccade threshold (8 ms x 50°/s = 0.4°)


def test_vor_gain_scales_the_counter_rotation() -> None:
    """Gain 0.5 with saccades off: a world-fixed target, the eye makes up half the head's turn (and pursuit, seeing
    no motion of the target itself, adds nothing)."""
    eye = _eye(OculomotorSettings(vor_gain=0.5, saccade_threshold_deg=90.0))
    omega = math.radians(40.0)
    for k in range(200):
        eye.step((-omega * k * DT, 0.0), (0.0, 0.0, omega))
    assert math.degrees(eye.yaw) == pytest.approx(-0.5 * 40.0 * (0.2 - 0.008), abs=0.1)


@pytest.mark.parametrize("target_deg", [(80.0, 0.0), (-70.0, 0.0), (0.0, 60.0), (10.0, -80.0)])
def test_the_eye_stays_within_its_range(target_deg: tuple[float, float]) -> None:
    eye = Oculomotor(OculomotorSettings(), DT, RANGE, (math.radians(-40.0), math.radians(35.0)))
    yaw, pitch = [], []
    for _ in range(1500):
        eye.step((math.radians(target_deg[0]), math.radians(target_deg[1])), (0.0, 0.0, math.radians(-30.0)))
        yaw.append(eye.yaw)
        pitch.append(eye.pitch)
    assert min(yaw) >= RANGE[0] - 1e-12 and max(yaw) <= RANGE[1] + 1e-12
    assert min(pitch) >= math.radians(-40.0) - 1e-12 and max(pitch) <= math.radians(35.0) + 1e-12


def test_pursuit_starts_one_latency_after_the_target_starts_moving() -> None:
    s = OculomotorSettings(saccade_threshold_deg=90.0)  # pursuit alone
    eye = _eye(s)
    yaw = []
    for k in range(400):
        t = max(0.0, (k - 100) * DT)
        eye.step((math.radians(10.0) * t, 0.0), STILL)
        yaw.append(eye.yaw)
    first_move = int(np.flatnonzero(np.abs(np.array(yaw)) > 1e-9)[0])
    assert (first_move - 100) * DT == pytest.approx(s.pursuit_latency_s, abs=2.5 * DT)


@pytest.mark.parametrize(
    ("field", "value"), [("saccade_latency_s", -0.1), ("pursuit_gain", math.nan), ("saccade_peak_deg_s", 0.0)]
)
def test_bad_oculomotor_settings_are_refused_naming_the_field(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        OculomotorSettings(**{field: value})
