"""The wagon in a live session: SetBase / ReleaseBase validated, reached along a bounded blend, in frames and the
recording; a looping wagon scenario carries on from where its lap ended."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.simulation.recording import read_recording
from neckhead.simulation.scenario import load_scenario
from neckhead.simulation.service.session import Session, SessionConfig
from neckhead.simulation.service.world import BASE_MAX_ACCEL_M_S2, Blend, LiveWorld, quintic_coefficients
from neckhead.simulation.wire import sim_pb2 as pb


def make(model: NeckModel, **kw: Any) -> Session:
    return Session(SessionConfig(session_id="wagon", controller="oracle", **kw), model=model)


def set_base(seq: int, *xyz: float) -> pb.ClientMessage:
    return pb.ClientMessage(seq=seq, set_base=pb.SetBase(position_m=list(xyz)))


def run(s: Session, seconds: float) -> None:
    for _ in range(round(seconds / s.tick_s)):
        s.tick()


def frame_of(s: Session) -> pb.Frame:
    return pb.ServerMessage.FromString(s.frame_bytes()).frame


def test_quintic_coefficients_meet_their_end_conditions() -> None:
    c = quintic_coefficients(np.array([0.2]), np.array([-0.5]), np.array([1.5]), 0.8)
    blend = Blend(0.0, 0.8, c)
    t = np.array([0.0, 0.8, 0.9])
    assert blend.offset(t)[:, 0] == pytest.approx([0.2, 0.0, 0.0], abs=1e-12)
    h = 1e-5
    v_end = (blend.offset(np.array([0.8]))[0, 0] - blend.offset(np.array([0.8 - h]))[0, 0]) / h
    assert abs(v_end) < 1e-4
    assert blend.accel(np.array([0.0]))[0, 0] == pytest.approx(1.5)
    assert blend.accel(np.array([0.8]))[0, 0] == pytest.approx(0.0, abs=1e-9)


def test_a_blend_over_a_long_way_is_stretched_to_the_acceleration_limit() -> None:
    blend = Blend.plan(0.0, np.array([9.0, 0.0, 0.0]), np.zeros(3), np.zeros(3))
    assert blend.peak_accel() <= BASE_MAX_ACCEL_M_S2 * (1 + 1e-6)
    assert blend.duration_s == pytest.approx(math.sqrt(5.7735 * 9.0 / BASE_MAX_ACCEL_M_S2), rel=0.01)


@pytest.mark.parametrize(
    ("xyz", "why"),
    [
        ((0.1, 0.0), "needs 3 numbers"),
        ((0.0, math.nan, 0.0), "must be finite"),
        ((0.0, 0.0, math.inf), "must be finite"),
        ((0.31, 0.0, 0.0), "within ±0.3 m"),
        ((0.0, -0.5, 0.0), "within ±0.3 m"),
    ],
)
def test_a_bad_base_position_is_an_error_naming_the_field_and_changes_nothing(
    neck72: NeckModel, xyz: tuple[float, ...], why: str
) -> None:
    s = make(neck72)
    run(s, 0.1)
    before = (s.world.base_override_m, s.world.base_blend, s.last_command_seq)
    err = s.apply(set_base(7, *xyz))
    assert err is not None
    e = pb.ServerMessage.FromString(err).error
    assert (e.command_seq, e.field) == (7, "set_base.position_m") and why in e.message
    assert (s.world.base_override_m, s.world.base_blend, s.last_command_seq) == before
    run(s, 0.1)
    assert not s.collapsed and frame_of(s).base_m == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)


def test_set_base_would_not_bring_the_eyes_onto_the_doll(neck72: NeckModel) -> None:
    near = {
        "name": "near",
        "duration_s": 2.0,
        "target": {"keys": [[0.0, 0.55, 0.0, 0.17]]},
        "shoulders": {"keys": [[0.0, 0.0, 0.0]]},
    }
    s = make(neck72, scenario_json=json.dumps(near))  # the doll 0.45 m ahead of the eyes
    run(s, 0.05)
    assert s.apply(set_base(3, 0.1, 0.0, 0.0)) is None  # 0.35 m: clear
    err = s.apply(set_base(4, 0.25, 0.0, 0.0))  # 0.2 m: too close
    assert err is not None
    e = pb.ServerMessage.FromString(err).error
    assert e.field == "set_base.position_m" and "doll" in e.message
    assert s.world.base_override_m == pytest.approx([0.1, 0.0, 0.0])


def test_set_base_moves_the_wagon_smoothly_to_the_goal_and_frames_carry_it(neck72: NeckModel) -> None:
    s = make(neck72)
    run(s, 0.2)
    assert s.apply(set_base(2, 0.1, -0.05, 0.02)) is None
    f = frame_of(s)
    assert f.base_live is True and f.last_command_seq == 2
    positions, errors = [], []
    for _ in range(150):  # 1.5 s
        s.tick()
        positions.append(s.state.base_m)
        errors.append(s.state.base_error_m)
    assert not s.collapsed
    p = np.asarray(positions)
    assert p[-1] == pytest.approx([0.1, -0.05, 0.02], abs=1e-4)
    # no jump: the base went there along its path, 10 ms ticks apart, and followed it within 0.1 mm
    assert np.max(np.linalg.norm(np.diff(p, axis=0), axis=1)) < 0.01
    assert max(errors) < 1e-4
    # the tick-averaged accelerometer stayed within the blend's limit (plus gravity on z)
    accel = np.diff(p, n=2, axis=0) / s.tick_s**2
    assert np.max(np.abs(accel)) < BASE_MAX_ACCEL_M_S2 * 1.1
    f = frame_of(s)
    assert list(f.base_m) == pytest.approx([0.1, -0.05, 0.02], abs=1e-4)
    # the base body's pose in the frame moved with it (what the viewer draws)
    b = 3 * s.model.base_body_id
    assert list(f.body_pos[b : b + 3]) == pytest.approx([0.1, -0.05, 0.02], abs=1e-3)
    assert len(f.specific_force_m_s2) == 3 and f.specific_force_m_s2[2] == pytest.approx(9.81, abs=0.05)
    assert f.ByteSize() <= 4096


def test_release_base_hands_the_wagon_back_to_the_scenario_path_without_a_jump(neck72: NeckModel) -> None:
    s = make(neck72)
    assert s.apply(set_base(1, 0.0, 0.2, 0.0)) is None
    run(s, 1.2)
    assert s.apply(pb.ClientMessage(seq=2, release_base=pb.ReleaseBase())) is None
    assert frame_of(s).base_live is False
    ys = []
    for _ in range(150):
        s.tick()
        ys.append(s.state.base_m[1])
    assert not s.collapsed
    assert ys[0] > 0.15 and abs(ys[-1]) < 1e-4
    assert np.max(np.abs(np.diff(ys))) < 0.01
    assert s.world.base_blend is None  # the blend over, the scenario's path alone again


def test_reset_drops_the_live_base(neck72: NeckModel) -> None:
    s = make(neck72)
    assert s.apply(set_base(1, 0.1, 0.0, 0.0)) is None
    run(s, 0.3)
    assert s.apply(pb.ClientMessage(seq=2, reset=pb.Reset())) is None
    assert frame_of(s).base_live is False and s.state.base_m == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_the_recording_keeps_the_moving_base(neck72: NeckModel) -> None:
    s = make(neck72, scenario="wagon_bumps")  # bumps from 1.5 s on
    run(s, 2.5)
    table = read_recording(s.recording_bytes("parquet"), "parquet")
    z = table.column("base_z_m")
    assert z.max() - z.min() > 0.01, "the bumps move the base up and down"
    assert table.column("base_error_m").max() < 1e-4
    fz = table.column("specific_force_z_m_s2")
    assert fz.max() - fz.min() > 1.0, "the bumps' accelerations are in the specific force"


def test_a_looping_wagon_scenario_carries_on_from_where_its_lap_ended() -> None:
    scenario = load_scenario("wagon_braking")
    w = LiveWorld(scenario, loop=True)
    d = scenario.duration_s
    end = scenario.base_path_m(np.array([d]))[0]
    t = np.array([d - 0.01, d, d + 0.01, 2 * d + 0.01])
    path = w.base_path_m(t)
    assert np.max(np.abs(np.diff(path[:3], axis=0))) < 0.05, "no jump back at the loop"
    assert path[2] == pytest.approx(end + scenario.base_path_m(np.array([0.01]))[0], abs=1e-9)
    assert path[3] == pytest.approx(2 * end + scenario.base_path_m(np.array([0.01]))[0], abs=1e-9)
    # the doll rides along: its distance from the base is the same on every lap
    doll = w.target_path_m(t)
    first = np.array([0.01])
    relative = scenario.target_path_m(first)[0] - scenario.base_path_m(first)[0]
    assert doll[2] - path[2] == pytest.approx(relative, abs=1e-9)
    assert doll[3] - path[3] == pytest.approx(relative, abs=1e-9)
