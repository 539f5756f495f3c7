"""Muscle tone in scenarios and the closed loop: `tone.keys` parse strictly, tone 0 changes nothing, the oracle holds
the pose with more co-contraction at higher tone, and live tone commands override the script."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.biomech.tone import ToneError
from neckhead.cli import main
from neckhead.simulation.loop import ClosedLoop, LoopSettings, OracleController, World
from neckhead.simulation.scenario import (
    ScenarioError,
    dumps_scenario,
    library_scenarios,
    loads_scenario,
    parse_scenario,
)


def _still(tone_keys: list[list[float]] | None = None, duration_s: float = 0.5) -> dict[str, Any]:
    obj: dict[str, Any] = {
        "name": "still",
        "duration_s": duration_s,
        "target": {"keys": [[0.0, 1.0, 0.0, 0.17]]},
        "shoulders": {"keys": [[0.0, 0.0, 0.0]]},
    }
    if tone_keys is not None:
        obj["tone"] = {"keys": tone_keys}
    return obj


# ---- scenarios -----------------------------------------------------------------------------------------------
def test_tone_keys_interpolate_linearly_and_hold_outside_their_range() -> None:
    s = parse_scenario(_still([[0.1, 0.0], [0.3, 1.0]]))
    assert s.tone(0.0) == 0.0 and s.tone(0.2) == pytest.approx(0.5) and s.tone(0.5) == 1.0


def test_a_scenario_without_tone_keys_has_tone_zero_and_writes_no_tone_field() -> None:
    s = parse_scenario(_still())
    assert s.tone_keys is None and s.tone(0.25) == 0.0
    assert "tone" not in s.to_dict()
    assert all(s.tone_keys is None for s in library_scenarios())


def test_a_toned_scenario_survives_its_json_round_trip() -> None:
    s = parse_scenario(_still([[0.0, 0.2], [0.4, 0.9]]))
    again = loads_scenario(dumps_scenario(s))
    assert again == s and hash(again) == hash(s)
    assert again != parse_scenario(_still([[0.0, 0.2], [0.4, 0.8]]))
    assert again != parse_scenario(_still())


@pytest.mark.parametrize(
    ("keys", "needle"),
    [
        ([[0.0, 1.5]], "tone.keys[0][1]: tone must be in [0, 1], got 1.5"),
        ([[0.0, -0.1]], "tone.keys[0][1]: tone must be in [0, 1]"),
        ([[0.0, 0.5], [0.0, 0.6]], "tone.keys[1][0]: times must increase"),
        ([[0.0, 0.5, 1.0]], "tone.keys[0]: must be [t_s, tone] (2 numbers), got 3 values"),
        ([[0.0, "tense"]], "tone.keys[0][1]: must be a number"),
        ([[9.0, 0.5]], "tone.keys[0][0]: time 9 is beyond duration_s"),
        ([], "tone.keys: must have at least one key"),
    ],
)
def test_bad_tone_keys_are_refused_naming_the_field(keys: list[Any], needle: str) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(_still(keys), source="toned.json")
    assert needle in str(err.value) and str(err.value).startswith("toned.json: ")


def test_a_bad_tone_in_a_scenario_file_is_one_error_line_from_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(_still([[0.0, 2.0]])))
    rc = main(["eval", "--controller", "oracle", "--scenario", str(bad), "--out", str(tmp_path / "m.json")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("neckhead: error: ") and "tone.keys[0][1]: tone must be in [0, 1], got 2" in err
    assert not (tmp_path / "m.json").exists()


# ---- the loop ------------------------------------------------------------------------------------------------
def test_tone_zero_keys_run_bit_identical_to_a_scenario_without_tone(neck72: NeckModel) -> None:
    plain = ClosedLoop(neck72, OracleController()).run(parse_scenario(_still()))
    zero = ClosedLoop(neck72, OracleController()).run(parse_scenario(_still([[0.0, 0.0]])))
    assert np.array_equal(plain.activations, zero.activations)
    assert np.array_equal(plain.head_error_deg, zero.head_error_deg)


def test_the_oracle_holds_the_pose_at_full_tone_with_far_more_co_contraction(neck72: NeckModel) -> None:
    relaxed = ClosedLoop(neck72, OracleController()).run(parse_scenario(_still()))
    tense = ClosedLoop(neck72, OracleController()).run(parse_scenario(_still([[0.0, 1.0]])))
    assert not tense.collapsed
    assert tense.activations[-1].mean() > 5.0 * relaxed.activations[-1].mean()
    assert np.max(tense.head_error_deg) < 1.0  # the balance still holds the head on the target


def test_the_observation_and_state_carry_the_scripted_tone(neck72: NeckModel) -> None:
    loop = ClosedLoop(neck72, OracleController(), LoopSettings())
    loop.reset(World(parse_scenario(_still([[0.0, 0.0], [0.4, 1.0]]))))
    for _ in range(20):
        loop.tick()
    obs = loop.observe()
    assert obs.tone == pytest.approx(0.5)
    assert loop.tick(obs).tone == pytest.approx(0.525)


def test_a_live_tone_command_overrides_the_script_and_a_bad_one_is_refused(neck72: NeckModel) -> None:
    world = World(parse_scenario(_still([[0.0, 0.0]])))
    world.command_tone(0.8)
    assert world.tone(0.1) == 0.8
    world.command_tone(None)
    assert world.tone(0.1) == 0.0
    with pytest.raises(ToneError):
        world.command_tone(1.2)


def test_the_step_hook_sees_every_physics_step(neck72: NeckModel) -> None:
    loop = ClosedLoop(neck72, OracleController(), LoopSettings())
    times: list[float] = []
    loop.step_hook = lambda _d, t: times.append(t)
    loop.reset(World(parse_scenario(_still())))
    loop.tick()
    assert len(times) == loop.settings.steps_per_tick
    assert times[-1] == pytest.approx(loop.t_s)
