"""Muscle tone over the sim stream: SetTone sets the live tone (the oracle co-contracts), frames carry it, a bad tone
is refused naming its field, and a scenario's tone path drives it."""

from __future__ import annotations

import json
import math

import pytest

from neckhead.biomech.model import NeckModel
from neckhead.simulation.service.session import Session, SessionConfig
from neckhead.simulation.wire import sim_pb2 as pb


def _session(model: NeckModel) -> Session:
    return Session(SessionConfig(session_id="tone", controller="oracle"), model=model)


def _frame(s: Session) -> pb.Frame:
    return pb.ServerMessage.FromString(s.frame_bytes()).frame


def test_set_tone_makes_the_oracle_co_contract_and_frames_carry_the_tone(neck72: NeckModel) -> None:
    s = _session(neck72)
    for _ in range(5):
        s.tick()
    relaxed = float(s.state.activations.mean())
    assert _frame(s).tone == 0.0
    assert s.apply(pb.ClientMessage(seq=1, set_tone=pb.SetTone(tone=1.0))) is None
    for _ in range(20):
        s.tick()
    assert _frame(s).tone == pytest.approx(1.0)
    assert float(s.state.activations.mean()) > 5.0 * relaxed


@pytest.mark.parametrize("bad", [-0.5, 1.5, math.nan, math.inf])
def test_a_tone_outside_zero_to_one_is_refused_naming_its_field(neck72: NeckModel, bad: float) -> None:
    s = _session(neck72)
    data = s.apply(pb.ClientMessage(seq=7, set_tone=pb.SetTone(tone=bad)))
    assert data is not None
    err = pb.ServerMessage.FromString(data).error
    assert err.field == "set_tone.tone" and err.command_seq == 7 and "0 (relaxed) to 1 (tense)" in err.message
    s.tick()
    assert _frame(s).tone == 0.0


def test_an_uploaded_scenario_with_tone_keys_drives_the_tone(neck72: NeckModel) -> None:
    s = _session(neck72)
    scenario = {
        "name": "tense",
        "duration_s": 1.0,
        "target": {"keys": [[0.0, 1.0, 0.0, 0.17]]},
        "shoulders": {"keys": [[0.0, 0.0, 0.0]]},
        "tone": {"keys": [[0.0, 0.0], [0.2, 0.8]]},
    }
    assert s.apply(pb.ClientMessage(seq=1, play_scenario=pb.PlayScenario(json=json.dumps(scenario)))) is None
    for _ in range(30):
        s.tick()
    assert _frame(s).tone == pytest.approx(0.8)
