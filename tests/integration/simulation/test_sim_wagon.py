"""The wagon over the wire: SetBase / ReleaseBase on a real server's WebSocket (uvicorn subprocess, the session in a
worker process), the base translation in the frames and in the recording."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import httpx
import numpy as np
import pytest
from helpers import Proc, create, next_of, open_stream, recv, send, start_sim
from websockets.sync.client import ClientConnection

from neckhead.simulation.recording import read_recording
from neckhead.simulation.wire import sim_pb2 as pb


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Proc]:
    """The service with its built-in controllers only (oracle, reflex): no inference API is needed here."""
    p = start_sim(tmp_path_factory.mktemp("sim-wagon") / "sim.log", "--max-sessions", "2")
    yield p
    p.stop()


def frame_after(ws: ClientConnection, seq: int, timeout: float = 10.0) -> pb.Frame:
    """The first frame that has applied command `seq`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        f: pb.Frame = next_of(ws, "frame", timeout)
        if f.last_command_seq >= seq:
            return f
    raise AssertionError(f"no frame after command {seq} within {timeout} s")


def test_set_base_moves_the_wagon_within_a_step_and_the_frames_carry_it(sim: Proc) -> None:
    s = create(sim.url, controller="oracle")
    with open_stream(sim.ws, s) as ws:
        scene = next_of(ws, "scene")
        b = scene.base_body
        send(ws, 1, pause=pb.Pause())
        still = frame_after(ws, 1)
        assert list(still.base_m) == pytest.approx([0.0, 0.0, 0.0], abs=1e-6) and not still.base_live
        base0 = np.array(still.body_pos[3 * b : 3 * b + 3])
        send(ws, 2, set_base=pb.SetBase(position_m=[0.12, -0.05, 0.03]))
        send(ws, 3, step=pb.Step(ticks=150))  # 1.5 s of simulated time, at once
        f = frame_after(ws, 3)
        assert f.paused and f.base_live
        assert f.sim_time_s == pytest.approx(still.sim_time_s + 1.5, abs=0.011)
        assert list(f.base_m) == pytest.approx([0.12, -0.05, 0.03], abs=1e-4)
        # the drawn base (its body's pose in the frame) moved with it
        np.testing.assert_allclose(np.array(f.body_pos[3 * b : 3 * b + 3]) - base0, [0.12, -0.05, 0.03], atol=1e-4)
        assert not f.collapsed and len(f.specific_force_m_s2) == 3
        assert len(pb.ServerMessage(frame=f).SerializeToString()) <= 4096
        send(ws, 4, release_base=pb.ReleaseBase())
        send(ws, 5, step=pb.Step(ticks=150))
        back = frame_after(ws, 5)
        assert not back.base_live and list(back.base_m) == pytest.approx([0.0, 0.0, 0.0], abs=1e-4)
    table = read_recording(
        httpx.get(f"{sim.url}/v1/sessions/{s['id']}/recording", params={"format": "csv"}, timeout=30).content, "csv"
    )
    x = table.column("base_x_m")
    assert x.max() == pytest.approx(0.12, abs=1e-4) and abs(x[-1]) < 1e-4
    assert np.max(np.abs(np.diff(x))) < 0.01, "the recording shows the base travelling, never jumping"
    httpx.delete(f"{sim.url}/v1/sessions/{s['id']}")


@pytest.mark.parametrize(
    ("position", "why"),
    [([0.1, 0.0], "3 numbers"), ([0.0, math.nan, 0.0], "finite"), ([0.0, 0.0, 0.5], "±0.3 m")],
)
def test_a_bad_base_position_is_an_error_and_the_stream_goes_on(sim: Proc, position: list[float], why: str) -> None:
    s = create(sim.url, controller="reflex")
    with open_stream(sim.ws, s) as ws:
        next_of(ws, "scene")
        send(ws, 9, set_base=pb.SetBase(position_m=position))
        deadline = time.monotonic() + 5
        while True:
            msg = recv(ws)
            if msg.WhichOneof("kind") == "error":
                break
            assert time.monotonic() < deadline, "no Error for the bad SetBase"
        assert msg.error.command_seq == 9 and msg.error.field == "set_base.position_m" and why in msg.error.message
        t0 = next_of(ws, "frame").sim_time_s
        time.sleep(0.3)
        f = next_of(ws, "frame")
        assert f.sim_time_s > t0 and not f.base_live and list(f.base_m) == pytest.approx([0, 0, 0], abs=1e-6)
    httpx.delete(f"{sim.url}/v1/sessions/{s['id']}")


def test_a_wagon_scenario_streams_its_moving_base(sim: Proc) -> None:
    s = create(sim.url, controller="oracle", scenario="wagon_sway")
    with open_stream(sim.ws, s) as ws:
        next_of(ws, "scene")
        send(ws, 1, pause=pb.Pause())
        frame_after(ws, 1)
        ys = []
        for seq in range(2, 12):  # 10 × 0.5 s of sway
            send(ws, seq, step=pb.Step(ticks=50))
            ys.append(frame_after(ws, seq).base_m[1])
    assert max(ys) - min(ys) > 0.02, f"the sway moves the base sideways: {ys}"
    httpx.delete(f"{sim.url}/v1/sessions/{s['id']}")
