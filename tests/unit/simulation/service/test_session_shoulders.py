"""A live SetShoulders tilts the driven base along a bounded blend, never in one step (which the base drive's
second-difference feedforward would turn into a kick on the neck)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.simulation.service.session import Session, SessionConfig
from neckhead.simulation.service.world import SHOULDERS_MAX_ACCEL_RAD_S2
from neckhead.simulation.wire import sim_pb2 as pb


def make(model: NeckModel) -> Session:
    return Session(SessionConfig(session_id="shoulders", controller="oracle"), model=model)


def set_shoulders(seq: int, pitch_deg: float, roll_deg: float) -> pb.ClientMessage:
    return pb.ClientMessage(seq=seq, set_shoulders=pb.SetShoulders(pitch_deg=pitch_deg, roll_deg=roll_deg))


def tilts(s: Session, ticks: int) -> np.ndarray:
    out = []
    for _ in range(ticks):
        s.tick()
        out.append((s.state.shoulder_pitch_deg, s.state.shoulder_roll_deg))
    return np.asarray(out)


def test_set_shoulders_tilts_smoothly_to_the_goal_within_the_acceleration_limit(neck72: NeckModel) -> None:
    s = make(neck72)
    tilts(s, 20)
    assert s.apply(set_shoulders(1, 20.0, -10.0)) is None
    path = tilts(s, 100)  # 1 s: a 20° tilt takes 0.45 s
    assert not s.collapsed
    assert path[-1] == pytest.approx([20.0, -10.0], abs=1e-6)
    assert abs(path[0, 0]) < 1.0  # one tick after the command: on its way, not there
    accel_deg_s2 = np.diff(path, n=2, axis=0) / s.tick_s**2
    assert np.max(np.abs(accel_deg_s2)) < math.degrees(SHOULDERS_MAX_ACCEL_RAD_S2) * 1.1
    assert s.world.shoulders_blend is None  # over, and forgotten


def test_a_new_tilt_mid_move_carries_on_from_the_current_rate_without_a_jump(neck72: NeckModel) -> None:
    s = make(neck72)
    assert s.apply(set_shoulders(1, 25.0, 0.0)) is None
    first = tilts(s, 20)  # 0.2 s into the move
    assert s.apply(set_shoulders(2, -10.0, 5.0)) is None
    second = tilts(s, 120)
    path = np.concatenate([first, second])
    assert path[-1] == pytest.approx([-10.0, 5.0], abs=1e-6)
    accel_deg_s2 = np.diff(path, n=2, axis=0) / s.tick_s**2
    assert np.max(np.abs(accel_deg_s2)) < math.degrees(SHOULDERS_MAX_ACCEL_RAD_S2) * 1.1
    assert not s.collapsed
