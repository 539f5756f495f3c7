"""The wagon in the closed loop: the driven base follows its path, its accelerations are sensed and reach the head."""

from __future__ import annotations

import math

import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.simulation.loop import ClosedLoop, LoopSettings, OracleController, ReflexOnlyController, Rollout
from neckhead.simulation.scenario import Scenario, load_scenario, parse_scenario

G = 9.81
TOL_MM, TOL_DEG = 0.1, 0.05


def _second_difference(keys: np.ndarray) -> np.ndarray:
    """The path's intended acceleration at its (uniform) key times."""
    t, x = keys[:, 0], keys[:, 1:]
    acc = np.zeros_like(x)
    acc[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / (t[1] - t[0]) ** 2
    return acc


def _run(model: NeckModel, scenario: Scenario, until_s: float, oracle: bool = False) -> Rollout:
    controller = OracleController() if oracle else ReflexOnlyController(model.n_muscles)
    settings = LoopSettings() if model.anatomy is not None else LoopSettings(head_range_deg=20.0)
    return ClosedLoop(model, controller, settings).run(scenario, until_s=until_s)


def _bumps(name: str = "bumps", amplitude_m: float = 0.01) -> Scenario:
    t = np.round(np.arange(0, 301) * 0.01, 2)
    z = amplitude_m * np.sin(2 * math.pi * 2.0 * t) ** 2
    return parse_scenario(
        {
            "name": name,
            "duration_s": 3.0,
            "target": {"keys": [[0.0, 1.0, 0.1, 0.2]]},
            "shoulders": {"keys": [[0.0, 0.0, 0.0]]},
            "base": {"keys": [[float(a), 0.0, 0.0, float(b)] for a, b in zip(t, z, strict=True)]},
        }
    )


def test_the_base_follows_a_bumpy_path_within_0_1_mm_and_0_05_deg_on_every_registered_model(
    registered_model: NeckModel,
) -> None:
    rollout = _run(registered_model, _bumps(), 2.0)
    assert not rollout.collapsed
    assert rollout.base_error[:, 0].max() * 1e3 < TOL_MM and rollout.base_error[:, 1].max() < TOL_DEG
    assert np.allclose(rollout.base_m[:, 2], _bumps().base_path_m(rollout.t_s)[:, 2], atol=1e-7)


@pytest.mark.parametrize("name", ["wagon_bumps", "wagon_braking", "wagon_sway"])
def test_the_measured_base_acceleration_is_the_scenarios_intent(neck72: NeckModel, name: str) -> None:
    """The accelerometer, averaged over each 10 ms tick, against the base path's second difference at its keys."""
    scenario = load_scenario(name)
    assert scenario.base_keys is not None
    rollout = _run(neck72, scenario, 8.0)
    measured = rollout.specific_force_world - np.array([0.0, 0.0, G])
    intent_keys = _second_difference(scenario.base_keys)
    # tick k averages the steps of (t_k - 10 ms, t_k]: the impulse at the key t_k - 10 ms
    intent = np.column_stack(
        [np.interp(rollout.t_s - 0.01, scenario.base_keys[:, 0], intent_keys[:, k]) for k in range(3)]
    )
    peak = float(np.abs(intent).max())
    assert np.abs(measured[1:]).max() == pytest.approx(peak, rel=0.05)
    assert float(np.sqrt(np.mean((measured[1:] - intent[1:]) ** 2))) < 0.03 * peak


def test_the_wagons_acceleration_reaches_the_head(neck72: NeckModel) -> None:
    """Bumps move the head relative to the level base (a mocap base would carry it rigidly: no error at all)."""
    shaken = _run(neck72, _bumps("shaken", 0.02), 3.0)
    still = _run(neck72, _bumps("still", 0.0), 3.0)
    assert float(np.abs(shaken.head_error_deg - still.head_error_deg).max()) > 0.2


def test_the_sensed_gravity_is_the_specific_force_under_braking(neck72: NeckModel) -> None:
    """Braking at 3 m/s² is felt as gravity tilted forward: g_eff = g - a = (3, 0, -9.81) / 9.81 in the base frame."""
    scenario = load_scenario("wagon_braking")
    loop = ClosedLoop(neck72, OracleController())
    loop.run(scenario, until_s=0.5)
    assert np.allclose(loop.observe().gravity_base, [0.0, 0.0, -1.0], atol=1e-3)
    loop.run(scenario, until_s=3.8)  # mid-deceleration of the first stop (2.5 s + 0.1 s ramp, 0.5 s long)
    sensed = loop.observe().gravity_base
    assert sensed == pytest.approx([3.0 / G, 0.0, -1.0], abs=0.01)


def test_the_oracle_holds_the_head_on_the_wagon_scenarios_within_2_deg(neck72: NeckModel) -> None:
    for name in ("wagon_bumps", "wagon_braking"):
        rollout = _run(neck72, load_scenario(name), 6.0, oracle=True)
        assert not rollout.collapsed
        assert float(np.sqrt(np.mean(rollout.head_error_deg**2))) < 2.0


def test_the_library_wagons_keep_their_promised_accelerations() -> None:
    """wagon_bumps: 1-4 Hz vertical, peaks 2-3 m/s²; wagon_braking: ±3 m/s² forward; wagon_sway: lateral with roll."""
    bumps = _second_difference(load_scenario("wagon_bumps").base_keys)  # type: ignore[arg-type]
    assert 2.0 <= np.abs(bumps[:, 2]).max() <= 3.0 and np.abs(bumps[:, :2]).max() == 0.0
    z = load_scenario("wagon_bumps").base_keys[:, 3]  # type: ignore[index]
    spectrum = np.abs(np.fft.rfft(z))
    freqs = np.fft.rfftfreq(len(z), 0.01)
    assert 0.95 <= freqs[np.argmax(spectrum)] <= 4.05 and spectrum[freqs > 5.0].max() < 0.05 * spectrum.max()
    braking = _second_difference(load_scenario("wagon_braking").base_keys)  # type: ignore[arg-type]
    assert braking[:, 0].min() == pytest.approx(-3.0, abs=0.05) and braking[:, 0].max() == pytest.approx(3.0, abs=0.05)
    sway = load_scenario("wagon_sway")
    assert np.abs(_second_difference(sway.base_keys)[:, 1]).max() >= 1.5  # type: ignore[arg-type]
    assert np.abs(sway.shoulder_keys[:, 2]).max() >= 5.0
    ride = load_scenario("wagon_ride")
    assert ride.base_keys is not None and np.ptp(ride.shoulder_keys[:, 1]) > 10.0
