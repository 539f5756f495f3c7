"""The session core without HTTP: commands validated, pacing, latest-frame-wins mailbox, controller fallback."""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.simulation.loop import Observation, VoluntaryController
from neckhead.simulation.recording import read_recording, recording_columns
from neckhead.simulation.scenario import EYE_MIDPOINT_NEUTRAL_M
from neckhead.simulation.service.session import Driver, Mailbox, Session, SessionConfig
from neckhead.simulation.wire import sim_pb2 as pb


class Flaky:
    """A voluntary controller that raises while `down` is set (like an inference API that went away)."""

    name = "flaky"

    def __init__(self, n: int, down: threading.Event) -> None:
        self._zeros, self.down = np.full(n, 0.01), down

    def reset(self) -> None:
        pass

    def activations(self, obs: Observation) -> np.ndarray:
        if self.down.is_set():
            raise ConnectionError("connection refused")
        return self._zeros

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "kind": "api"}


def make(model: NeckModel, **kw: Any) -> Session:
    down = kw.pop("down", threading.Event())

    def factory(spec: str, m: NeckModel) -> VoluntaryController:
        from neckhead.control.controllers import build_controller

        if spec == "flaky":
            if down.is_set():
                raise ConnectionError("cannot reach the inference API")
            return Flaky(m.n_muscles, down)
        return build_controller(spec, m)

    cfg = SessionConfig(session_id="t", controllers={"flaky": "flaky"}, retry_s=0.05, **kw)
    return Session(cfg, model=model, factory=factory)


def cmd(seq: int, **kw: Any) -> pb.ClientMessage:
    return pb.ClientMessage(seq=seq, **kw)


def error_of(data: bytes | None) -> pb.Error:
    assert data is not None, "the command should have been refused"
    msg = pb.ServerMessage.FromString(data)
    assert msg.WhichOneof("kind") == "error"
    return msg.error


@pytest.mark.parametrize(
    ("message", "field"),
    [
        (cmd(1, move_target=pb.MoveTarget(position_m=[1.0, math.nan, 0.2])), "move_target.position_m"),
        (cmd(2, move_target=pb.MoveTarget(position_m=[1.0, 0.0])), "move_target.position_m"),
        (cmd(3, move_target=pb.MoveTarget(position_m=EYE_MIDPOINT_NEUTRAL_M.tolist())), "move_target.position_m"),
        (cmd(4, move_target=pb.MoveTarget(position_m=[99.0, 0.0, 0.5])), "move_target.position_m"),
        (cmd(5, set_shoulders=pb.SetShoulders(pitch_deg=80.0)), "set_shoulders.pitch_deg"),
        (cmd(6, set_shoulders=pb.SetShoulders(roll_deg=math.inf)), "set_shoulders.roll_deg"),
        (cmd(7, play_scenario=pb.PlayScenario(name="no_such")), "play_scenario.name"),
        (cmd(8, play_scenario=pb.PlayScenario(json="{not json")), "play_scenario.json"),
        (
            cmd(
                9,
                play_scenario=pb.PlayScenario(
                    json='{"name": "x", "duration_s": -1, "target": {"keys": [[0, 1, 0, 0.2]]},'
                    ' "shoulders": {"keys": [[0, 0, 0]]}}'
                ),
            ),
            "play_scenario.json.duration_s",
        ),
        (cmd(10, play_scenario=pb.PlayScenario()), "play_scenario"),
        (cmd(11, set_time_scale=pb.SetTimeScale(scale=5.0)), "set_time_scale.scale"),
        (cmd(12, set_time_scale=pb.SetTimeScale(scale=math.nan)), "set_time_scale.scale"),
        (cmd(13, switch_controller=pb.SwitchController(controller="nope")), "switch_controller.controller"),
        (cmd(14, set_stream_rate=pb.SetStreamRate(hz=500.0)), "set_stream_rate.hz"),
        (cmd(15, step=pb.Step(ticks=1)), "step"),
        (pb.ClientMessage(seq=16), "command"),
    ],
)
def test_a_bad_command_is_refused_naming_its_field(neck72: NeckModel, message: pb.ClientMessage, field: str) -> None:
    s = make(neck72)
    t0, target0 = s.t_s, s.state.target_m.copy()
    err = error_of(s.apply(message))
    assert err.field.startswith(field) and err.command_seq == message.seq and err.message
    assert s.last_command_seq == 0 and s.t_s == t0
    np.testing.assert_array_equal(s.state.target_m, target0)
    s.tick()  # the session goes on
    assert s.t_s > t0


def test_good_commands_apply_and_set_last_command_seq(neck72: NeckModel) -> None:
    s = make(neck72, controller="oracle")
    assert s.apply(cmd(1, move_target=pb.MoveTarget(position_m=[1.0, 0.3, 0.4]))) is None
    s.tick()
    np.testing.assert_allclose(s.state.target_m, [1.0, 0.3, 0.4], atol=1e-6)
    assert s.apply(cmd(2, set_shoulders=pb.SetShoulders(pitch_deg=10.0, roll_deg=-5.0))) is None
    for _ in range(50):  # the shoulders blend there (0.4 s for 10°), never jump
        s.tick()
    assert s.state.shoulder_pitch_deg == pytest.approx(10.0) and s.state.shoulder_roll_deg == pytest.approx(-5.0)
    assert s.apply(cmd(3, pause=pb.Pause())) is None and s.paused
    t = s.t_s
    assert s.apply(cmd(4, step=pb.Step(ticks=3))) is None
    assert s.t_s == pytest.approx(t + 0.03)
    assert s.apply(cmd(5, resume=pb.Resume())) is None and not s.paused
    assert s.apply(cmd(6, set_time_scale=pb.SetTimeScale(scale=0.5))) is None and s.time_scale == 0.5
    assert s.apply(cmd(7, release_target=pb.ReleaseTarget())) is None
    assert s.apply(cmd(8, play_scenario=pb.PlayScenario(name="tilt_left_25"))) is None
    assert s.scenario.name == "tilt_left_25" and s.t_s == 0.0
    assert s.apply(cmd(9, switch_controller=pb.SwitchController(controller="reflex"))) is None
    assert s.slot.state()["active"] == "reflex"
    assert s.last_command_seq == 9
    frame = pb.ServerMessage.FromString(s.frame_bytes()).frame
    assert frame.last_command_seq == 9 and frame.scenario == "tilt_left_25" and frame.time_scale == 0.5
    assert len(frame.activations) == neck72.n_muscles and len(frame.body_pos) == 3 * neck72.mj.nbody
    assert len(frame.tendon_point_counts) == neck72.n_muscles
    assert sum(frame.tendon_point_counts) * 3 == len(frame.tendon_points)


def test_mailbox_keeps_only_the_newest() -> None:
    woke = []
    box: Mailbox[int] = Mailbox(lambda: woke.append(1))
    assert box.take() is None
    for k in range(100):
        box.put(k)
    assert box.take() == 99 and box.take() is None
    assert box.puts == 100 and box.replaced == 99 and len(woke) == 100


def _drive(session: Session, seconds: float, frames: list[bytes], messages: list[bytes]) -> Driver:
    def emit(item: tuple[Any, ...]) -> None:
        (frames if item[0] == "frame" else messages).append(item[-1])

    driver = Driver(session, emit)
    stop_at = time.monotonic() + seconds

    def get(timeout: float) -> tuple[Any, ...] | None:
        left = stop_at - time.monotonic()
        if left <= 0:
            return ("stop",)
        time.sleep(min(timeout, left))
        return None

    driver.run(get)
    return driver


def _capacity(session: Session, seconds: float = 0.3) -> float:
    """Simulated seconds per wall-clock second this machine manages right now, ticking flat out."""
    t0, sim0 = time.perf_counter(), session.t_s
    while time.perf_counter() - t0 < seconds:
        session.tick()
    return (session.t_s - sim0) / (time.perf_counter() - t0)


def test_the_driver_paces_at_real_time_times_the_scale(neck72: NeckModel) -> None:
    """Never ahead of the wall clock × scale; behind it by at most 15 % of what the machine can do at the moment
    (on a loaded 2-core machine a tick can take longer than its 10 ms: then no pacing keeps real time)."""
    capacity = _capacity(make(neck72))
    s = make(neck72)
    frames: list[bytes] = []
    _drive(s, 1.0, frames, [])
    assert 0.85 * min(1.0, capacity) <= s.t_s <= 1.05, (s.t_s, capacity)
    assert 45 <= len(frames) <= 62
    s2 = make(neck72, time_scale=0.5)
    _drive(s2, 1.0, [], [])
    assert 0.4 * min(1.0, capacity / 0.5) <= s2.t_s <= 0.53, (s2.t_s, capacity)


def test_fallback_to_the_reflex_with_notice_and_recovery(neck72: NeckModel) -> None:
    down = threading.Event()
    s = make(neck72, controller="flaky", down=down)
    assert s.slot.state() == {"requested": "flaky", "active": "flaky", "fallback": False, "reason": "", "kind": "api"}
    s.tick()
    down.set()  # the API goes away
    s.tick()
    state = s.slot.state()
    assert state["fallback"] and state["active"] == "reflex" and "connection refused" in state["reason"]
    notice = pb.ServerMessage.FromString(s.notices.popleft()).notice
    assert notice.level == "warning" and "reflex" in notice.message
    frame = pb.ServerMessage.FromString(s.frame_bytes()).frame
    assert frame.controller.fallback and frame.controller.active == "reflex"
    t = s.t_s
    for _ in range(5):
        s.tick()  # keeps running on the reflex; the retry thread never blocks the tick
    assert s.t_s == pytest.approx(t + 0.05)
    down.clear()  # the API is back: the retry thread rebuilds, the next tick swaps it in
    deadline = time.monotonic() + 2.0
    while s.slot.state()["fallback"] and time.monotonic() < deadline:
        time.sleep(0.02)
        s.tick()
    assert s.slot.state()["active"] == "flaky" and not s.slot.state()["fallback"]
    back = pb.ServerMessage.FromString(s.notices.popleft()).notice
    assert back.level == "info" and "back" in back.message
    s.close()


def test_a_controller_unreachable_at_start_starts_in_fallback(neck72: NeckModel) -> None:
    down = threading.Event()
    down.set()
    s = make(neck72, controller="flaky", down=down)
    assert s.slot.state()["fallback"] and "cannot reach" in s.slot.state()["reason"]
    s.tick()
    s.close()


def test_the_recording_has_named_columns_and_one_row_per_tick(neck72: NeckModel) -> None:
    s = make(neck72, controller="oracle")
    for _ in range(20):
        s.tick()
    table = read_recording(s.recording_bytes("csv"), "csv")
    assert table.columns == recording_columns(neck72.muscle_names) and table.rows == 21
    assert np.all(np.isfinite(table.data))
    assert table.column("t_s")[-1] == pytest.approx(0.2)
    pq = read_recording(s.recording_bytes("parquet"), "parquet")
    np.testing.assert_allclose(pq.data, table.data)


def test_the_recording_ring_is_bounded(neck72: NeckModel) -> None:
    s = make(neck72, recording_s=0.1)
    for _ in range(50):
        s.tick()
    table = s.recording.table()
    assert table.rows == 10 and table.column("t_s")[-1] == pytest.approx(0.5)
    assert np.all(np.diff(table.column("t_s")) > 0)


@pytest.mark.parametrize(("controller", "eager"), [("oracle", True), ("reflex", False), ("flaky", False)])
def test_the_loop_builds_the_statics_at_once_only_for_the_oracle(
    neck72: NeckModel, controller: str, eager: bool
) -> None:
    """The session's controller sits outside the loop: the session tells the loop whether the static optimum
    will be asked this tick (the oracle), so other controllers skip building the balance."""
    s = make(neck72, controller=controller)
    s.tick()
    assert s.loop.eager_statics is eager
