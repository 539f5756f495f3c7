"""The eyes in the closed loop: saccade latency and the gaze-shift flag, and head-eye coordination."""

from __future__ import annotations

import numpy as np
import pytest

from neckhead.biomech.frames import directions
from neckhead.biomech.model import NeckModel
from neckhead.simulation.loop import ClosedLoop, LoopSettings, OracleController, Rollout
from neckhead.simulation.scenario import EYE_MIDPOINT_NEUTRAL_M, Scenario, load_scenario, parse_scenario


def _run(neck72: NeckModel, scenario: str | Scenario, until_s: float, **settings: object) -> tuple[Rollout, ClosedLoop]:
    loop = ClosedLoop(neck72, OracleController(), LoopSettings(**settings))  # type: ignore[arg-type]
    s = load_scenario(scenario) if isinstance(scenario, str) else scenario
    return loop.run(s, until_s=until_s), loop


def _at(r: Rollout, t_s: float) -> int:
    return int(np.argmin(np.abs(r.t_s - t_s)))


def test_a_40_degree_target_step_is_met_by_a_saccade_one_latency_later(neck72: NeckModel) -> None:
    """gaze_steps_40 jumps 40° at 1.5 s: the gaze error stays near 40° for the 200 ms reaction time (flagged as a
    gaze shift, as is the flight), then a main-sequence saccade brings it under 2° within 0.2 s more."""
    r, loop = _run(neck72, "gaze_steps_40", 2.2)
    first = loop.eyes.saccades[0]
    assert first.t_launch_s == pytest.approx(1.5 + 0.2, abs=0.003)
    assert first.amplitude_deg > 30.0
    assert r.gaze_error_deg[_at(r, 1.65)] > 30.0
    assert r.saccade[_at(r, 1.52) : _at(r, 1.78)].all()
    assert r.gaze_error_deg[_at(r, 2.1)] < 2.0
    assert r.gaze_error_deg[: _at(r, 1.5)].max() < 0.5


def test_bad_head_eye_setting_is_refused_naming_the_field() -> None:
    with pytest.raises(ValueError, match="head_eye"):
        LoopSettings(head_eye="eyes_first")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="eye_comfort_deg"):
        LoopSettings(eye_comfort_deg=50.0)


def _small_shift() -> Scenario:
    """Straight ahead 1 m away, jumping 5° to the left at 0.7 s."""
    ahead = EYE_MIDPOINT_NEUTRAL_M + directions(np.radians([0.0, 0.0, 5.0, 5.0]), np.zeros(4))
    keys = np.column_stack([[0.0, 0.7, 0.701, 2.0], ahead])
    return parse_scenario(
        {"name": "shift_5", "duration_s": 2.0, "target": {"keys": keys.tolist()}, "shoulders": {"keys": [[0, 0, 0]]}}
    )


def test_with_head_eye_coordination_a_small_gaze_shift_is_made_by_the_eyes_alone(neck72: NeckModel) -> None:
    """A 5° jump at 0.7 s: aligned, the head turns the 5°; coordinated, it stays and the eyes make the shift."""
    aligned, _ = _run(neck72, _small_shift(), 2.0)
    coordinated, _ = _run(neck72, _small_shift(), 2.0, head_eye="coordinate")
    turn = {
        k: r.head_world_deg[_at(r, 1.9), 0] - r.head_world_deg[_at(r, 0.6), 0]
        for k, r in (("aligned", aligned), ("coordinated", coordinated))
    }
    assert turn["aligned"] == pytest.approx(5.0, abs=1.0)
    assert abs(turn["coordinated"]) < 0.5
    assert coordinated.gaze_error_deg[_at(coordinated, 1.9)] < 1.0


def test_with_head_eye_coordination_the_head_takes_what_lies_beyond_the_eyes_comfortable_range(
    neck72: NeckModel,
) -> None:
    """A 40° shift (gaze_steps_40 at 1.5 s, −20° -> +20°) with a 20° comfortable range: the head turns about 20°
    and the eyes hold the rest, gaze on the target."""
    r, _ = _run(neck72, "gaze_steps_40", 2.9, head_eye="coordinate", eye_comfort_deg=20.0)
    turn = r.head_world_deg[_at(r, 2.85), 0] - r.head_world_deg[_at(r, 1.45), 0]
    assert turn == pytest.approx(20.0, abs=2.5)
    assert r.gaze_error_deg[_at(r, 2.85)] < 1.0
    assert r.head_error_deg[_at(r, 2.85)] == pytest.approx(20.0, abs=2.5)
